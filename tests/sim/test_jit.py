"""sim/_jit.py's ``borrowed`` (the caller's arrays, without numba's reference counts) and
``bundle`` (a tuple of arrays unboxed once)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sim._jit import JIT_ENABLED, borrowed, bundle

#: what these check (a compiled array's count, a StructRef) exists only when numba
#: compiles; under QUADFC_NO_JIT=1 the plain versions run, tested in a subprocess below
jit_only = pytest.mark.skipif(not JIT_ENABLED, reason="QUADFC_NO_JIT=1: no compiled kernels "
                              "(the plain versions: test_without_numba_...)")
ROOT = Path(__file__).resolve().parents[2]

if JIT_ENABLED:
    import numba
    from numba.core import cgutils, types
    from numba.extending import intrinsic

    @intrinsic
    def _counted(typingctx, arr):
        """Whether a compiled array has a reference count (a non-null meminfo)."""
        def codegen(context, builder, sig, args):
            ary = context.make_array(sig.args[0])(context, builder, args[0])
            return builder.not_(cgutils.is_null(builder, ary.meminfo))
        return types.boolean(arr), codegen

    @numba.njit
    def _add_into(a, b, out):  # a compiled callee (not inlined) that writes
        for i in range(out.shape[0]):
            out[i] = a[i] + b[i]

    @numba.njit
    def _kernel(x, pair, none, scale):
        """Reads and writes through borrowed arrays and a borrowed nested tuple (arrays,
        a scalar, None), in a loop and through a callee; returns whether each array was
        counted before and after borrowing."""
        counted_before = _counted(x)
        x, pair = borrowed((x, pair))
        none_b = borrowed(none)
        (a, (b, k)), out = pair, x
        for _ in range(3):
            _add_into(a, b, out)
            for i in range(out.shape[0]):
                out[i] *= scale * k
        view = out[1:]  # a view of a borrowed array: no count either
        view[0] += 1.0
        return counted_before, _counted(x), _counted(a), _counted(view), none_b is None

    @numba.njit
    def _bundle_kernel(b, k):
        """The bundle's arrays, borrowed, written and summed."""
        arrays = borrowed(b.arrays)
        total = 0.0
        for a in arrays:
            a[k] += 1.0
            total += a[k]
        return total, _counted(arrays[0])


@jit_only
def test_borrowed_arrays_are_the_callers_without_a_reference_count():
    x = np.zeros(4)
    a, b = np.arange(4.0), np.full(4, 2.0)
    counted_before, counted_x, counted_a, counted_view, none_ok = _kernel(
        x, (a, (b, 3.0)), None, 0.5)
    # an array from Python is counted until borrowed; borrowed, it and its views are not
    assert counted_before and not (counted_x or counted_a or counted_view) and none_ok
    # the writes reach the caller's array (the same memory): three times (a + b) * 1.5,
    # the last one kept, then +1 on element 1
    expected = (a + b) * 1.5
    expected[1] += 1.0
    assert np.array_equal(x, expected)
    assert np.array_equal(a, np.arange(4.0)) and np.array_equal(b, np.full(4, 2.0))


@jit_only
def test_a_bundle_holds_its_arrays_for_every_call():
    arrays = tuple(np.arange(3.0) * i for i in range(5))
    b = bundle(arrays)
    del arrays  # (the bundle keeps them alive)
    for call in range(1, 4):
        total, counted = _bundle_kernel(b, 2)
        assert total == sum(2.0 * i + call for i in range(5)) and not counted
    assert [a.tolist() for a in b.arrays] == [[0.0, i, 2.0 * i + 3] for i in range(5)]


def test_without_numba_borrowed_is_the_value_and_a_bundle_a_holder():
    """QUADFC_NO_JIT=1 (the kernels as plain Python): ``borrowed`` returns its argument and
    a bundle is an object with ``.arrays``."""
    code = ("import numpy as np; from sim import _jit; assert not _jit.JIT_ENABLED; "
            "v = (np.zeros(2), (1.0, None)); assert _jit.borrowed(v) is v; "
            "assert _jit.bundle(v).arrays is v; print('ok')")
    env = dict(os.environ, QUADFC_NO_JIT="1")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr
