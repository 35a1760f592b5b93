"""The estimator against sensor and link faults: plausibility gates, frozen sensors, the clock's arbitration,
recovery from the IR pair, health, and the missing-IMU model's honesty (issue 13)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from kangaroo_pin.estimation import PitchEkf, PitchEkfConfig
from kangaroo_pin.estimation import ekf as ekf_mod
from kangaroo_pin.estimation.clock import Clock
from kangaroo_pin.estimation.health import HEALTH_DEGRADED, HEALTH_LOST, HEALTH_OK, HealthMonitor
from kangaroo_pin.estimation.ir_pair import _partials, ir_range_m, solve_pitch_height
from kangaroo_pin.estimation.plausibility import FrozenDetector, repeat_probability
from kangaroo_pin.fault_study import FaultCase, fault_catalogue, lost_filter_recovery, synthetic_fault_run
from kangaroo_pin.params import RobotParams
from kangaroo_pin.robot.samples import ImuSample, IrSample, SensorSample
from kangaroo_pin.robot.sensor_geometry import sensor_geometry_from_model
from kangaroo_pin.sim.link_faults import LinkFault, LinkFaultInjector
from kangaroo_pin.sim.sensors import FaultConfig, SensorSuiteConfig
from kangaroo_pin.sim.synthetic_hop import HoppingConfig, hopping_trajectory, simulate_sensors

DEG = math.pi / 180
TICK = 0.002
SHORT = HoppingConfig(stand_s=0.5, run_s=2.5)  # 3 s of data; faults at 1.5 s, judged until 3 s
T0 = 1.5
GEOMETRY = sensor_geometry_from_model()


def check_filter_sound(ekf: PitchEkf) -> None:
    x, P = ekf.x, ekf.P
    assert np.isfinite(x).all() and np.isfinite(P).all()
    assert np.allclose(P, P.T, rtol=0, atol=1e-12 * max(1.0, float(np.abs(P).max())))
    np.linalg.cholesky(P)


# ---------------------------------------------------------------------------------------------- gravity
def test_the_filter_lives_in_the_plants_world():
    """The EKF's default gravity is the plant's and the template's (9.81), not the datasheets' unit g."""
    assert PitchEkfConfig().gravity_m_per_s2 == RobotParams().gravity_m_per_s2 == HoppingConfig().gravity_m_per_s2


# ---------------------------------------------------------------------------------------------- plausibility
def test_repeat_probability_matches_a_monte_carlo_of_quantised_noise():
    rng = np.random.default_rng(0)
    for sigma, lsb in ((0.8, 0.05), (4.9, 1.0), (8.2, 1.0)):
        x = np.round((3.3 + rng.normal(0.0, sigma, 400_000)) / lsb)
        measured = np.mean(x[1:] == x[:-1])
        assert measured == pytest.approx(repeat_probability(sigma, lsb), rel=0.1)
    assert repeat_probability(0.0, 1.0) == 1.0


def test_frozen_detector_needs_the_repeats_its_false_alarm_rate_says_and_ignores_saturated_axes():
    p = repeat_probability(0.8, 0.05)
    det = FrozenDetector((p, p), 1e-9)
    n = det.repeats_to_detect()
    assert p ** (2 * (n - 1)) > 1e-9 >= p ** (2 * n)
    for _ in range(n):
        assert not det.observe((1.0, 2.0))
    assert det.observe((1.0, 2.0))  # the n-th repeat
    assert not det.observe((1.0, 2.5))
    det.reset()
    for _ in range(50):  # both axes clipped at the range: repeats are no evidence
        assert not det.observe((5.2, 5.2), (True, True))


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    kind=st.sampled_from(["gyro", "accel"]),
    log_value=st.floats(min_value=math.log10(60.0), max_value=300.0),
    sign=st.sampled_from([-1.0, 1.0]),
    t_start=st.floats(min_value=0.8, max_value=2.0),
)
def test_a_reading_beyond_full_scale_is_refused_with_its_reason(kind, log_value, sign, t_start):
    """Any value the part cannot output (60 rad/s is 11x the gyro's range, 60 m/s^2 beyond 1.1 x 5 g; up to 1e300)
    is refused as ``imu_beyond_full_scale``, never integrated, and nothing raises."""
    t0 = round(t_start / TICK) * TICK
    value = sign * 10.0**log_value
    case = FaultCase(
        "spike", t0, t0 + TICK, link_faults=(LinkFault("set", kind, t0, t0 + TICK, value, 1 if kind == "gyro" else 2),)
    )
    r = synthetic_fault_run(case, seed=3, hopping=SHORT)
    assert r.raised == ""
    assert r.refusals.get(ekf_mod.IMU_BEYOND_FULL_SCALE) == 1
    assert r.late_error_deg < 1.0 and r.max_error_deg < 1.5


# ---------------------------------------------------------------------------------------------- frozen and missing
@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    target=st.sampled_from(["imu", "ir_front", "ir_rear"]),
    kind=st.sampled_from(["stuck", "dropout"]),
    duration=st.floats(min_value=0.05, max_value=1.0),
    t_start=st.floats(min_value=0.7, max_value=1.4),
)
def test_frozen_and_missing_sensors_are_caught_and_the_estimate_comes_back(target, kind, duration, t_start):
    case = FaultCase(
        f"{target}_{kind}",
        t_start,
        t_start + duration,
        sensor_faults=(FaultConfig(target, kind, t_start, t_start + duration),),
    )
    r = synthetic_fault_run(case, seed=5, hopping=SHORT)
    assert r.raised == ""
    if kind == "stuck" and target == "imu":
        assert r.refusals.get(ekf_mod.IMU_FROZEN, 0) >= duration / TICK - 5
        assert r.health_counts.get("imu_frozen", 0) > 0
    if kind == "stuck" and target != "imu" and duration > 0.2:
        assert r.refusals.get(ekf_mod.IR_FROZEN, 0) + r.refusals.get(ekf_mod.IR_INCONSISTENT, 0) >= 1
    if kind == "dropout" and target == "imu":
        assert r.health_counts.get("imu_missing", 0) >= duration / TICK - 2
    assert r.late_error_deg < 2.0
    assert r.lost_ticks == 0


def test_the_missing_imu_covariance_is_honest():
    """Through a 1 s IMU dropout the reported pitch std covers the error: |error| < 3 sigma on >= 99 % of ticks."""
    hop = SHORT
    traj = hopping_trajectory(hop)
    suite = SensorSuiteConfig(faults=(FaultConfig("imu", "dropout", 1.5, 2.5),))
    run = simulate_sensors(traj, suite, rng=np.random.default_rng(11))
    ekf = PitchEkf(PitchEkfConfig(), model=run.geometry)
    z = []
    for k, s in enumerate(run.samples):
        est = ekf.update(s)
        if 1.5 <= traj.t_s[k] < 2.5:
            z.append(abs(est.pitch_rad - traj.pitch_rad[k]) / est.pitch_std_rad)
    z = np.array(z)
    assert np.mean(z < 3.0) >= 0.99
    assert np.median(z) > 0.05  # and not absurdly wide


# ---------------------------------------------------------------------------------------------- timestamps
def test_clock_rules():
    c = Clock(TICK, 0.02, 0.25 * TICK)
    kinds = [c.observe(t).kind for t in (0.0, 0.002, 0.004, 0.004, 0.010, 0.512, 0.014, 0.016, 5.0, 5.002, 5.004)]
    assert kinds == ["first", "ok", "ok", "duplicate", "gap", "suspect", "ok", "ok", "suspect", "resync_forward", "ok"]
    c = Clock(TICK, 0.02, 0.25 * TICK)
    for t in (10.0, 10.002, 10.004):
        c.observe(t)
    back = [c.observe(t) for t in (1.0, 1.002, 1.004)]
    assert [d.kind for d in back] == ["suspect", "resync_back", "ok"]
    assert [d.t_internal_s for d in back] == pytest.approx([10.006, 10.008, 10.010])
    assert c.offset_s == pytest.approx(9.006)


@settings(max_examples=60, deadline=None)
@given(
    jump=st.one_of(
        st.floats(min_value=0.021, max_value=1e6), st.floats(min_value=-1e6, max_value=-0.0101)
    ),  # (a jump onto a recent stamp is a duplicate)
    at=st.integers(min_value=2, max_value=40),
    real=st.booleans(),
)
def test_one_bad_stamp_never_blinds_the_clock(jump, at, real):
    """A jumped stamp is a glitch when the next sample continues the old clock, a real change when it continues
    the jump; either way every later sample is used and the internal time runs forward by about a period."""
    c = Clock(TICK, 0.02, 0.25 * TICK)
    stamps = [k * TICK for k in range(at)] + [at * TICK + jump]
    stamps += [(k * TICK + (jump if real else 0.0)) for k in range(at + 1, at + 30)]
    decisions = [c.observe(t) for t in stamps]
    kinds = [d.kind for d in decisions]
    assert kinds[at] == "suspect"
    assert "duplicate" not in kinds
    assert kinds[at + 1] == (("resync_forward" if jump > 0 else "resync_back") if real else "ok")
    assert decisions[at + 1].glitch_confirmed == (not real)
    internal = np.array([d.t_internal_s for d in decisions])
    assert np.all(np.diff(internal) > 0)
    steps = np.diff(internal)
    if not (real and jump > 0):
        assert np.allclose(steps, TICK, atol=1e-6)


@pytest.mark.parametrize(
    "case", ["stamp_jump_forward_0p5s", "stamp_jump_forward_1000s", "stamp_jump_back_0p5s", "duplicate_sample"]
)
def test_stamp_faults_are_caught_and_cost_nothing(case):
    fault = {c.name: c for c in fault_catalogue(T0)}[case]
    r = synthetic_fault_run(fault, seed=2, hopping=SHORT)
    reason = ekf_mod.DUPLICATE_SAMPLE if case == "duplicate_sample" else ekf_mod.TIME_GLITCH
    assert r.refusals.get(reason) == 1
    assert r.max_error_deg < 1.0 and r.lost_ticks == 0


def test_a_real_gap_resynchronises_and_opens_the_covariance():
    """Half a second without samples: the clock moves on to the new stamps, the prediction crosses the gap with the
    missing-IMU noise, and the IR sensors bring the estimate back."""
    traj = hopping_trajectory(SHORT)
    run = simulate_sensors(traj, SensorSuiteConfig(), rng=np.random.default_rng(4))
    ekf = PitchEkf(PitchEkfConfig(), model=run.geometry)
    keep = (traj.t_s < 1.5) | (traj.t_s >= 2.0)
    std_before = std_after = math.nan
    err_late = []
    for k, s in enumerate(run.samples):
        if not keep[k]:
            continue
        est = ekf.update(s)
        if traj.t_s[k] < 1.5:
            std_before = est.pitch_std_rad
        elif math.isnan(std_after) and "clock_resync" in est.flags:  # the second sample after the gap
            std_after = est.pitch_std_rad
            assert "time_gap" in est.flags
        if traj.t_s[k] >= 2.5:
            err_late.append(abs(est.pitch_rad - traj.pitch_rad[k]))
    assert ekf.t_s == pytest.approx(traj.t_s[-1])
    assert std_after > 3 * std_before
    assert max(err_late) < 1.0 * DEG


# ---------------------------------------------------------------------------------------------- recovery
def test_ir_pair_inverts_the_measurement_model_and_its_partials_are_right():
    rng = np.random.default_rng(1)
    lx, lz = GEOMETRY.lever_arm_x_m, GEOMETRY.lever_arm_z_m
    for _ in range(50):
        th, h = rng.uniform(-0.5, 0.5), rng.uniform(0.05, 0.4)
        ux, uz = rng.uniform(-0.2, 0.2, 2), -np.ones(2)
        r = [ir_range_m(th, h, lx[i], lz[i], ux[i], uz[i]) for i in range(2)]
        sol = solve_pitch_height(r, lx, lz, ux, uz)
        assert sol is not None and sol == pytest.approx((th, h), abs=1e-9)
        d_th, d_h = _partials(th, h, lx[0], lz[0], ux[0], uz[0])
        e = 1e-6
        assert d_th == pytest.approx(
            (ir_range_m(th + e, h, lx[0], lz[0], ux[0], uz[0]) - ir_range_m(th - e, h, lx[0], lz[0], ux[0], uz[0]))
            / (2 * e),
            rel=1e-6,
        )
        assert d_h == pytest.approx(
            (ir_range_m(th, h + e, lx[0], lz[0], ux[0], uz[0]) - ir_range_m(th, h - e, lx[0], lz[0], ux[0], uz[0]))
            / (2 * e),
            rel=1e-6,
        )
    assert solve_pitch_height((0.1, 0.1), (0.1, 0.1), lz, (0, 0), (-1, -1)) is None  # no baseline


@pytest.mark.parametrize(("ground_std_m", "reinit_within_s"), [(0.0, 0.3), (0.008, 0.4)])
@pytest.mark.parametrize("wrong_pitch_deg", [15.0, -25.0])
def test_a_lost_filter_reinitialises_from_the_ir_pair(wrong_pitch_deg, ground_std_m, reinit_within_s):
    """Started 15-25 deg off with a confident 0.5 deg std, the filter gates every IR reading: it concludes that it,
    not both sensors, is wrong, re-initialises from the pair and is back within 1 deg in well under a second
    (within 0.3 s on the synthetic hop's flat floor; with an 8 mm ground term a few more readings pass the gate
    first)."""
    cfg = PitchEkfConfig(ir_ground_std_m=ground_std_m)
    r = lost_filter_recovery(wrong_pitch_deg * DEG, seed=8, hopping=SHORT, config=cfg)
    assert r.reinit_s < reinit_within_s, "the filter did not re-initialise in time"
    assert r.back_within_1deg_s - r.reinit_s < 0.1
    assert r.error_after_deg < 1.0


def test_recovery_is_reported_in_the_health():
    traj = hopping_trajectory(SHORT)
    run = simulate_sensors(traj, SensorSuiteConfig(), rng=np.random.default_rng(8))
    cfg = PitchEkfConfig(initial_pitch_rad=20 * DEG, initial_pitch_std_rad=0.5 * DEG, initial_height_std_m=0.005)
    ekf = PitchEkf(cfg, model=run.geometry)
    reasons = set()
    for s in run.samples[:300]:
        reasons |= set(ekf.update(s).health.reasons)
    assert "recovering" in reasons and ekf.reinit_times_s
    check_filter_sound(ekf)


# ---------------------------------------------------------------------------------------------- health
def test_health_levels_hold_and_transitions():
    m = HealthMonitor(hold_s=0.1)
    assert m.update(0.0, set()).level == HEALTH_OK
    h = m.update(0.01, {"imu_missing"})
    assert h.level == HEALTH_DEGRADED and h.reasons == ("imu_missing",) and h.code == 1
    assert m.update(0.1, set()).level == HEALTH_DEGRADED  # held
    assert m.update(0.12, set()).level == HEALTH_OK
    assert m.update(0.13, {"pitch_lost", "imu_missing"}).level == HEALTH_LOST
    assert [lv for _, lv in m.transitions] == [HEALTH_DEGRADED, HEALTH_OK, HEALTH_LOST]
    assert m.counts["imu_missing"] >= 2
    with pytest.raises(KeyError, match="known"):
        m.update(0.2, {"bogus"})


def test_fault_free_runs_are_healthy_and_refuse_nothing_good():
    for seed in (0, 1, 2):
        r = synthetic_fault_run(None, seed, hopping=SHORT)
        assert r.false_refusals == 0, r.refusals
        assert set(r.health_counts) <= {"initialising"}
        assert r.max_error_deg < 1.0


def test_nothing_raises_and_the_filter_stays_sound_under_garbage():
    ekf = PitchEkf(PitchEkfConfig(), model=GEOMETRY)
    rng = np.random.default_rng(0)
    junk_values = [math.nan, math.inf, -math.inf, 1e300, -1e300, 1e-300, 0.0]
    t = 0.0
    for k in range(600):
        t += TICK
        g = rng.normal(0, 0.5, 3)
        a = np.array([0.0, 0.0, 9.81]) + rng.normal(0, 0.05, 3)
        if k % 7 == 3:
            g[rng.integers(3)] = junk_values[k % len(junk_values)]
        if k % 11 == 5:
            a[rng.integers(3)] = junk_values[(k // 11) % len(junk_values)]
        stamp = t if k % 53 != 7 else t + rng.choice([1e300, -1e300, 1e6, math.nan])
        ir = IrSample(stamp, int(rng.integers(-10, 70_000)), "ir_front") if k % 8 == 0 else None
        est = ekf.update(SensorSample(stamp, ImuSample(stamp, g, a), ir, None, None))
        assert est is not None
        check_filter_sound(ekf)
    assert ekf.rejection_counts.get(ekf_mod.NUMERICAL_FAILURE, 0) == 0


# ---------------------------------------------------------------------------------------------- link faults
def test_link_faults_do_what_they_say():
    s0 = SensorSample(
        1.0, ImuSample(1.0, np.zeros(3), np.array([0, 0, 9.81])), IrSample(1.0, 1000, "ir_front"), None, None
    )
    s1 = SensorSample(1.002, ImuSample(1.002, np.ones(3), np.array([0, 0, 9.81])), None, None, None)
    inj = LinkFaultInjector(
        [
            LinkFault("set", "gyro", 1.0, 1.001, 1e6),
            LinkFault("add", "ir_front", 1.0, 1.001, 300),
            LinkFault("stamp_offset", "sample", 1.0, 1.001, 0.5),
            LinkFault("duplicate", "sample", 1.002, 1.003),
        ]
    )
    out0 = inj.apply(s0)
    assert out0.imu.gyro_rad_per_s[1] == 1e6 and out0.ir_front.adc_code == 1300
    assert out0.t_s == out0.imu.t_s == out0.ir_front.t_s == 1.5
    assert inj.apply(s1) is out0
    with pytest.raises(Exception, match="target 'sample'"):
        LinkFault("duplicate", "gyro", 0.0, 1.0)
