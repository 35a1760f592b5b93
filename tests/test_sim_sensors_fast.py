"""The sensor suite's fault-free fast path (Python floats) against its readable numpy reference: bit for bit the
same readings, biases and random stream, on the sensor truths of a closed-loop run and on crafted values (ties of
the quantisation, signed zeros, saturation, non-finite truths)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from kangaroo_pin.control.controller import Controller, ControllerConfig
from kangaroo_pin.sim.backend_sim import SimBackend, SimConfig, default_sensor_config
from kangaroo_pin.sim.sensor_truth import SensorTruth
from kangaroo_pin.sim.sensors import SensorSuite, _quantised


def _same(a: object, b: object) -> bool:
    """Equal readings: arrays with the same bits (NaN equal to NaN, the sign of zeros compared)."""
    if a is None or b is None:
        return a is b
    for f in dataclasses.fields(a):  # type: ignore[arg-type]
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            if not (np.array_equal(x, y, equal_nan=True) and np.array_equal(np.signbit(x), np.signbit(y))):
                return False
        elif isinstance(x, float):
            if not (x == y or (math.isnan(x) and math.isnan(y))) or math.copysign(1, x) != math.copysign(1, y):
                return False
        elif x != y:
            return False
    return True


def _truths(ticks: int) -> list[SensorTruth]:
    backend = SimBackend(SimConfig(keep_truth_log=False))
    ctl = Controller(ControllerConfig(mode="closed-loop"))
    s = backend.reset(0)
    out = []
    for _ in range(ticks):
        s = backend.step(ctl.step(s))
        out.append(backend.sensor_truth)
    return out


def test_fast_path_is_the_reference_bit_for_bit_on_a_closed_loop_run() -> None:
    truths = _truths(1200)
    fast = SensorSuite(default_sensor_config(), np.random.default_rng(5))
    ref = SensorSuite(default_sensor_config(), np.random.default_rng(5))
    ref.use_fast_path = False
    for k, tr in enumerate(truths):
        a, b = fast.sample(tr), ref.sample(tr)
        assert a.t_s == b.t_s
        for name in ("imu", "ir_front", "ir_rear", "encoders"):
            assert _same(getattr(a, name), getattr(b, name)), (k, name)
        assert np.array_equal(fast.gyro_bias_rad_per_s, ref.gyro_bias_rad_per_s)
        assert np.array_equal(fast.accel_bias_m_per_s2, ref.accel_bias_m_per_s2)
    assert fast._rng.bit_generator.state == ref._rng.bit_generator.state


def test_quantised_equals_numpy_on_ties_zeros_saturation_and_non_finite_values() -> None:
    lsb, lim = 0.25, 2.0
    values = [0.125, -0.125, 0.375, -0.375, 0.0, -0.0, -0.01, 0.01, 1.99, 2.2, -2.2, 1e300, -1e300]
    values += [math.inf, -math.inf, math.nan, 5e-324, -5e-324, 0.12499999999999999]
    for v in values:
        ref = float(np.minimum(np.maximum(np.round(np.float64(v) / lsb) * lsb, -lim), lim))
        got = _quantised(v, lsb, lim)
        assert (got == ref or (math.isnan(got) and math.isnan(ref))) and math.copysign(1, got) == math.copysign(
            1, ref
        ), v
