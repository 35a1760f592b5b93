"""The EKF's Joseph-form kernel equals filterpy's ExtendedKalmanFilter.update bit for bit (the readable reference
the filter used before), on covariances from 1e-12 to 1e2 in scale and innovations of either sign and zero."""

from __future__ import annotations

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from kangaroo_pin.estimation.kernels import joseph_scalar_update

N = 5


def _filterpy(x: np.ndarray, P: np.ndarray, H: np.ndarray, y: float, r: float) -> tuple[np.ndarray, np.ndarray]:
    """The filter's former call: innovation y passed as z - h with z = 0 and h = 0 - y."""
    fp = ExtendedKalmanFilter(dim_x=N, dim_z=1)
    fp.x, fp.P = x, P
    fp.update(np.zeros(1), HJacobian=lambda _x: H, Hx=lambda _x: np.zeros(1) - y, R=np.array(((r,),)))
    return fp.x, fp.P


def test_joseph_kernel_is_filterpy_bit_for_bit() -> None:
    rng = np.random.default_rng(18)
    eye = np.eye(N)
    for k in range(3000):
        A = rng.normal(size=(N, N)) * 10.0 ** rng.uniform(-6, 1, N)
        P = A @ A.T + np.diag(rng.uniform(1e-12, 1e-6, N))
        x = rng.normal(size=N) * np.array([0.1, 0.01, 0.2, 1.0, 0.1])
        H = np.zeros((1, N))
        H[0, 0], H[0, 2] = rng.normal(0.0, 0.2), 1.0 / rng.uniform(0.7, 1.0)  # an IR row: pitch and height
        if k % 3 == 0:
            H = np.zeros((1, N))
            H[0, 0] = 1.0  # a pitch reading (the accelerometer's)
        y = 0.0 if k % 50 == 0 else (-0.0 if k % 50 == 1 else float(rng.normal(0.0, 0.01)))
        r = float(10.0 ** rng.uniform(-8, -3))
        xk, Pk = joseph_scalar_update(x, P, H, y, r, eye)
        xr, Pr = _filterpy(x.copy(), P.copy(), H, y, r)
        assert np.array_equal(xk, xr) and np.array_equal(Pk, Pr), k
        assert np.array_equal(np.signbit(xk), np.signbit(xr))


def test_joseph_kernel_leaves_its_inputs() -> None:
    rng = np.random.default_rng(3)
    A = rng.normal(size=(N, N))
    P = A @ A.T
    x = rng.normal(size=N)
    H = rng.normal(size=(1, N))
    P0, x0 = P.copy(), x.copy()
    joseph_scalar_update(x, P, H, 0.01, 1e-4, np.eye(N))
    assert np.array_equal(P, P0) and np.array_equal(x, x0)
