"""One source for each equation: hot-path kernels are plain Python, compiled by numba.

``njit`` compiles with numba when it is importable and ``QUADFC_NO_JIT`` is not ``1``;
otherwise the function runs as ordinary Python (same source, same results up to the last
bit of floating-point contraction, which numba does not do without ``fastmath``).
"""

from __future__ import annotations

import hashlib
import os
import shutil
from pathlib import Path

#: the packages whose modules hold kernels (every file that compiles with ``njit``)
_KERNEL_ROOTS = ("sim", "fc")
#: cache folders kept (one per checkout or version in use)
_KEEP = 8


def _kernel_cache_dir() -> str:
    """Numba's on-disk cache, in a folder named by the kernels' sources.

    Numba keys a cached kernel on its own file's time stamp only, so after an edit of a
    function it calls from another module (``sim.quat`` from the controllers, say) it loads
    stale machine code, which fails as "NRT_adapt_ndarray_to_python: descr is NULL" or,
    worse, runs the old equation. A folder per content hash of every kernel file makes any
    such edit a fresh cache; the most recent ``_KEEP`` folders are kept.
    """
    top = Path(__file__).resolve().parent.parent
    digest = hashlib.sha256()
    for root in _KERNEL_ROOTS:
        for path in sorted((top / root).rglob("*.py")):
            text = path.read_bytes()
            if b"njit" in text:
                digest.update(str(path.relative_to(top)).encode() + b"\0" + text)
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "quadfc" / "numba"
    here = base / digest.hexdigest()[:16]
    try:
        here.mkdir(parents=True, exist_ok=True)
        os.utime(here)
        for old in sorted(base.iterdir(), key=lambda p: p.stat().st_mtime)[:-_KEEP]:
            if old != here:
                shutil.rmtree(old, ignore_errors=True)
    except OSError:  # a read-only or shared cache: numba then compiles in memory each run
        pass
    return str(here)


# set before numba is imported (its configuration is read once, at import); a user's own
# NUMBA_CACHE_DIR wins
os.environ.setdefault("NUMBA_CACHE_DIR", _kernel_cache_dir())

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


def njit_inline(fn):
    """:func:`njit`, and inlined into the compiled functions that call it (numba's
    ``inline="always"``, at its IR level: the same operations, so the same results to the
    bit). For small helpers that take arrays and run in the flight loop's kernels: a
    call between compiled functions passes each array as a struct and counts its
    references, which costs more than a helper's few dozen flops (the LQR's
    Euler-Lagrange torque: 313 ns called, 94 ns inlined). Python callers are unaffected."""
    if not JIT_ENABLED:
        return fn
    return _numba.njit(cache=True, nogil=True, inline="always")(fn)


def _make_borrowed():
    """:func:`borrowed` for numba (its typing and code generation)."""
    from numba.core import cgutils, types
    from numba.extending import intrinsic

    def _null_counts(context, builder, ty, value):
        if isinstance(ty, types.Array):
            ary = context.make_array(ty)(context, builder, value)
            ary.meminfo = cgutils.get_null_value(ary.meminfo.type)
            return ary._getvalue()
        if isinstance(ty, types.BaseTuple):
            items = [_null_counts(context, builder, t, builder.extract_value(value, i))
                     for i, t in enumerate(ty.types)]
            return context.make_tuple(builder, ty, items)
        return value

    @intrinsic
    def _borrowed(typingctx, value):
        def codegen(context, builder, sig, args):
            return _null_counts(context, builder, sig.args[0], args[0])
        return value(value), codegen

    return _borrowed


def _identity(value):
    return value


#: ``borrowed(x)``, in a compiled function: ``x`` (an array, or a tuple of arrays and
#: other values, nested) with no reference count on its arrays. Numba counts a
#: reference to an array each time one is passed to a compiled function, taken from a
#: tuple or assigned, with an atomic increment and decrement of a count it keeps beside
#: the array (its "meminfo"): an array without one skips both. For the arrays a Python
#: caller passes to a kernel that keeps none of them beyond the call: the caller's
#: objects keep them alive. In the flight segment (fc/segment.py) the counts were a
#: third of its time per tick (its tuples of the EKF's, the law's and the setpoint's
#: arrays, and each kernel it calls on them). Plain Python: ``x``.
borrowed = _make_borrowed() if JIT_ENABLED else _identity


def _make_bundle_type():
    """:func:`bundle`'s compiled type: a numba StructRef with one field, ``arrays``."""
    from numba import types
    from numba.experimental import structref

    @structref.register
    class ArrayBundleType(types.StructRef):
        def preprocess_fields(self, fields):
            return tuple((name, types.unliteral(typ)) for name, typ in fields)

    class ArrayBundle(structref.StructRefProxy):
        @property
        def arrays(self):
            return _bundle_arrays(self)

    structref.define_proxy(ArrayBundle, ArrayBundleType, ["arrays"])

    @_numba.njit(cache=True)
    def make(arrays):
        return ArrayBundle(arrays)

    @_numba.njit(cache=True)
    def _bundle_arrays(b):
        return b.arrays

    return make


class _PlainBundle:
    """:func:`bundle` in plain Python."""

    __slots__ = ("arrays",)

    def __init__(self, arrays: tuple) -> None:
        self.arrays = arrays


#: ``bundle(arrays)``: a tuple of arrays (and other values) as one object a compiled
#: function takes, ``.arrays`` inside. Numba unboxes each array of a tuple argument on
#: every call (~60 ns each warm, several cache misses cold); a bundle is unboxed once, when
#: made: for the arrays a kernel takes on every call that stay the same for many calls
#: (the flight segment's EKF arrays, fc/segment.py). It holds references to them.
bundle = _make_bundle_type() if JIT_ENABLED else _PlainBundle
