"""The controller's plain-float encoder arithmetic (control/servo.py: RateEstimator.update_values; the controller's
encoder read and back-EMF rates) gives the numpy answers bit for bit."""

from __future__ import annotations

import numpy as np

from kangaroo_pin.control.controller import Controller, ControllerConfig
from kangaroo_pin.control.servo import RateEstimator
from kangaroo_pin.sim.backend_sim import SimBackend, SimConfig


def test_rate_estimator_floats_equal_numpy_bit_for_bit() -> None:
    rng = np.random.default_rng(1)
    est = RateEstimator(3)
    prev, t_prev = None, None
    for k in range(200):
        t = 0.002 * k + rng.uniform(0.0, 1e-4)
        angles = rng.normal(0.0, 1.0, 3)
        rate = est.update(t, angles)
        if prev is not None:
            ref = (angles - prev) / (t - t_prev)
            assert rate.tobytes() == ref.tobytes()
            assert est.rate_values == tuple(ref.tolist())
        prev, t_prev = angles.copy(), t
    before = est.rate.copy()
    est.update(t_prev - 1e-3, np.zeros(3))  # a stamp that goes back: the rates stay
    assert est.rate.tobytes() == before.tobytes()


def test_controller_encoder_read_equals_numpy_reference_on_a_closed_loop() -> None:
    """Each tick's angles, rates and back-EMF rates against the arrays the controller computed before its float
    path: np.array of the encoders, (angles - prev) / dt and 2 r_k - r_(k-1)."""
    backend = SimBackend(SimConfig(keep_truth_log=False))
    ctl = Controller(ControllerConfig(mode="closed-loop"))
    calls: list[tuple] = []
    read = ctl._read_encoders

    def recorded(sample, shift=0.0):  # type: ignore[no-untyped-def]
        emf = read(sample, shift)
        calls.append((sample.encoders, shift, ctl._angles.copy(), ctl._rates.rate.copy(), emf))
        return emf

    ctl._read_encoders = recorded  # type: ignore[method-assign]
    s = backend.reset(3)
    for _ in range(600):
        s = backend.step(ctl.step(s))
    prev_angles = prev_t = prev_rates = None
    rates_ref = np.zeros(3)
    moving = 0
    for enc, shift, angles_c, rates_c, emf in calls:
        angles = np.array([enc.hip_left_rad, enc.hip_right_rad, enc.tail_rad])
        t_enc = enc.t_s + shift
        if prev_angles is not None and t_enc > prev_t:
            rates_ref = (angles - prev_angles) / (t_enc - prev_t)
        emf_ref = 2.0 * rates_ref - prev_rates if prev_rates is not None else rates_ref
        assert angles_c.tobytes() == angles.tobytes()
        assert rates_c.tobytes() == rates_ref.tobytes()
        assert np.array(emf).tobytes() == emf_ref.tobytes()
        moving += bool(np.any(emf_ref != 0.0))
        prev_angles, prev_t, prev_rates = angles, t_enc, rates_ref.copy()
    assert len(calls) == 600 and moving > 500
