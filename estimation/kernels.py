"""Kernels of the pitch EKF's hot path, each next to the readable reference it must equal.

:func:`propagate_covariance` is the prediction's ``P' = F P F^T + Q`` (5 x 5) as a plain loop. numpy hands each
of the two products to OpenBLAS's dgemm, which costs about 1 us of call overhead per product for 125 multiply-adds;
the compiled loop does the same arithmetic in one call (benchmarks/bench_ekf_kernel.py measures numpy, this loop
and a variant with fused multiply-adds; benchmarks/results/ekf_kernel.json). The result equals numpy's to rounding
(a few ulp), not bit for bit: OpenBLAS fuses the multiply-adds, this loop rounds each product.

:func:`predict` is the whole prediction of ``PitchEkf._predict_reference`` (state, Jacobian, covariance and the
extra input noise) in one compiled call: the same IEEE operations in the same order (numba does not fuse or
reorder them), bit-identical to it (``tests/test_ekf_kernel_predict.py``).

:func:`state_usable` is the filter's per-tick check that the state and the covariance are finite and the variances
positive, one call instead of three numpy reductions.

:func:`joseph_scalar_update` is filterpy's ``ExtendedKalmanFilter.update`` (Joseph form) for one scalar reading,
the same numpy operations on the same shapes in the same order, without the wrapper's per-call work (argument
checks, a ``scipy.linalg.inv`` of the 1 x 1 innovation variance, copies of the prior and the posterior, a deep copy
of the reading): bit-identical to it (``tests/test_ekf_kernel_joseph.py``), about a third of its cost
(benchmarks/results/ekf_kernel.json). It stays the readable reference of :func:`joseph_symmetric`.

:func:`joseph_symmetric` is the same update followed by the filter's symmetrisation ``(P' + P'^T) / 2``, compiled
in one call (plain loops: the products in another order than OpenBLAS's, so equal to the reference to rounding,
within 1e-12 relative, not bit for bit: ``tests/test_ekf_kernel_joseph.py``). The pitch EKF runs it for every IR
and pitch update and for each stored update its delayed-reading replay re-applies.

:func:`frozen_record` builds a frozen dataclass's instance (the tick's estimate, the QP's result) from every field
by name without the generated ``__init__``, which sets each field through ``object.__setattr__`` (about 0.3 us a
field: 4 us of a tick's 13-field estimate); its reference is ``cls(**values)``, which it equals field for field
(``tests/test_record_fast.py``).
"""

from __future__ import annotations

import math
from typing import Any, TypeVar

import numpy as np
from numba import njit

from kangaroo_pin import compile_notice

compile_notice.install()

_Record = TypeVar("_Record")


def frozen_record(cls: type[_Record], values: dict[str, Any]) -> _Record:
    """``cls(**values)`` for a frozen dataclass without ``__post_init__`` or slots, ``values`` naming every field
    (module docstring): the instance's ``__dict__`` filled at once."""
    obj = object.__new__(cls)
    obj.__dict__.update(values)
    return obj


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


@njit(cache=True)
def predict(
    x: np.ndarray,
    P: np.ndarray,
    Q: np.ndarray,
    dt: float,
    omega: float,
    fx: float,
    fz: float,
    gyro_extra: float,
    accel_extra: float,
    g: float,
    x_out: np.ndarray,
    P_out: np.ndarray,
) -> None:
    """The EKF's prediction over ``dt`` [s] with gyro rate ``omega`` [rad/s], specific force (fx, fz) [m/s^2] and
    the extra input variances (gyro [rad^2/s^2], accelerometer [m^2/s^4]; 0: none), gravity ``g`` [m/s^2].

    x = (pitch, gyro bias, IMU height, vertical velocity, accel z bias); x_out, P_out (new arrays, not aliasing
    the inputs) receive the predicted state and ``F P F^T + Q`` plus the extra noise.
    """
    th, bg, h, v, ba = x[0], x[1], x[2], x[3], x[4]
    s, c = math.sin(th), math.cos(th)
    fzc = fz - ba
    a = -s * fx + c * fzc - g  # vertical acceleration of the IMU point [m/s^2]
    half_dt2 = 0.5 * dt * dt
    x_out[0] = th + (omega - bg) * dt
    x_out[1] = bg
    x_out[2] = h + v * dt + a * half_dt2
    x_out[3] = v + a * dt
    x_out[4] = ba
    a_th = -c * fx - s * fzc
    F = np.eye(5)
    F[0, 1] = -dt
    F[2, 0] = a_th * half_dt2
    F[2, 3] = dt
    F[2, 4] = -c * half_dt2
    F[3, 0] = a_th * dt
    F[3, 4] = -c * dt
    propagate_covariance(F, P, Q, P_out)
    if gyro_extra:
        P_out[0, 0] += gyro_extra * dt * dt
    if accel_extra:
        P_out[2, 2] += accel_extra * half_dt2 * half_dt2
        P_out[2, 3] += accel_extra * half_dt2 * dt
        P_out[3, 2] += accel_extra * half_dt2 * dt
        P_out[3, 3] += accel_extra * dt * dt


@njit(cache=True)
def state_usable(x: np.ndarray, P: np.ndarray) -> bool:
    """True when the sum of every element of ``x`` and ``P`` is finite (so every element is, and no overflow to
    inf happened on the way) and every diagonal element of ``P`` is positive."""
    total = 0.0
    for v in x:
        total += v
    n = P.shape[0]
    for i in range(n):
        for j in range(P.shape[1]):
            total += P[i, j]
    if not math.isfinite(total):
        return False
    for i in range(n):
        if not P[i, i] > 0.0:
            return False
    return True


@njit(cache=True)
def joseph_symmetric(x: np.ndarray, P: np.ndarray, H: np.ndarray, y: float, r: float) -> tuple[np.ndarray, np.ndarray]:
    """(x', (P' + P'^T) / 2) of :func:`joseph_scalar_update` for the (n,) measurement row ``H``, innovation ``y``
    and variance ``r`` (the reading's units squared), in new arrays; the inputs are not changed."""
    n = x.shape[0]
    pht = np.empty(n)
    s = r
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += P[i, j] * H[j]
        pht[i] = acc
    hph = 0.0
    for i in range(n):
        hph += H[i] * pht[i]
    si = 1.0 / (hph + s)
    K = np.empty(n)
    x_new = np.empty(n)
    for i in range(n):
        K[i] = pht[i] * si
        x_new[i] = x[i] + K[i] * y
    A = np.empty((n, n))  # I - K H
    for i in range(n):
        for j in range(n):
            A[i, j] = (1.0 if i == j else 0.0) - K[i] * H[j]
    AP = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            acc = 0.0
            for k in range(n):
                acc += A[i, k] * P[k, j]
            AP[i, j] = acc
    Pn = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            acc = 0.0
            for k in range(n):
                acc += AP[i, k] * A[j, k]
            Pn[i, j] = acc + K[i] * r * K[j]
    P_new = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            P_new[i, j] = 0.5 * (Pn[i, j] + Pn[j, i])
    return x_new, P_new
