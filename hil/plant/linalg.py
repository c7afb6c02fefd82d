"""Small dense linear algebra for the Newton iteration: LU with partial pivoting.

The matrices are the plant's Newton matrices (NY x NY, a dozen rows), factored and
solved in place without allocation. The size is the compile-time constant ``NY``, so
the compiler unrolls and vectorises the loops, and the factorisation keeps the
reciprocals of the pivots on the diagonal, so that a solve has no division in its
dependency chain (back substitution multiplies).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from firmware_model.slots import NY


@njit(cache=True)
def lu_factor(a: np.ndarray, piv: np.ndarray) -> bool:
    """In-place LU with partial pivoting of the NY x NY matrix ``a``; False if singular.

    On return the strict lower triangle holds L (unit diagonal), the strict upper
    triangle U and the diagonal the reciprocals 1/U[k, k].
    """
    for k in range(NY):
        m = k
        big = abs(a[k, k])
        for i in range(k + 1, NY):
            if abs(a[i, k]) > big:
                big = abs(a[i, k])
                m = i
        piv[k] = m
        if big == 0.0:
            return False
        if m != k:
            for j in range(NY):
                t = a[k, j]
                a[k, j] = a[m, j]
                a[m, j] = t
        inv = 1.0 / a[k, k]
        for i in range(k + 1, NY):
            a[i, k] *= inv
            f = a[i, k]
            if f != 0.0:
                for j in range(k + 1, NY):
                    a[i, j] -= f * a[k, j]
        a[k, k] = inv
    return True


@njit(cache=True)
def lu_solve(a: np.ndarray, piv: np.ndarray, b: np.ndarray) -> None:
    """Solve in place a x = b with the factors from :func:`lu_factor`.

    Column by column: each solved unknown updates all later (earlier) ones at once, so
    the updates are independent of each other and the dependency chain is NY long,
    not NY^2/2 as in a row-by-row dot product.
    """
    for k in range(NY):
        m = piv[k]
        t = b[k]
        b[k] = b[m]
        b[m] = t
    for j in range(NY):
        bj = b[j]
        for i in range(j + 1, NY):
            b[i] -= a[i, j] * bj
    for j in range(NY - 1, -1, -1):
        bj = b[j] * a[j, j]
        b[j] = bj
        for i in range(j):
            b[i] -= a[i, j] * bj
