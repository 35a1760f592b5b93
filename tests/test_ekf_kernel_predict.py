"""The EKF's compiled prediction (kernels.predict) equals its readable reference (PitchEkf._predict_reference)
bit for bit: state and covariance, with and without the extra input noise, over the range of inputs a run sees; the
compiled state check (kernels.state_usable) agrees with the numpy one on finite, non-finite and non-positive cases."""

from __future__ import annotations

import math

import numpy as np

from kangaroo_pin.estimation.ekf import PitchEkf
from kangaroo_pin.estimation.kernels import state_usable


def test_predict_kernel_is_the_reference_bit_for_bit() -> None:
    ekf = PitchEkf()
    rng = np.random.default_rng(18)
    for k in range(3000):
        x = rng.normal(size=5) * np.array([0.5, 0.02, 0.2, 1.5, 0.3])
        A = rng.normal(size=(5, 5)) * 10.0 ** rng.uniform(-6, 0, 5)
        P = A @ A.T + np.diag(rng.uniform(1e-12, 1e-6, 5))
        dt = 0.002 if k % 4 else float(rng.uniform(1e-4, 0.05))
        omega, fx, fz = (float(v) for v in rng.normal(0.0, [3.0, 20.0, 40.0]))
        extras = (0.0, 0.0) if k % 3 else (float(rng.uniform(0.0, 1.0)), float(rng.uniform(0.0, 50.0)))
        xk, Pk = ekf._predict(x, P, dt, omega, fx, fz, *extras)
        xr, Pr = ekf._predict_reference(x, P, dt, omega, fx, fz, *extras)
        assert np.array_equal(xk, xr) and np.array_equal(Pk, Pr), k


def _reference_usable(x: np.ndarray, P: np.ndarray) -> bool:
    """The filter's former check in numpy."""
    return math.isfinite(float(x.sum()) + float(P.sum())) and min(P.diagonal().tolist()) > 0.0


def test_state_check_kernel_agrees_with_the_numpy_check() -> None:
    rng = np.random.default_rng(7)
    bad = (math.nan, math.inf, -math.inf, 0.0, -1e-30, 1e308)
    for k in range(2000):
        x = rng.normal(size=5)
        A = rng.normal(size=(5, 5))
        P = A @ A.T + 1e-9 * np.eye(5)
        if k % 2:
            target = x if k % 4 == 1 else P
            target.flat[int(rng.integers(target.size))] = bad[int(rng.integers(len(bad)))]
        assert state_usable(x, P) == _reference_usable(x, P), (x, P)
