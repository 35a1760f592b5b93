"""The 3-D attitude EKF's prediction in one compiled call, next to its readable reference.

:func:`predict_3d` is :func:`kangaroo_pin.estimation.attitude_model.predict_nominal` plus
:func:`~kangaroo_pin.estimation.attitude_model.error_transition` plus ``F P F^T + Q`` and the extra input noise,
the way :func:`kangaroo_pin.estimation.kernels.predict` is the sagittal filter's. The reference computes the
rotation's exponential and its right Jacobian with Pinocchio (``exp3``, ``Jexp3``); here they are the closed forms
(Rodrigues; ``J_r = I - (1 - cos t)/t^2 [w]x + (t - sin t)/t^3 [w]x^2``, their Taylor series below 1e-4 rad), so
the two agree to rounding (``tests/test_estimation_attitude.py`` checks 1e-12), not bit for bit. A step costs
about 5 us against ~60 us for the numpy reference (per-element work on 3-vectors and an 11 x 11 product).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from kangaroo_pin import compile_notice
from kangaroo_pin.estimation.kernels import propagate_covariance

compile_notice.install()

__all__ = ["predict_3d"]


@njit(cache=True)
def _exp_and_right_jacobian(w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(Exp(w), J_r(w)) of a rotation vector w [rad] (3 x 3 each)."""
    t2 = w[0] * w[0] + w[1] * w[1] + w[2] * w[2]
    t = math.sqrt(t2)
    K = np.zeros((3, 3))
    K[0, 1], K[0, 2], K[1, 0], K[1, 2], K[2, 0], K[2, 1] = -w[2], w[1], w[2], -w[0], -w[1], w[0]
    K2 = K @ K
    if t < 1e-4:
        a, b, c = 1.0 - t2 / 6.0, 0.5 - t2 / 24.0, 1.0 / 6.0 - t2 / 120.0
    else:
        a, b, c = math.sin(t) / t, (1.0 - math.cos(t)) / t2, (t - math.sin(t)) / (t2 * t)
    E = np.eye(3) + a * K + b * K2
    J = np.eye(3) - b * K + c * K2
    return E, J


@njit(cache=True)
def predict_3d(
    x: np.ndarray,
    P: np.ndarray,
    Q: np.ndarray,
    dt: float,
    omega: np.ndarray,
    f: np.ndarray,
    gyro_extra: float,
    accel_extra: float,
    g: float,
    x_out: np.ndarray,
    P_out: np.ndarray,
) -> None:
    """The 3-D EKF's prediction over ``dt`` [s] with the gyro reading ``omega`` (3,) [rad/s], accelerometer reading
    ``f`` (3,) [m/s^2], extra input variances (gyro per axis [rad^2/s^2], vertical accelerometer [m^2/s^4]) and
    gravity ``g`` [m/s^2]; x_out (17,) and P_out (11, 11) receive the prediction (no aliasing of the inputs)."""
    R = x[0:9].copy().reshape(3, 3)
    w = (omega - x[9:12]) * dt
    E, J = _exp_and_right_jacobian(w)
    Rn = R @ E
    fc = f - x[14:17]
    wf = R @ fc
    a = wf[2] - g
    h2 = 0.5 * dt * dt
    x_out[:] = x
    x_out[0:9] = Rn.reshape(9)
    x_out[12] = x[12] + x[13] * dt + a * h2
    x_out[13] = x[13] + a * dt
    F = np.eye(11)
    F[0:3, 3:6] = -(Rn @ J) * dt
    da = (wf[1], -wf[0], 0.0)
    for k in range(3):
        F[6, k] = da[k] * h2
        F[7, k] = da[k] * dt
        F[6, 8 + k] = -R[2, k] * h2
        F[7, 8 + k] = -R[2, k] * dt
    F[6, 7] = dt
    propagate_covariance(F, P, Q, P_out)
    if gyro_extra:
        for k in range(3):
            P_out[k, k] += gyro_extra * dt * dt
    if accel_extra:
        P_out[6, 6] += accel_extra * h2 * h2
        P_out[6, 7] += accel_extra * h2 * dt
        P_out[7, 6] += accel_extra * h2 * dt
        P_out[7, 7] += accel_extra * dt * dt
