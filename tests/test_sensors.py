"""Sensor models: IR curve and its inverse, ADC quantisation, IMU noise density and biases, timing, faults."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from kangaroo_pin.errors import ParameterError
from kangaroo_pin.robot.drives import MotorParams
from kangaroo_pin.robot.ir_sensor import (
    ADC_MAX_CODE,
    AdcConfig,
    IrConfig,
    adc_code_from_voltage,
    ir_distance_from_code,
    ir_distance_from_voltage,
    ir_range_sigma_m,
    ir_valid_code_range,
    ir_voltage_from_distance,
    voltage_from_adc_code,
)
from kangaroo_pin.robot.sensor_specs import EncoderConfig, ImuConfig
from kangaroo_pin.sim.sensor_truth import SensorTruth
from kangaroo_pin.sim.sensors import FaultConfig, SensorSuite, SensorSuiteConfig

TICK = 0.002


def truth(t: float, pitch_rate: float = 0.0, f=(0.0, 0.0, 9.80665), ranges=(0.12, 0.12), joints=None) -> SensorTruth:
    return SensorTruth(
        t_s=t,
        gyro_true_rad_per_s=np.array([0.0, pitch_rate, 0.0]),
        specific_force_true_m_per_s2=np.array(f, dtype=float),
        ir_range_true_m={"ir_front": ranges[0], "ir_rear": ranges[1]},
        joint_angles_rad=joints or {"hip_left": 0.3, "hip_right": -0.2, "tail": 0.7},
    )


def run_suite(cfg: SensorSuiteConfig, n: int, seed: int = 0, truth_fn=None):
    suite = SensorSuite(cfg, np.random.default_rng(seed))
    out = []
    for k in range(n):
        t = k * TICK
        out.append(suite.sample(truth_fn(t) if truth_fn else truth(t)))
    return suite, out


# ---------------------------------------------------------------------------------------------- IR curve and ADC
def test_ir_curve_matches_the_datasheet_points():
    cfg = IrConfig()
    # GP2Y0A41SK0F family: 0.4 V typ at 30 cm, 2.25 V typ swing from 30 cm to 4 cm
    assert ir_voltage_from_distance(0.30, cfg) == pytest.approx(0.40, abs=0.01)
    assert ir_voltage_from_distance(0.04, cfg) - ir_voltage_from_distance(0.30, cfg) == pytest.approx(2.25, abs=0.03)


@pytest.mark.parametrize("d", [0.04, 0.05, 0.08, 0.12, 0.17, 0.22, 0.29, 0.30])
def test_ir_inverse_round_trips(d):
    cfg = IrConfig()
    assert ir_distance_from_voltage(ir_voltage_from_distance(d, cfg), cfg) == pytest.approx(d, rel=1e-12)


def test_ir_inverse_through_the_adc_round_trips_within_a_quantisation_step():
    cfg, adc = IrConfig(), AdcConfig()
    for d in np.linspace(0.045, 0.295, 40):
        code = adc_code_from_voltage(ir_voltage_from_distance(d, cfg), adc)
        back = ir_distance_from_code(code, cfg, adc)
        slope = cfg.curve_a_v_m / d**2  # |dV/dd|
        assert abs(back - d) <= 0.5 * adc.lsb_v / slope * 1.01 + 1e-12


def test_ir_out_of_range_behaviour():
    cfg, adc = IrConfig(), AdcConfig()
    # no ground: reads the curve's offset, far outside the valid branch
    assert ir_voltage_from_distance(math.inf, cfg) == pytest.approx(cfg.curve_c_v)
    assert math.isnan(ir_distance_from_voltage(cfg.curve_c_v, cfg))
    # too close: folds back (a 2 cm target reads like a far one), and the inverse does not invent a distance
    v2 = ir_voltage_from_distance(0.02, cfg)
    assert v2 < ir_voltage_from_distance(0.04, cfg)
    assert ir_distance_from_voltage(v2, cfg) > 0.04
    lo, hi = ir_valid_code_range(cfg, adc)
    assert 0 < lo < hi < ADC_MAX_CODE
    assert math.isnan(ir_distance_from_code(lo - 1, cfg, adc)) and math.isnan(ir_distance_from_code(hi + 1, cfg, adc))
    assert math.isfinite(ir_distance_from_code(lo, cfg, adc)) and math.isfinite(ir_distance_from_code(hi, cfg, adc))


def test_adc_quantisation_and_clipping():
    adc = AdcConfig(vref_v=5.0)
    assert adc.lsb_v == pytest.approx(5.0 / 4096)
    assert adc_code_from_voltage(-0.3, adc) == 0
    assert adc_code_from_voltage(7.0, adc) == ADC_MAX_CODE
    assert adc_code_from_voltage(2.5, adc) == 2048
    rng = np.random.default_rng(3)
    v = rng.uniform(0.01, 4.99, 20000)
    err = np.array([voltage_from_adc_code(adc_code_from_voltage(x, adc), adc) for x in v]) - v
    assert np.max(np.abs(err)) <= 0.5 * adc.lsb_v + 1e-12
    assert np.var(err) == pytest.approx(adc.lsb_v**2 / 12, rel=0.05)  # uniform quantisation noise


def test_ir_range_sigma_grows_with_distance():
    cfg, adc = IrConfig(), AdcConfig()
    s1, s2 = ir_range_sigma_m(0.08, cfg, adc), ir_range_sigma_m(0.20, cfg, adc)
    assert 0.0005 < s1 < s2 < 0.01
    assert s2 / s1 == pytest.approx((0.20 / 0.08) ** 2, rel=0.01)


# ---------------------------------------------------------------------------------------------- IMU
def test_imu_noise_density_gives_the_per_reading_variance():
    imu = ImuConfig(gyro_bias_random_walk_rad_per_s_rts=0.0, accel_bias_random_walk_m_per_s2_rts=0.0)
    suite, out = run_suite(SensorSuiteConfig(imu=imu), 20000, seed=1)
    g = np.array([s.imu.gyro_rad_per_s for s in out])
    a = np.array([s.imu.accel_m_per_s2 for s in out])
    exp_g = imu.gyro_noise_density_rad_per_s_rthz**2 * imu.bandwidth_hz + imu.gyro_lsb_rad_per_s**2 / 12
    exp_a = imu.accel_noise_density_m_per_s2_rthz**2 * imu.bandwidth_hz + imu.accel_lsb_m_per_s2**2 / 12
    # 20000 samples: the sample variance is within ~3 % (4 sigma) of its expectation
    assert np.var(g, axis=0) == pytest.approx(np.full(3, exp_g), rel=0.04)
    assert np.var(a, axis=0) == pytest.approx(np.full(3, exp_a), rel=0.04)
    # the mean is the turn-on bias
    assert np.mean(g, axis=0) == pytest.approx(suite.gyro_bias_rad_per_s, abs=4 * math.sqrt(exp_g / 20000) + 1e-4)
    assert imu.gyro_sigma_rad_per_s == pytest.approx(math.radians(0.8), rel=0.01)  # datasheet "output noise"


def test_imu_turn_on_bias_spread_and_random_walk():
    imu = ImuConfig()
    b = np.array(
        [SensorSuite(SensorSuiteConfig(), np.random.default_rng(s)).gyro_bias_rad_per_s[1] for s in range(400)]
    )
    assert np.std(b) == pytest.approx(imu.gyro_initial_bias_std_rad_per_s, rel=0.15)
    # random walk: bias change over T seconds has std q sqrt(T)
    big = dataclasses.replace(imu, gyro_bias_random_walk_rad_per_s_rts=0.01)
    ends = []
    for s in range(60):
        suite = SensorSuite(SensorSuiteConfig(imu=big), np.random.default_rng(100 + s))
        b0 = suite.gyro_bias_rad_per_s.copy()
        for k in range(500):
            suite.sample(truth(k * TICK))
        ends.append(suite.gyro_bias_rad_per_s[1] - b0[1])
    assert np.std(ends) == pytest.approx(0.01 * math.sqrt(499 * TICK), rel=0.3)


def test_imu_saturates_and_quantises():
    imu = ImuConfig()
    _, out = run_suite(SensorSuiteConfig(), 5, truth_fn=lambda t: truth(t, pitch_rate=10.0, f=(0, 0, 80.0)))
    for s in out:
        assert s.imu.gyro_rad_per_s[1] == pytest.approx(imu.gyro_range_rad_per_s)
        assert s.imu.accel_m_per_s2[2] == pytest.approx(imu.accel_range_m_per_s2)
        q = s.imu.gyro_rad_per_s / imu.gyro_lsb_rad_per_s
        assert np.allclose(q[[0, 2]], np.round(q[[0, 2]]), atol=1e-6)


# ---------------------------------------------------------------------------------------------- IR timing
def test_ir_update_period_and_latency():
    ir = IrConfig(noise_v=0.0)
    cfg = SensorSuiteConfig(ir=ir)

    def ramp(t):  # range rising 10 cm/s from 10 cm
        return truth(t, ranges=(0.10 + 0.1 * t, 0.10 + 0.1 * t))

    _, out = run_suite(cfg, 1000, truth_fn=ramp)
    for name in ("ir_front", "ir_rear"):
        readings = [getattr(s, name) for s in out if getattr(s, name) is not None]
        times = np.array([r.t_s for r in readings])
        gaps = np.diff(times)
        assert np.mean(gaps) == pytest.approx(ir.update_period_s, rel=0.02)
        assert np.all(gaps >= ir.update_period_s - TICK - 1e-9) and np.all(gaps <= ir.update_period_s + TICK + 1e-9)
        for r in readings:
            if r.t_s < ir.latency_s + 0.01:
                continue
            d = ir_distance_from_code(r.adc_code, ir, AdcConfig())
            d_true = 0.10 + 0.1 * (r.t_s - ir.latency_s)
            half_step = 0.5 * AdcConfig().lsb_v * d_true**2 / ir.curve_a_v_m  # quantisation, in metres
            assert d == pytest.approx(d_true, abs=1.05 * half_step + 1e-9)


def test_no_ground_reads_out_of_range():
    _, out = run_suite(SensorSuiteConfig(), 100, truth_fn=lambda t: truth(t, ranges=(math.inf, 0.5)))
    lo, hi = ir_valid_code_range(IrConfig(), AdcConfig())
    codes = [s.ir_front.adc_code for s in out if s.ir_front] + [s.ir_rear.adc_code for s in out if s.ir_rear]
    assert codes and all(c < lo for c in codes)


# ---------------------------------------------------------------------------------------------- encoders
def test_encoders_quantise_to_counts():
    enc = EncoderConfig(counts_per_rev=4096)
    _, out = run_suite(SensorSuiteConfig(encoders=enc), 3)
    e = out[0].encoders
    step = 2 * math.pi / 4096
    assert e.hip_left_rad == pytest.approx(round(0.3 / step) * step)
    assert abs(e.tail_rad - 0.7) <= step / 2


def test_default_encoder_counts_are_the_drives_motor_encoder_through_the_gearhead():
    """500 lines x 4 (quadrature) per motor turn, times the drives' gear ratio: 66 000 counts per joint turn."""
    assert EncoderConfig().counts_per_rev == 500 * 4 * MotorParams().gear_ratio == 66_000


# ---------------------------------------------------------------------------------------------- faults
def test_faults_act_on_schedule():
    faults = (
        FaultConfig("ir_front", "dropout", 0.1, 0.3),
        FaultConfig("ir_rear", "stuck", 0.1, 0.3),
        FaultConfig("gyro", "bias_step", 0.2, magnitude=0.05, axis=1),
        FaultConfig("accel", "spike", 0.1, 0.2, magnitude=30.0, axis=2, probability=1.0),
        FaultConfig("imu", "dropout", 0.5, 0.52),
        FaultConfig("encoders", "stuck", 0.1, 0.2),
    )
    imu = ImuConfig(gyro_bias_random_walk_rad_per_s_rts=0.0)

    def moving(t):
        return truth(t, ranges=(0.1 + 0.2 * t, 0.1 + 0.2 * t), joints={"hip_left": t, "hip_right": t, "tail": t})

    suite, out = run_suite(SensorSuiteConfig(imu=imu, faults=faults), 400, seed=2, truth_fn=moving)
    b0 = SensorSuite(SensorSuiteConfig(imu=imu), np.random.default_rng(2)).gyro_bias_rad_per_s[1]
    before, after = [], []
    for s in out:
        t = s.t_s
        assert (s.ir_front is None) if 0.1 <= t < 0.3 else True
        if 0.5 <= t < 0.52:
            assert s.imu is None
            continue
        assert s.imu is not None
        if 0.1 <= t < 0.2:
            assert abs(s.imu.accel_m_per_s2[2] - 9.80665) > 25.0
        else:
            assert abs(s.imu.accel_m_per_s2[2] - 9.80665) < 1.0  # bias + noise, no spike
        (after if t >= 0.2 else before).append(s.imu.gyro_rad_per_s[1])
    sigma = imu.gyro_sigma_rad_per_s
    assert np.mean(before) == pytest.approx(b0, abs=4 * sigma / math.sqrt(len(before)))
    assert np.mean(after) - b0 == pytest.approx(0.05, abs=4 * sigma / math.sqrt(len(after)))
    assert any(s.ir_front is not None for s in out if s.t_s >= 0.3)
    stuck = {s.ir_rear.adc_code for s in out if s.ir_rear and 0.1 <= s.t_s < 0.3}
    moving_codes = {s.ir_rear.adc_code for s in out if s.ir_rear and s.t_s >= 0.3}
    assert len(stuck) == 1 and len(moving_codes) > 5
    enc = [s.encoders.tail_rad for s in out if 0.1 <= s.t_s < 0.2]
    assert len(set(enc)) == 1
    assert suite.gyro_bias_rad_per_s[1] == pytest.approx(b0 + 0.05, abs=1e-12)  # truth includes the step


def test_ir_spikes_are_outliers_at_the_adc():
    faults = (FaultConfig("ir_front", "spike", 0.0, magnitude=0.8, probability=0.5),)
    _, out = run_suite(SensorSuiteConfig(ir=IrConfig(noise_v=0.0), faults=faults), 2000, seed=4)
    v = np.array([voltage_from_adc_code(s.ir_front.adc_code, AdcConfig()) for s in out if s.ir_front])
    clean = ir_voltage_from_distance(0.12, IrConfig())
    frac = np.mean(np.abs(v - clean) > 0.5)
    assert 0.35 < frac < 0.65


def test_seed_reproduces_the_readings():
    _, a = run_suite(SensorSuiteConfig(), 200, seed=7)
    _, b = run_suite(SensorSuiteConfig(), 200, seed=7)
    _, c = run_suite(SensorSuiteConfig(), 200, seed=8)
    ga = np.array([s.imu.gyro_rad_per_s for s in a])
    assert np.array_equal(ga, np.array([s.imu.gyro_rad_per_s for s in b]))
    assert not np.array_equal(ga, np.array([s.imu.gyro_rad_per_s for s in c]))


# ---------------------------------------------------------------------------------------------- validation
@pytest.mark.parametrize(
    "make",
    [
        lambda: IrConfig(range_min_m=0.5, range_max_m=0.3),
        lambda: ImuConfig(bandwidth_hz=-1.0),
        lambda: AdcConfig(vref_v=9.0),
        lambda: FaultConfig("lidar", "dropout", 0.0),
        lambda: FaultConfig("gyro", "dropout", 0.0),
        lambda: FaultConfig("gyro", "melt", 0.0),
        lambda: FaultConfig("gyro", "spike", 1.0, 0.5),
        lambda: SensorSuiteConfig(faults=("not a fault",)),
    ],
)
def test_invalid_configs_raise_parameter_error(make):
    with pytest.raises(ParameterError):
        make()


def test_time_must_increase():
    suite = SensorSuite(SensorSuiteConfig(), np.random.default_rng(0))
    suite.sample(truth(0.0))
    with pytest.raises(ParameterError, match="later than the previous"):
        suite.sample(truth(0.0))
