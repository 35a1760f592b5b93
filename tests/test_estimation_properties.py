"""Property tests (hypothesis): for any sequence of valid inputs the EKF's covariance stays symmetric positive
definite and its state finite; invalid inputs mixed in never change that."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from kangaroo_pin.estimation import PitchEkf, PitchEkfConfig
from kangaroo_pin.robot.ir_sensor import AdcConfig, IrConfig, ir_valid_code_range
from kangaroo_pin.robot.samples import ImuSample, IrSample, SensorSample
from kangaroo_pin.robot.sensor_geometry import sensor_geometry_from_model
from kangaroo_pin.robot.sensor_specs import ImuConfig

GEOMETRY = sensor_geometry_from_model()
IMU = ImuConfig()
CODES = ir_valid_code_range(IrConfig(), AdcConfig())

finite = dict(allow_nan=False, allow_infinity=False)
gyro = st.floats(-IMU.gyro_range_rad_per_s, IMU.gyro_range_rad_per_s, **finite)
accel = st.floats(-IMU.accel_range_m_per_s2, IMU.accel_range_m_per_s2, **finite)
code = st.integers(*CODES)
maybe_ir = st.one_of(st.none(), code)
step = st.tuples(
    st.floats(0.0, 0.01, **finite),  # dt [s] (0 allowed: two samples at the same time)
    st.booleans(),  # IMU reading present
    st.tuples(gyro, gyro, gyro),
    st.tuples(accel, accel, accel),
    maybe_ir,
    maybe_ir,
)


def assert_spd(P: np.ndarray) -> None:
    assert np.all(np.isfinite(P))
    assert np.allclose(P, P.T, rtol=0, atol=1e-12 * max(1.0, np.max(np.abs(P))))
    np.linalg.cholesky(P)  # raises if not positive definite
    assert np.min(np.linalg.eigvalsh(P)) > 0.0


def drive(steps, junk=None):
    f = PitchEkf(PitchEkfConfig(), model=GEOMETRY)
    t = 0.0
    for k, (dt, has_imu, g, a, front, rear) in enumerate(steps):
        t += dt
        imu = ImuSample(t, np.array(g), np.array(a)) if has_imu else None
        irf = IrSample(t, front, "ir_front") if front is not None else None
        irr = IrSample(t, rear, "ir_rear") if rear is not None else None
        est = f.update(SensorSample(t_s=t, imu=imu, ir_front=irf, ir_rear=irr, encoders=None))
        assert_spd(f.P)
        assert np.all(np.isfinite(f.x))
        assert est.covariance is not None and np.array_equal(est.covariance, f.P)
        if junk is not None and k % 5 == 4:
            for bad in junk(t):
                f.update(bad)
                assert_spd(f.P)
                assert np.all(np.isfinite(f.x))
    return f


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(step, min_size=1, max_size=120))
def test_covariance_stays_spd_for_any_valid_inputs(steps):
    drive(steps)


def _junk(t):
    nan_imu = ImuSample(t, np.array([math.nan, 0.0, 0.0]), np.array([0.0, 0.0, 9.8]))
    return [
        SensorSample(t_s=t - 1.0, imu=None, ir_front=None, ir_rear=None, encoders=None),  # time backwards
        SensorSample(t_s=math.inf, imu=None, ir_front=None, ir_rear=None, encoders=None),
        SensorSample(
            t_s=t,
            imu=nan_imu,
            ir_front=IrSample(t, 99999, "ir_front"),
            ir_rear=IrSample(t, -5, "ir_rear"),
            encoders=None,
        ),
    ]


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(step, min_size=5, max_size=60))
def test_invalid_inputs_mixed_in_never_break_the_covariance(steps):
    f = drive(steps, junk=_junk)
    assert f.rejection_counts.get("time_not_finite", 0) >= 1


@pytest.mark.slow
@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(step, min_size=1, max_size=400))
def test_covariance_stays_spd_long_sequences(steps):
    drive(steps)
