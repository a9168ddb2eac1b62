"""Borrowed views of the state and parameter arrays, for the compiled core's hot loop.

Numba reference-counts every array it passes to a compiled function: an atomic increment on
entry and a decrement on exit (``NRT_incref`` / ``NRT_decref``). The integrator passes S and P
through ~30 calls per RK4 step, and those atomic operations took a fifth of its time (measured
with perf on a 2-core machine). A view built with ``numba.carray`` over the same memory has
no owner to count (its meminfo is NULL), so each count becomes a null test. Same memory, same
arithmetic: the numbers do not change. The caller's array must outlive the view: borrow only
arguments (the caller holds them for the whole call), never a temporary.
"""

from __future__ import annotations

from numba import carray, njit, types
from numba.extending import intrinsic


@intrinsic
def _data_pointer(typingctx, arr):
    """The pointer to an array's first element, typed by the array's own dtype."""
    if not isinstance(arr, types.Array):
        return None

    def codegen(context, builder, signature, args):
        return context.make_array(signature.args[0])(context, builder, args[0]).data

    return types.CPointer(arr.dtype)(arr), codegen


@njit(cache=True, inline="always")
def borrowed(a):
    """The same C-contiguous array as ``a`` (its dtype and shape), not reference-counted."""
    if not a.flags.c_contiguous:
        raise ValueError("the compiled core needs C-contiguous arrays "
                         "(pass np.ascontiguousarray(a))")
    return carray(_data_pointer(a), a.shape)
