"""One source for each equation: hot-path kernels are plain Python, compiled by numba.

``njit`` compiles with numba when it is importable and ``QUADFC_NO_JIT`` is not ``1``;
otherwise the function runs as ordinary Python (same source, same results up to the last
bit of floating-point contraction, which numba does not do without ``fastmath``).
"""

from __future__ import annotations

import os

try:  # numba is a declared dependency; the fallback keeps the code readable/debuggable
    import numba as _numba
except ImportError:  # pragma: no cover - exercised only without numba
    _numba = None

JIT_ENABLED = _numba is not None and os.environ.get("QUADFC_NO_JIT", "0") != "1"


def njit(fn):
    """Compile ``fn`` in nopython mode (cached on disk) or return it unchanged."""
    if not JIT_ENABLED:
        return fn
    return _numba.njit(cache=True, nogil=True)(fn)
