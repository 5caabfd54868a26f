"""Allocation-free small linear algebra for numba kernels (3x3 by Cramer's rule).

Hand-written because ``np.linalg.solve`` allocates and calls LAPACK, which costs
more than the whole dynamics evaluation at these sizes.
"""

from __future__ import annotations

from numba import njit

#: Only "approximate functions": lets LLVM fuse sin/cos into one sincos call (on this libm the values
#: were bit-identical to plain sin/cos over 1e6 samples; every accuracy test runs with it). No nnan/ninf:
#: the NaN checks must stay.
_FM = {"afn"}


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM, inline="always")
def solve3o(a00, a01, a02, a10, a11, a12, a20, a21, a22, b0, b1, b2, out, off):
    """:func:`solve3` writing the solution to ``out[off:off + 3]`` (no array views needed)."""
    c00 = a11 * a22 - a12 * a21
    c01 = a12 * a20 - a10 * a22
    c02 = a10 * a21 - a11 * a20
    det = a00 * c00 + a01 * c01 + a02 * c02
    if det == 0.0:
        return 0.0
    inv = 1.0 / det
    c10 = a02 * a21 - a01 * a22
    c11 = a00 * a22 - a02 * a20
    c12 = a01 * a20 - a00 * a21
    c20 = a01 * a12 - a02 * a11
    c21 = a02 * a10 - a00 * a12
    c22 = a00 * a11 - a01 * a10
    out[off] = (c00 * b0 + c10 * b1 + c20 * b2) * inv
    out[off + 1] = (c01 * b0 + c11 * b1 + c21 * b2) * inv
    out[off + 2] = (c02 * b0 + c12 * b1 + c22 * b2) * inv
    return det


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM, inline="always")
def solve3(a00, a01, a02, a10, a11, a12, a20, a21, a22, b0, b1, b2, out):
    """Solve a 3x3 system into ``out[0:3]``; returns the determinant (0: singular, ``out`` untouched)."""
    return solve3o(a00, a01, a02, a10, a11, a12, a20, a21, a22, b0, b1, b2, out, 0)


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM, inline="always")
def inv3(A, out):
    """Inverse of a 3x3 array into ``out``; returns the determinant."""
    c00 = A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1]
    c01 = A[1, 2] * A[2, 0] - A[1, 0] * A[2, 2]
    c02 = A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0]
    det = A[0, 0] * c00 + A[0, 1] * c01 + A[0, 2] * c02
    if det == 0.0:
        return 0.0
    inv = 1.0 / det
    out[0, 0] = c00 * inv
    out[1, 0] = c01 * inv
    out[2, 0] = c02 * inv
    out[0, 1] = (A[0, 2] * A[2, 1] - A[0, 1] * A[2, 2]) * inv
    out[1, 1] = (A[0, 0] * A[2, 2] - A[0, 2] * A[2, 0]) * inv
    out[2, 1] = (A[0, 1] * A[2, 0] - A[0, 0] * A[2, 1]) * inv
    out[0, 2] = (A[0, 1] * A[1, 2] - A[0, 2] * A[1, 1]) * inv
    out[1, 2] = (A[0, 2] * A[1, 0] - A[0, 0] * A[1, 2]) * inv
    out[2, 2] = (A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]) * inv
    return det

