"""The matrix-vector product and the linear solve of the step's small dense arrays (14 coordinates,
30 leg rows), written out for numba instead of ``@`` and ``np.linalg.solve``, which call BLAS and
LAPACK through SciPy, whose import (about 0.18 s) would be the largest part of starting the compiled
mechanics (compiled.py); the step's other products are written out where they are used. At these
sizes the loops are as fast as the library calls. The results agree with NumPy's to rounding
(tests/test_compiled.py)."""

from __future__ import annotations

import numpy as np

from ..compiled import njit


@njit
def matvec(a, x):
    """a @ x for a 2-D ``a``."""
    out = np.zeros(a.shape[0])
    for i in range(a.shape[0]):
        s = 0.0
        for j in range(a.shape[1]):
            s += a[i, j] * x[j]
        out[i] = s
    return out


@njit
def solve(a, b):
    """x with a x = b: Gaussian elimination with partial pivoting (LAPACK's dgesv does the same; of
    equal pivots the first). A singular ``a`` gives x = NaN: Newton's line search then finds no
    descent and the step is split (world.py), where a ZeroDivisionError would end the run."""
    n = b.size
    lu = a.copy()
    x = b.copy()
    for k in range(n):
        p = k
        big = abs(lu[k, k])
        for i in range(k + 1, n):
            if abs(lu[i, k]) > big:
                p, big = i, abs(lu[i, k])
        if p != k:
            for j in range(n):
                lu[k, j], lu[p, j] = lu[p, j], lu[k, j]
            x[k], x[p] = x[p], x[k]
        pivot = lu[k, k]
        if pivot == 0.0:
            x[:] = np.nan
            return x
        for i in range(k + 1, n):
            f = lu[i, k] / pivot
            if f != 0.0:
                for j in range(k + 1, n):
                    lu[i, j] -= f * lu[k, j]
                x[i] -= f * x[k]
    for k in range(n - 1, -1, -1):
        s = x[k]
        for j in range(k + 1, n):
            s -= lu[k, j] * x[j]
        x[k] = s / lu[k, k]
    return x
