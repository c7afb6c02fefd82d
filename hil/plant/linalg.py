"""Small dense linear algebra for the Newton iteration: LU with partial pivoting.

The matrices are the plant's Newton matrices (NY x NY, a dozen rows), factored and
solved in place without allocation. Their size is a compile-time constant, so the
compiler unrolls the loops; the factor keeps the reciprocals of U's diagonal, so that a
solve (once every Newton iteration) multiplies instead of dividing.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from firmware_model import slots as L

N = L.NY  # the matrices' size


@njit(cache=True, error_model="numpy")
def lu_factor(a: np.ndarray, piv: np.ndarray) -> bool:
    """In-place LU with partial pivoting of an N x N matrix (U's diagonal stored as
    reciprocals, the pivot rows in ``piv``, a float array); False if singular."""
    n = N
    for k in range(n):
        m = k
        big = abs(a[k, k])
        for i in range(k + 1, n):
            if abs(a[i, k]) > big:
                big = abs(a[i, k])
                m = i
        piv[k] = m
        if big == 0.0:
            return False
        if m != k:
            for j in range(n):
                t = a[k, j]
                a[k, j] = a[m, j]
                a[m, j] = t
        inv = 1.0 / a[k, k]
        for i in range(k + 1, n):
            a[i, k] *= inv
            f = a[i, k]
            if f != 0.0:
                for j in range(k + 1, n):
                    a[i, j] -= f * a[k, j]
        a[k, k] = inv
    return True


@njit(cache=True, error_model="numpy")
def lu_solve(a: np.ndarray, piv: np.ndarray, b: np.ndarray) -> None:
    """Solve in place a x = b with the factors from :func:`lu_factor`."""
    n = N
    for k in range(n):
        m = int(piv[k])
        t = b[k]
        b[k] = b[m]
        b[m] = t
    for j in range(n):
        bj = b[j]
        for i in range(j + 1, n):
            b[i] -= a[i, j] * bj
    for j in range(n - 1, -1, -1):
        bj = b[j] * a[j, j]
        b[j] = bj
        for i in range(j):
            b[i] -= a[i, j] * bj
