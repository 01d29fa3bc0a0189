"""Lane arrays of the batched kernel: flat (row, lane) storage, its indices and its loops.

Every per-run quantity of :mod:`~resnet_mc.kernels.batched` is a flat float64 array whose
entry ``row * lanes + s`` belongs to row ``row`` of lane ``s`` (one Monte Carlo run per
lane): the lane axis is last and contiguous, so a loop over lanes is one vector operation,
and row distances are compile-time multiples of the lane count. Indices are unsigned
(:func:`u64`) and arrays start on cache-line boundaries (:func:`zeros_aligned`), so that LLVM
sees a plain affine address pattern and vectorizes nearly every loop. Loops over a
matrix's rows or columns are cut by :func:`chunks` into short constant loops it unrolls.
"""

from __future__ import annotations

import numpy as np

from resnet_mc.kernels._jit import jit, jit_inline

#: Entries per unrolled chunk of a loop over a matrix's rows or columns.
CHUNK = 16
#: Lane arrays start on a multiple of this many doubles (64 bytes).
_ALIGN_DOUBLES = 8


@jit
def u64(index):
    """An index as uint64: Numba adds no negative-index wrap-around to unsigned indices,
    which keeps the address an affine function of the lane for LLVM's vectorizer."""
    return np.uint64(index)


@jit_inline
def chunks(size):
    """``(count, chunk, rest)``: a loop over ``size`` as ``count`` chunks of ``chunk``, then
    ``rest``.

    Called with a compile-time constant ``size``, all three are constants: LLVM fully
    unrolls the short loops, which lets it vectorize the loop over lanes around them with
    the partial sums held in registers.
    """
    chunk = min(size, CHUNK)
    return size // chunk, chunk, size % chunk


@jit
def zeros_aligned(size):
    """np.zeros(size) starting on a 64-byte boundary (a cache line; Numba aligns to 32).

    A lane row of 8 doubles then never straddles two cache lines, which matters for
    512-bit loads and stores.
    """
    buf = np.zeros(size + _ALIGN_DOUBLES)
    first = ((-buf.ctypes.data) % (8 * _ALIGN_DOUBLES)) // 8
    return buf[first:first + size]
