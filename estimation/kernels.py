"""Compiled (numba) kernels of the pitch EKF's hot path.

:func:`propagate_covariance` is the prediction's ``P' = F P F^T + Q`` (5 x 5) as a plain loop. numpy hands each
of the two products to OpenBLAS's dgemm, which costs about 1 us of call overhead per product for 125 multiply-adds;
the compiled loop does the same arithmetic in one call (benchmarks/bench_ekf_kernel.py measures numpy, this loop
and a variant with fused multiply-adds; benchmarks/results/ekf_kernel.json). The result equals numpy's to rounding
(a few ulp), not bit for bit: OpenBLAS fuses the multiply-adds, this loop rounds each product.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def propagate_covariance(F: np.ndarray, P: np.ndarray, Q: np.ndarray, out: np.ndarray) -> None:
    """out = (F P) F^T + Q for square float64 matrices (the covariance's units; F dimensionless per step).

    ``out`` must not alias F, P or Q.
    """
    n = F.shape[0]
    FP = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            acc = 0.0
            for k in range(n):
                acc += F[i, k] * P[k, j]
            FP[i, j] = acc
    for i in range(n):
        for j in range(n):
            acc = 0.0
            for k in range(n):
                acc += FP[i, k] * F[j, k]
            out[i, j] = acc + Q[i, j]
