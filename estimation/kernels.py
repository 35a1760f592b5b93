"""Kernels of the pitch EKF's hot path, each next to the readable reference it must equal.

:func:`propagate_covariance` is the prediction's ``P' = F P F^T + Q`` (5 x 5) as a plain loop. numpy hands each
of the two products to OpenBLAS's dgemm, which costs about 1 us of call overhead per product for 125 multiply-adds;
the compiled loop does the same arithmetic in one call (benchmarks/bench_ekf_kernel.py measures numpy, this loop
and a variant with fused multiply-adds; benchmarks/results/ekf_kernel.json). The result equals numpy's to rounding
(a few ulp), not bit for bit: OpenBLAS fuses the multiply-adds, this loop rounds each product.

:func:`joseph_scalar_update` is filterpy's ``ExtendedKalmanFilter.update`` (Joseph form) for one scalar reading,
the same numpy operations on the same shapes in the same order, without the wrapper's per-call work (argument
checks, a ``scipy.linalg.inv`` of the 1 x 1 innovation variance, copies of the prior and the posterior, a deep copy
of the reading): bit-identical to it (``tests/test_ekf_kernel_joseph.py``), about a third of its cost
(benchmarks/results/ekf_kernel.json).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from kangaroo_pin import compile_notice

compile_notice.install()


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


def joseph_scalar_update(
    x: np.ndarray, P: np.ndarray, H: np.ndarray, y: float, r: float, eye: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(x', P') after one scalar reading with innovation ``y`` and variance ``r`` (the reading's units squared):
    K = P H^T / (H P H^T + r), x' = x + K y, P' = (I - K H) P (I - K H)^T + K r K^T, the Joseph form.

    Args:
        x: (n,) state; P: (n, n) covariance; H: (1, n) measurement Jacobian; eye: (n, n) identity.
    The arithmetic is filterpy's, operation by operation: its innovation ``z - h(x)`` is formed as
    ``0 - (0 - y)`` (what the filter passes it), its ``inv`` of the 1 x 1 variance is the reciprocal LAPACK
    computes. Returns new arrays; the inputs are not changed.
    """
    PHT = np.dot(P, H.T)
    SI = np.array(((1.0 / (np.dot(H, PHT)[0, 0] + r),),))
    K = PHT.dot(SI)
    yv = np.array((0.0 - (0.0 - y),))
    x_new = x + np.dot(K, yv)
    I_KH = eye - np.dot(K, H)
    R = np.array(((r,),))
    P_new = np.dot(I_KH, P).dot(I_KH.T) + np.dot(K, R).dot(K.T)
    return x_new, P_new
