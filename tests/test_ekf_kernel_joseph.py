"""The EKF's Joseph-form kernel equals filterpy's ExtendedKalmanFilter.update bit for bit (the readable reference
the filter used before), on covariances from 1e-12 to 1e2 in scale and innovations of either sign and zero; the
compiled joseph_symmetric the filter runs equals that reference to rounding."""

from __future__ import annotations

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from kangaroo_pin.control.controller import Controller, ControllerConfig
from kangaroo_pin.estimation import PitchEkf
from kangaroo_pin.estimation.kernels import joseph_scalar_update, joseph_symmetric
from kangaroo_pin.sim.backend_sim import SimBackend, SimConfig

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


def _relative_gap(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / max(float(np.max(np.abs(b))), 1e-300))


def test_compiled_joseph_equals_the_reference_to_rounding() -> None:
    """joseph_symmetric = joseph_scalar_update then (P + P^T) / 2, within 1e-12 of the largest entry, on random
    covariances of the filter's range (standard deviations 1e-3 to 1, readings' 1e-3 to 3e-2: the Joseph form's
    rounding grows with ||K H|| ||P||, so on covariances of condition 1e14 both differ from the exact result by
    far more than from each other's rounding, and neither is the reference there)."""
    rng = np.random.default_rng(19)
    eye = np.eye(N)
    worst = 0.0
    for k in range(2000):
        A = rng.normal(size=(N, N)) * 10.0 ** rng.uniform(-3, 0, N)  # the filter's range of standard deviations
        P = A @ A.T + np.diag(rng.uniform(1e-8, 1e-6, N))
        x = rng.normal(size=N) * np.array([0.1, 0.01, 0.2, 1.0, 0.1])
        H = np.zeros(N)
        H[0], H[2] = rng.normal(0.0, 0.2), 1.0 / rng.uniform(0.7, 1.0)
        if k % 3 == 0:
            H = eye[0].copy()
        y, r = float(rng.normal(0.0, 0.01)), float(10.0 ** rng.uniform(-6, -3))
        xr, Pr = joseph_scalar_update(x, P, H.reshape(1, N), y, r, eye)
        xk, Pk = joseph_symmetric(x, P, H, y, r)
        assert np.array_equal(Pk, Pk.T)
        worst = max(worst, _relative_gap(xk, xr), _relative_gap(Pk, 0.5 * (Pr + Pr.T)))
    assert worst < 1e-12, worst


def test_pitch_ekf_updates_equal_the_reference_on_a_closed_loop_run() -> None:
    backend = SimBackend(SimConfig(keep_truth_log=False))
    ctl = Controller(ControllerConfig(mode="closed-loop"))
    ekf = ctl.ekf
    calls = []
    fast = ekf._joseph

    def record(x, P, H, y, r):
        calls.append((x.copy(), P.copy(), H.copy(), y, r))
        return fast(x, P, H, y, r)

    ekf._joseph = record  # type: ignore[method-assign]
    s = backend.reset(0)
    for _ in range(1000):
        s = backend.step(ctl.step(s))
    assert len(calls) > 200
    worst = 0.0
    for x, P, H, y, r in calls:
        xk, Pk = PitchEkf._joseph(ekf, x, P, H, y, r)
        xr, Pr = ekf._joseph_reference(x, P, H, y, r)
        worst = max(worst, float(np.max(np.abs(xk - xr) / np.maximum(np.abs(xr), 1e-300 + np.abs(x)))))
        worst = max(worst, _relative_gap(Pk, Pr))
    assert worst < 1e-12, worst
