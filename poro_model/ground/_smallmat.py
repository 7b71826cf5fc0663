"""Batched small-matrix algebra.

numpy's batched ``linalg`` pays several hundred nanoseconds per 2x2 or 3x3 matrix; explicit
elementwise formulas on the matrix-first layout (n, n, N) used inside the stiffness hot loops
(each entry a contiguous vector over the N grid points) are much cheaper: ``mmf``, ``invf``,
``solvef``. Measured on the project machine, 3x3 complex: np.linalg.solve ~440 ns, ``mmf``
~30 ns per matrix (benchmarks/flexibility.py).
"""

from __future__ import annotations

import numpy as np

__all__ = ["mmf", "invf", "solvef"]


# ---- matrix-first layout (n, n, N) ----------------------------------------------------
def mmf(a, b) -> np.ndarray:
    """Matrix product of matrix-first arrays a (n, m, N) and b (m, p, N)."""
    n, m = a.shape[0], a.shape[1]
    p = b.shape[1]
    out = np.empty((n, p) + np.broadcast_shapes(a.shape[2:], b.shape[2:]), dtype=np.result_type(a, b))
    for i in range(n):
        for j in range(p):
            acc = a[i, 0] * b[0, j]
            for k in range(1, m):
                acc += a[i, k] * b[k, j]
            out[i, j] = acc
    return out


def invf(a) -> np.ndarray:
    """Inverse of matrix-first arrays (n, n, N), n <= 3, by cofactors."""
    n = a.shape[0]
    out = np.empty(a.shape, dtype=np.result_type(a, complex))
    if n == 1:
        out[0, 0] = 1.0 / a[0, 0]
        return out
    if n == 2:
        r = 1.0 / (a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0])
        out[0, 0] = a[1, 1] * r
        out[1, 1] = a[0, 0] * r
        out[0, 1] = -a[0, 1] * r
        out[1, 0] = -a[1, 0] * r
        return out
    if n == 3:
        a00, a01, a02 = a[0, 0], a[0, 1], a[0, 2]
        a10, a11, a12 = a[1, 0], a[1, 1], a[1, 2]
        a20, a21, a22 = a[2, 0], a[2, 1], a[2, 2]
        c00 = a11 * a22 - a12 * a21
        c01 = a12 * a20 - a10 * a22
        c02 = a10 * a21 - a11 * a20
        r = 1.0 / (a00 * c00 + a01 * c01 + a02 * c02)
        out[0, 0] = c00 * r
        out[1, 0] = c01 * r
        out[2, 0] = c02 * r
        out[0, 1] = (a02 * a21 - a01 * a22) * r
        out[1, 1] = (a00 * a22 - a02 * a20) * r
        out[2, 1] = (a01 * a20 - a00 * a21) * r
        out[0, 2] = (a01 * a12 - a02 * a11) * r
        out[1, 2] = (a02 * a10 - a00 * a12) * r
        out[2, 2] = (a00 * a11 - a01 * a10) * r
        return out
    return np.moveaxis(np.linalg.inv(np.moveaxis(a, (0, 1), (-2, -1))), (-2, -1), (0, 1))


def solvef(a, b) -> np.ndarray:
    """Solve a x = b for matrix-first a (n, n, N), b (n, p, N)."""
    return mmf(invf(a), b)
