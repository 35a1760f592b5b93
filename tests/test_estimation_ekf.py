"""The pitch EKF on synthetic signals: geometry from the URDF, Jacobians, Joseph form against filterpy, the delayed
IR replay against an in-time oracle, quasi-static gravity updates, and bad inputs."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from filterpy.kalman import ExtendedKalmanFilter

from kangaroo_pin.errors import EstimationError, ParameterError
from kangaroo_pin.estimation import PitchEkf, PitchEkfConfig
from kangaroo_pin.estimation import ekf as ekf_mod
from kangaroo_pin.estimation.kernels import propagate_covariance
from kangaroo_pin.model import load_robot
from kangaroo_pin.robot.ir_sensor import (
    AdcConfig,
    IrConfig,
    adc_code_from_voltage,
    ir_valid_code_range,
    ir_voltage_from_distance,
)
from kangaroo_pin.robot.samples import ImuSample, IrSample, SensorSample
from kangaroo_pin.robot.sensor_geometry import sensor_geometry_from_model
from kangaroo_pin.sim.sensors import SensorSuiteConfig

G = 9.81  # the filter's default gravity (the simulated world's)
TICK = 0.002
NOISE_FREE = {"frozen_false_alarm_probability": 0.0}
"""Noise-free synthetic IMU readings repeat exactly, which is what a frozen IMU does: these tests switch the frozen
detector off (tests/test_estimation_faults.py exercises it on noisy data)."""
DEG = math.pi / 180


@pytest.fixture(scope="module")
def geometry():
    return sensor_geometry_from_model()


def imu(t, rate=0.0, f=(0.0, 0.0, G)):
    return ImuSample(t_s=t, gyro_rad_per_s=np.array([0.0, rate, 0.0]), accel_m_per_s2=np.array(f, dtype=float))


def ir_code(distance_m: float) -> int:
    return adc_code_from_voltage(ir_voltage_from_distance(distance_m, IrConfig()), AdcConfig())


def sample(t, imu_s=None, front=None, rear=None):
    return SensorSample(t_s=t, imu=imu_s, ir_front=front, ir_rear=rear, encoders=None)


# ---------------------------------------------------------------------------------------------- geometry
def test_geometry_comes_from_the_urdf(geometry):
    robot = load_robot()
    p = robot.params
    assert geometry.baseline_m == pytest.approx(p.ir_baseline_m, abs=1e-9)
    q = robot.nominal_configuration(z=0.5)
    imu_z = robot.frame_placement(q, "imu").translation[2]
    hip_z = robot.frame_placement(q, "base_link").translation[2]
    assert geometry.lever_arm_z_m == pytest.approx(np.full(2, hip_z - 0.04 - imu_z), abs=1e-9)
    assert np.allclose(geometry.beam_z, -1.0) and np.allclose(geometry.beam_x, 0.0, atol=1e-12)
    # range = sensor height / cos(pitch) for a downward beam
    th, h = 0.07, 0.2
    hs = h - math.sin(th) * geometry.lever_arm_x_m + math.cos(th) * geometry.lever_arm_z_m
    assert geometry.ranges_m(th, h) == pytest.approx(hs / math.cos(th))


def test_ir_jacobian_matches_finite_differences(geometry):
    f = PitchEkf(model=geometry)
    x = np.array([0.05, 0.01, 0.16, -0.3, 0.02])
    for i in range(2):
        r, H = f._ir_model(x, i)
        assert r == pytest.approx(geometry.ranges_m(x[0], x[2])[i], rel=1e-12)
        num = np.zeros(5)
        for j in range(5):
            d = np.zeros(5)
            d[j] = 1e-7
            num[j] = (f._ir_model(x + d, i)[0] - f._ir_model(x - d, i)[0]) / 2e-7
        assert H == pytest.approx(num, rel=1e-6, abs=1e-9)


def test_predict_jacobian_matches_finite_differences(geometry):
    f = PitchEkf(model=geometry)
    x = np.array([0.08, 0.01, 0.16, -0.3, 0.05])
    args = (0.002, 0.7, 3.0, 25.0, 0.0, 0.0)
    P0 = np.eye(5)
    _, P = f._predict(x, P0, *args)
    F = np.zeros((5, 5))
    for j in range(5):
        d = np.zeros(5)
        d[j] = 1e-6
        F[:, j] = (f._predict(x + d, P0, *args)[0] - f._predict(x - d, P0, *args)[0]) / 2e-6
    Q = f._process_noise(0.002)
    assert P == pytest.approx(F @ F.T + Q, rel=1e-6, abs=1e-10)


def test_covariance_kernel_equals_numpy():
    """The compiled F P F^T + Q agrees with numpy to rounding, on covariances from 1e-12 to 1e2 in scale."""
    rng = np.random.default_rng(11)
    out = np.empty((5, 5))
    for _ in range(2000):
        F = np.eye(5) + rng.normal(0, 0.01, (5, 5))
        A = rng.normal(size=(5, 5)) * 10.0 ** rng.uniform(-6, 1, 5)
        P = A @ A.T
        Q = np.diag(rng.uniform(1e-10, 1e-4, 5))
        propagate_covariance(F, P, Q, out)
        ref = F @ P @ F.T + Q
        assert np.allclose(out, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())
        assert np.allclose(out, out.T, rtol=1e-12, atol=1e-12 * np.abs(ref).max())


def test_joseph_update_equals_filterpy(geometry):
    f = PitchEkf(model=geometry)
    rng = np.random.default_rng(5)
    for _ in range(20):
        A = rng.normal(size=(5, 5))
        P = A @ A.T * 1e-3 + np.eye(5) * 1e-6
        x = np.array([rng.normal(0, 0.05), 0.0, 0.15 + rng.normal(0, 0.01), 0.0, 0.0])
        z, R = 0.12 + rng.normal(0, 0.003), 3e-6
        xa, Pa = f._apply(x, P, ("ir", 0, z, R))
        ref = ExtendedKalmanFilter(dim_x=5, dim_z=1)
        ref.x, ref.P = x.copy(), P.copy()
        ref.update(
            np.array([z]),
            HJacobian=lambda s: f._ir_model(s, 0)[1].reshape(1, 5),
            Hx=lambda s: np.array([f._ir_model(s, 0)[0]]),
            R=np.array([[R]]),
        )
        assert xa == pytest.approx(ref.x, rel=1e-10, abs=1e-14)
        assert Pa == pytest.approx(ref.P, rel=1e-8, abs=1e-16)
        # and the textbook Joseph form, written out independently
        pred, H = f._ir_model(x, 0)
        S = H @ P @ H + R
        K = P @ H / S
        IKH = np.eye(5) - np.outer(K, H)
        assert xa == pytest.approx(x + K * (z - pred), rel=1e-10, abs=1e-14)
        assert Pa == pytest.approx(IKH @ P @ IKH.T + R * np.outer(K, K), rel=1e-8, abs=1e-16)
        np.linalg.cholesky(Pa)


# ---------------------------------------------------------------------------------------------- delayed IR
def _pitch(t, rate):
    return 0.01 + rate * t + 0.02 * math.sin(9.0 * t)


def _pitch_rate(t, rate):
    return rate + 0.18 * math.cos(9.0 * t)


def _feed_motion(f, n, latency_s, rate=0.2, geometry=None, ir_every=8, offsets=(0, 3)):
    """Robot pitching (ramp plus a wobble) at a constant IMU height on flat ground, IMU noise-free; IR readings
    of the true range at t - latency, stamped t. Returns the last estimate."""
    est = None
    for k in range(n):
        t = k * TICK
        th = _pitch(t, rate)
        fb = (-math.sin(th) * G, 0.0, math.cos(th) * G)
        irs = [None, None]
        for i, off in enumerate(offsets):
            if k % ir_every == off:
                d = geometry.ranges_m(_pitch(t - latency_s, rate), 0.15)[i]
                irs[i] = IrSample(t_s=t, adc_code=ir_code(d), sensor=geometry.names[i])
        est = f.update(sample(t, imu(t, _pitch_rate(t, rate), fb), *irs))
    return est


def test_delayed_ir_replay_equals_applying_it_in_time(geometry):
    """Replaying from the history is exact: same state and covariance as a filter that got each reading at the
    time it was measured (fault heuristics, which act at arrival time, are switched off here)."""
    lat = 0.020
    cfg = PitchEkfConfig(
        **NOISE_FREE,
        bias_fault_probability=1 - 1e-15,
        reacquire_after_rejections=10_000,
        static_accel_tolerance_m_per_s2=0.0,
    )  # no gravity updates: their z uses the estimate
    delayed = PitchEkf(cfg, model=geometry)
    _feed_motion(delayed, 300, lat, geometry=geometry)
    ir0 = dataclasses.replace(cfg.sensors.ir, latency_s=0.0)
    oracle = PitchEkf(dataclasses.replace(cfg, sensors=dataclasses.replace(cfg.sensors, ir=ir0)), model=geometry)
    n_lag = round(lat / TICK)
    for k in range(300):
        t = k * TICK
        th = _pitch(t, 0.2)
        fb = (-math.sin(th) * G, 0.0, math.cos(th) * G)
        irs = [None, None]
        for i, off in enumerate((0, 3)):
            ka = k + n_lag  # the tick at which the delayed filter receives this measurement
            if ka % 8 == off and ka < 300:
                irs[i] = IrSample(t_s=t, adc_code=ir_code(geometry.ranges_m(th, 0.15)[i]), sensor=geometry.names[i])
        oracle.update(sample(t, imu(t, _pitch_rate(t, 0.2), fb), *irs))
    assert delayed.update_counts == oracle.update_counts
    assert delayed.update_counts["ir_front"] > 30
    assert delayed.x == pytest.approx(oracle.x, rel=1e-9, abs=1e-12)
    assert delayed.P == pytest.approx(oracle.P, rel=1e-7, abs=1e-15)


def test_ignoring_the_latency_costs_accuracy(geometry):
    """The replay matters: a filter told the latency is zero lags the pitch ramp (by about rate * latency)."""
    lat = 0.020
    cfg = PitchEkfConfig(**NOISE_FREE, static_accel_tolerance_m_per_s2=0.0)
    good = PitchEkf(cfg, model=geometry)
    est_good = _feed_motion(good, 500, lat, rate=0.1, geometry=geometry)
    wrong = PitchEkf(
        dataclasses.replace(
            cfg, sensors=dataclasses.replace(cfg.sensors, ir=dataclasses.replace(cfg.sensors.ir, latency_s=0.0))
        ),
        model=geometry,
    )
    est_wrong = _feed_motion(wrong, 500, lat, rate=0.1, geometry=geometry)
    true_pitch = _pitch(499 * TICK, 0.1)
    assert abs(est_good.pitch_rad - true_pitch) < 0.1 * DEG
    assert abs(est_wrong.pitch_rad - true_pitch) > 2 * abs(est_good.pitch_rad - true_pitch)


# ---------------------------------------------------------------------------------------------- gravity update
def test_quasi_static_accelerometer_update_finds_the_tilt_and_the_bias(geometry):
    th, bias = 4.0 * DEG, 0.02
    f = PitchEkf(PitchEkfConfig(**NOISE_FREE), model=geometry)
    rng = np.random.default_rng(0)
    for k in range(1500):
        t = k * TICK
        fb = np.array([-math.sin(th) * G, 0.0, math.cos(th) * G]) + rng.normal(0, 0.05, 3)
        g = np.array([0.0, bias, 0.0]) + rng.normal(0, 0.014, 3)
        est = f.update(sample(t, ImuSample(t, g, fb)))
    assert "quasi_static" in est.flags
    assert est.pitch_rad == pytest.approx(th, abs=0.2 * DEG)
    assert est.gyro_bias_rad_per_s == pytest.approx(bias, abs=0.003)
    assert f.update_counts.get("ir_front", 0) == 0


def test_no_gravity_update_in_free_fall_or_at_impact(geometry):
    f = PitchEkf(PitchEkfConfig(**NOISE_FREE), model=geometry)
    for k in range(200):  # free fall: |f| ~ 0
        est = f.update(sample(k * TICK, imu(k * TICK, f=(0.0, 0.0, 0.1))))
        assert "accel_gravity" not in est.used
    assert est.phase == "flight"
    for k in range(200, 260):  # impact-like: several g
        est = f.update(sample(k * TICK, imu(k * TICK, f=(5.0, 0.0, 4 * G))))
        assert "accel_gravity" not in est.used
    assert est.phase == "contact"


# ---------------------------------------------------------------------------------------------- bad inputs
def _warm(geometry, n=100):
    f = PitchEkf(PitchEkfConfig(**NOISE_FREE), model=geometry)
    for k in range(n):
        f.update(
            sample(k * TICK, imu(k * TICK), IrSample(k * TICK, ir_code(0.1073), "ir_front") if k % 8 == 0 else None)
        )
    return f, n * TICK


def test_a_stamp_that_is_not_finite_or_repeats_is_refused_and_leaves_the_state(geometry):
    """(Stamps off the clock are arbitrated, not refused: tests/test_estimation_faults.py.)"""
    f, t = _warm(geometry)
    x, P = f.x, f.P
    est = f.update(sample(math.nan, imu(t)))
    assert not est.ok and est.rejections[0].reason == ekf_mod.TIME_NOT_FINITE
    est = f.update(sample(t - TICK, imu(t - TICK, rate=5.0)))  # the last accepted stamp again: a duplicate
    assert not est.ok and est.rejections[0].reason == ekf_mod.DUPLICATE_SAMPLE
    assert f.rejection_counts[ekf_mod.TIME_NOT_FINITE] == 1
    assert f.rejection_counts[ekf_mod.DUPLICATE_SAMPLE] == 1
    assert np.array_equal(f.x, x) and np.array_equal(f.P, P)


def test_nan_imu_is_rejected_and_never_enters_the_state(geometry):
    f, t = _warm(geometry)
    ref, _ = _warm(geometry)
    bad = ImuSample(t, np.array([0.0, math.nan, 0.0]), np.array([0.0, 0.0, G]))
    est = f.update(sample(t, bad))
    ref.update(sample(t, None))  # a missing reading: the same hold-and-inflate path
    assert est.rejections[0].reason == ekf_mod.IMU_NOT_FINITE
    assert "imu_missing" in est.flags
    assert np.all(np.isfinite(f.x)) and np.all(np.isfinite(f.P))
    assert np.array_equal(f.x, ref.x) and np.array_equal(f.P, ref.P)
    bad_shape = ImuSample(t + TICK, np.zeros(2), np.array([0.0, 0.0, G]))
    assert f.update(sample(t + TICK, bad_shape)).rejections[0].reason == ekf_mod.IMU_BAD_SHAPE


@pytest.mark.parametrize(
    "code, reason",
    [
        (5000, ekf_mod.IR_CODE_OUT_OF_ADC_RANGE),
        (-1, ekf_mod.IR_CODE_OUT_OF_ADC_RANGE),
        (1000.5, ekf_mod.IR_CODE_NOT_INTEGER),
        (None, ekf_mod.IR_CODE_NOT_INTEGER),
        (4095, ekf_mod.IR_OUT_OF_SENSOR_RANGE),  # 5 V: more than the sensor can output (closer than 4 cm)
        (10, ekf_mod.IR_OUT_OF_SENSOR_RANGE),  # 12 mV: no ground within 30 cm
    ],
)
def test_bad_ir_codes_are_rejected_with_a_reason(geometry, code, reason):
    f, t = _warm(geometry)
    ref, _ = _warm(geometry)
    est = f.update(sample(t, imu(t), IrSample(t, code, "ir_front")))
    ref.update(sample(t, imu(t)))
    assert [r.reason for r in est.rejections] == [reason]
    assert est.rejections[0].source == "ir_front" and est.rejections[0].detail
    assert f.rejection_counts[reason] == 1
    assert np.array_equal(f.x, ref.x) and np.array_equal(f.P, ref.P)


def test_other_bad_ir_readings(geometry):
    f, t = _warm(geometry)
    est = f.update(sample(t, imu(t), IrSample(t, ir_code(0.1), "ir_left")))
    assert est.rejections[0].reason == ekf_mod.IR_UNKNOWN_SENSOR
    est = f.update(sample(t + TICK, imu(t + TICK), IrSample(math.nan, ir_code(0.1), "ir_front")))
    assert est.rejections[0].reason == ekf_mod.IR_TIME_INVALID
    est = f.update(sample(t + 2 * TICK, imu(t + 2 * TICK), IrSample(t - 1.0, ir_code(0.1), "ir_front")))
    assert est.rejections[0].reason == ekf_mod.IR_TOO_OLD
    # an obstacle: a plausible code, 5 cm short of the ground -> gated
    est = f.update(sample(t + 3 * TICK, imu(t + 3 * TICK), IrSample(t + 3 * TICK, ir_code(0.057), "ir_front")))
    assert est.rejections[0].reason == ekf_mod.IR_GATED


def test_valid_ir_code_range_matches_the_sensor_range():
    lo, hi = ir_valid_code_range(IrConfig(), AdcConfig())
    assert lo == ir_code(0.30) or lo == ir_code(0.30) + 1
    assert hi in (ir_code(0.04), ir_code(0.04) - 1)


# ---------------------------------------------------------------------------------------------- config
def test_config_is_frozen_and_validated():
    cfg = PitchEkfConfig()
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.gate_probability = 0.5  # type: ignore[misc]
    with pytest.raises(ParameterError):
        PitchEkfConfig(history_s=0.005)  # shorter than the IR latency
    with pytest.raises(ParameterError):
        PitchEkfConfig(gate_probability=1.0)
    with pytest.raises(ParameterError):
        PitchEkfConfig(sensors="adis")  # type: ignore[arg-type]
    with pytest.raises(EstimationError):
        PitchEkf("config")  # type: ignore[arg-type]
    assert PitchEkfConfig.matched_to(SensorSuiteConfig(), gate_probability=0.99).gate_nis == pytest.approx(
        6.635, abs=1e-3
    )


def test_the_stored_quantiles_are_scipys_to_the_last_bit():
    """The default gates' quantiles are stored (a process keeping the defaults never imports scipy.stats); they
    are scipy's exactly, and a probability without a stored value still gets scipy's."""
    from scipy.stats import chi2, norm

    from kangaroo_pin.estimation.config import SCIPY_QUANTILES

    for (kind, p), value in SCIPY_QUANTILES.items():
        expected = chi2.ppf(p, 1) if kind == "chi2_1dof" else norm.ppf(0.5 + 0.5 * p)
        assert value == float(expected), (kind, p)
    cfg = PitchEkfConfig()
    assert cfg.gate_nis == float(chi2.ppf(cfg.gate_probability, 1))
    assert cfg.bias_fault_z == float(norm.ppf(0.5 + 0.5 * cfg.bias_fault_probability))
    other = PitchEkfConfig(gate_probability=0.999, bias_fault_probability=0.99)
    assert other.gate_nis == float(chi2.ppf(0.999, 1)) and other.bias_fault_z == float(norm.ppf(0.995))
