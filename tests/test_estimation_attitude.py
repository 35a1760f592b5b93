"""The 3-D attitude EKF (estimation/attitude_ekf.py) and its 3-D synthetic truth (kangaroo_pin/sim/synthetic_hop3d.py).

Figures the bounds come from (docs/estimation.md, "3-D attitude (issue 20)"):
* roll while hopping is the gyro's from the last standstill: its floor is the accelerometer's y bias, which a level
  stand cannot tell from roll (8 mg turn-on spread -> 0.47 deg, 1 sigma);
* pitch is fixed by the IR pair as in the sagittal filter (0.1 deg RMS there);
* yaw drifts with the residual z bias of the zero-rate updates and the gyro's angle random walk
  (kangaroo_pin.attitude_study: 0.041 deg/s after a 1 s stand, 2.5 deg/min, 1 sigma).
"""

from __future__ import annotations

import math
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pinocchio as pin
import pytest
from scipy.stats import chi2

from kangaroo_pin.attitude_study import (
    attitude_errors_deg,
    nees_monte_carlo_3d,
    run_attitude_ekf,
    stand_gyro_bias_std_rad_per_s,
    wrap_angle_rad,
    yaw_std_bound_rad,
)
from kangaroo_pin.estimation import PitchEkf, PitchEkfConfig
from kangaroo_pin.estimation.attitude_ekf import AttitudeEkf, AttitudeEkfConfig
from kangaroo_pin.estimation.attitude_kernels import predict_3d
from kangaroo_pin.estimation.attitude_model import (
    N_ERROR,
    N_NOMINAL,
    error_transition,
    euler_covariance,
    gravity_and_jacobian,
    inject,
    ir_geometry_3d_from_model,
    ir_range_and_jacobian,
    nominal_state,
    predict_nominal,
    state_error,
)
from kangaroo_pin.robot.samples import ImuSample, IrSample, SensorSample
from kangaroo_pin.sim.synthetic_hop import HoppingConfig, hopping_trajectory, simulate_sensors
from kangaroo_pin.sim.synthetic_hop3d import Hopping3dConfig, hopping_trajectory_3d, simulate_sensors_3d

DEG = math.pi / 180.0
G = 9.81


@pytest.fixture(scope="module")
def geometry():
    return ir_geometry_3d_from_model()


@pytest.fixture(scope="module")
def truth3d():
    return hopping_trajectory_3d(Hopping3dConfig(base=HoppingConfig(run_s=3.0)))


def _hopping(truth) -> np.ndarray:
    b = HoppingConfig()
    return truth.t_s >= b.stand_s + b.launch_s


def _random_state(rng) -> np.ndarray:
    R = pin.rpy.rpyToMatrix(*rng.uniform(-0.3, 0.3, 3))
    return nominal_state(
        R, rng.normal(0, 0.05, 3), rng.uniform(0.1, 0.25), rng.normal(0, 0.5), rng.normal(0, 0.1, 3)
    )  # fmt: skip


# ---------------------------------------------------------------------------------------------- the 3-D truth
def test_truth_gyro_is_the_body_rate_of_the_truth_attitude():
    """log(R_k^T R_k+1) / dt equals the mean of the two ticks' body rates to O(dt^2) (a fine 0.1 ms grid: the
    midpoint rule's error there is ~1e-6 rad/s; the gyro's noise is 1.4e-2 rad/s)."""
    cfg = Hopping3dConfig(base=HoppingConfig(tick_s=1e-4, stand_s=0.05, launch_s=0.1, run_s=0.7))
    tr = hopping_trajectory_3d(cfg)
    k = np.arange(5, len(tr) - 5)  # the sagittal pitch rate is a one-sided difference at the ends
    dt = tr.t_s[k + 1] - tr.t_s[k]
    rel = np.array([pin.log3(tr.rotation[i].T @ tr.rotation[i + 1]) for i in k]) / dt[:, None]
    mid = 0.5 * (tr.body_rate_rad_per_s[k] + tr.body_rate_rad_per_s[k + 1])
    assert np.abs(rel - mid).max() < 2e-5
    assert np.abs(tr.body_rate_rad_per_s[:, 0]).max() > 0.3  # roll, pitch and yaw all move
    assert np.abs(tr.body_rate_rad_per_s[:, 2]).max() > 0.3


def test_truth_specific_force_is_the_motion_plus_gravity(truth3d):
    """R f_body - g e_z is the IMU point's acceleration: its vertical part integrates (trapezoid, tick by tick) to
    the truth's vertical velocity, its horizontal part to the velocity V d(yaw) along the heading."""
    tr = truth3d
    f_world = np.einsum("kij,kj->ki", tr.rotation, tr.specific_force_body_m_per_s2)
    dt = np.diff(tr.t_s)
    dv = 0.5 * (f_world[1:, 2] + f_world[:-1, 2] - 2 * G) * dt
    # per 2 ms step the trapezoid misses part of a 5 g impact that peaks in 4 ms (the truth is integrated on 0.2 ms)
    assert np.abs(dv - np.diff(tr.vertical_velocity_m_per_s)).max() < 0.01
    v_h = np.concatenate([[[0.0, 0.0]], np.cumsum(0.5 * (f_world[1:, :2] + f_world[:-1, :2]) * dt[:, None], 0)])
    speed = np.linalg.norm(v_h, axis=1)
    heading = np.arctan2(v_h[:, 1], v_h[:, 0])
    run = tr.t_s > 1.2
    assert np.all(np.abs(speed[run] - 1.0) < 0.3)  # 1 m/s forward, +/- the stance's brake and push (4 m/s^2)
    assert np.mean(speed[run]) == pytest.approx(1.0, abs=0.1)  # the brake comes first: 0.95 on average
    yaw_err = (heading[run] - tr.rpy_rad[run, 2] + math.pi) % (2 * math.pi) - math.pi
    assert np.abs(yaw_err).max() < 0.5 * DEG  # the velocity turns with the body


def test_ir_truth_equals_the_closed_form_and_the_filter_model(truth3d, geometry):
    """Beam-plane intersection (truth) = (h / cos p - tan p x_i) / cos r + z_i = the filter's range model."""
    tr = truth3d
    r, p = tr.rpy_rad[:, 0], tr.rpy_rad[:, 1]
    arm = geometry.lever_arm_m
    assert np.allclose(arm[:, 1], 0.0) and np.allclose(geometry.beam, [[0, 0, -1]] * 2, atol=1e-12)
    for i in range(2):
        closed = (tr.height_m / np.cos(p) - np.tan(p) * arm[i, 0]) / np.cos(r) + arm[i, 2]
        assert np.abs(tr.ir_range_m[:, i] - closed).max() < 1e-12
    for k in range(0, len(tr), 97):
        x = nominal_state(tr.rotation[k], np.zeros(3), tr.height_m[k], 0.0, np.zeros(3))
        for i in range(2):
            pred, _ = ir_range_and_jacobian(x, arm[i], geometry.beam[i])
            assert pred == pytest.approx(tr.ir_range_m[k, i], abs=1e-12)


def test_ir_pair_does_not_observe_roll_on_flat_ground(geometry):
    """Any roll is matched by a pitch and height that leave both ranges unchanged (tan p / cos r and
    h / (cos p cos r) are all the pair sees), and at zero roll the ranges' roll derivative is zero."""
    arm, beam = geometry.lever_arm_m, geometry.beam
    r, p, h = 0.05, 0.03, 0.15
    r2 = 0.12
    p2 = math.atan(math.tan(p) * math.cos(r2) / math.cos(r))
    h2 = h * math.cos(p2) * math.cos(r2) / (math.cos(p) * math.cos(r))
    for yaw in (0.0, 1.0):
        xa = nominal_state(pin.rpy.rpyToMatrix(r, p, yaw), np.zeros(3), h, 0.0, np.zeros(3))
        xb = nominal_state(pin.rpy.rpyToMatrix(r2, p2, yaw), np.zeros(3), h2, 0.0, np.zeros(3))
        for i in range(2):
            assert ir_range_and_jacobian(xa, arm[i], beam[i])[0] == pytest.approx(
                ir_range_and_jacobian(xb, arm[i], beam[i])[0], abs=1e-12
            )
    x0 = nominal_state(pin.rpy.rpyToMatrix(0.0, 0.1, 0.0), np.zeros(3), h, 0.0, np.zeros(3))
    for i in range(2):
        H = ir_range_and_jacobian(x0, arm[i], beam[i])[1]
        assert abs(H[0]) < 1e-15 and abs(H[2]) < 1e-15 and abs(H[1]) > 0.1  # roll and yaw: 0; pitch: seen


# ---------------------------------------------------------------------------------------------- the model
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_jacobians_match_finite_differences(seed, geometry):
    """F, the IR ranges' H and the gravity H against central differences of the nonlinear functions through the
    error state (inject / state_error), at random states and inputs."""
    rng = np.random.default_rng(seed)
    x = _random_state(rng)
    om, f, dt = rng.normal(0, 2.0, 3), np.array([1.0, -2.0, 25.0]) + rng.normal(0, 3, 3), 0.002
    xn = predict_nominal(x, dt, om, f, G)
    eps = 1e-6
    F_fd = np.empty((N_ERROR, N_ERROR))
    for j, e in enumerate(np.eye(N_ERROR) * eps):
        plus = state_error(predict_nominal(inject(x, e), dt, om, f, G), xn)
        minus = state_error(predict_nominal(inject(x, -e), dt, om, f, G), xn)
        F_fd[:, j] = (plus - minus) / (2 * eps)
    assert np.abs(error_transition(x, xn, dt, om, f) - F_fd).max() < 1e-8

    def fd(fun):
        return np.array([(fun(inject(x, e)) - fun(inject(x, -e))) / (2 * eps) for e in np.eye(N_ERROR) * eps])

    for i in range(2):
        H = ir_range_and_jacobian(x, geometry.lever_arm_m[i], geometry.beam[i])[1]
        H_fd = fd(lambda xx, i=i: ir_range_and_jacobian(xx, geometry.lever_arm_m[i], geometry.beam[i])[0])
        assert np.abs(H - H_fd).max() < 1e-8
    for axis in range(3):
        H = gravity_and_jacobian(x, axis, G)[1]
        assert np.abs(H - fd(lambda xx, a=axis: gravity_and_jacobian(xx, a, G)[0])).max() < 1e-7


def test_compiled_prediction_equals_the_reference():
    """predict_3d (numba, closed-form Exp and J_r) = predict_nominal + error_transition + F P F^T + Q (Pinocchio)."""
    ekf = AttitudeEkf()
    rng = np.random.default_rng(3)
    A = rng.normal(size=(N_ERROR, N_ERROR))
    P = A @ A.T + np.eye(N_ERROR)
    for extras in ((0.0, 0.0), (0.3, 50.0)):
        for w_scale in (1e-7, 1.0, 5.0):  # below and above the Taylor switch
            x = _random_state(rng)
            om, f = rng.normal(0, w_scale, 3), rng.normal(0, 10, 3)
            step = SimpleNamespace(omega=om, f=f, gyro_var_extra=extras[0], accel_var_extra=extras[1])
            xr, Pr = ekf._predict_reference(x, P, 0.002, step)
            xk, Pk = np.empty(N_NOMINAL), np.empty((N_ERROR, N_ERROR))
            predict_3d(x, P, ekf._process_noise(0.002), 0.002, om, f, *extras, G, xk, Pk)
            assert np.abs(xk - xr).max() < 1e-12 and np.abs(Pk - Pr).max() < 1e-12 * np.abs(Pr).max()


def test_euler_covariance_uses_the_world_rpy_jacobian():
    rng = np.random.default_rng(4)
    for _ in range(5):
        rpy = rng.uniform(-0.5, 0.5, 3)
        R = pin.rpy.rpyToMatrix(rpy)
        A = rng.normal(size=(3, 3))
        P = A @ A.T
        Ji = np.linalg.inv(pin.rpy.computeRpyJacobian(rpy, pin.WORLD))
        assert np.allclose(euler_covariance(R, P), Ji @ P @ Ji.T, atol=1e-12)


# ---------------------------------------------------------------------------------------------- the filter
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_sagittal_case_agrees_with_the_pitch_ekf(seed):
    """No roll, no yaw: the sagittal run's samples through both filters. Two independent computations (5 states
    against 11, a global-error rotation against an angle) agree to 0.05 deg RMS and 0.25 deg at worst while hopping
    (a third and a half of their own 0.1 deg RMS error): the 3-D filter also estimates the x accelerometer bias and
    its gyro biases from zero-rate updates while standing, which the sagittal filter does not."""
    tr = hopping_trajectory(HoppingConfig())
    run = simulate_sensors(tr, rng=np.random.default_rng(seed))
    flat_floor = PitchEkfConfig(ir_ground_std_m=0.0)  # the synthetic hop's ground
    pitch2 = np.array([e.pitch_rad for e in map(PitchEkf(flat_floor).update, run.samples)])
    ekf3 = AttitudeEkf(AttitudeEkfConfig(base=flat_floor))
    est3 = [ekf3.update(s) for s in run.samples]
    pitch3 = np.array([e.pitch_rad for e in est3])
    hop = _hopping(tr)
    diff = np.degrees(pitch3 - pitch2)[hop]
    assert np.sqrt(np.mean(diff**2)) < 0.05 and np.abs(diff).max() < 0.25
    assert np.degrees(np.abs([e.roll_rad for e in est3])).max() < 1.5  # the accel y bias (8 mg ~ 0.47 deg)
    assert np.degrees(np.abs([e.yaw_rad for e in est3])).max() < 0.5


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_roll_and_pitch_while_hopping_with_roll_and_turning(seed, truth3d):
    """3 deg of roll at the stride frequency, turning at 20 deg/s: pitch stays IR-fixed (< 0.2 deg RMS, the
    sagittal filter's 0.1 deg doubled), roll is within 1.2 deg RMS (2.5 x its 0.47 deg accelerometer-bias floor) and
    within 3.5 sigma of the filter's own roll std on every hopping tick."""
    run = simulate_sensors_3d(truth3d, rng=np.random.default_rng(seed))
    est = run_attitude_ekf(run)
    hop = _hopping(truth3d)
    err = attitude_errors_deg(est, run, hop)
    assert err["pitch_rms_deg"] < 0.2 and err["pitch_max_deg"] < 0.6
    assert err["roll_rms_deg"] < 1.2
    roll_err = np.array([e.roll_rad for e in est]) - truth3d.rpy_rad[:, 0]
    roll_std = np.array([e.roll_std_rad for e in est])
    assert np.all(np.abs(roll_err[hop]) < 3.5 * roll_std[hop])
    assert all(e.ok and e.health.level == "ok" for e in est[hop.argmax() :])


def test_nees_over_monte_carlo_runs_is_inside_the_chi_square_band():
    """12 runs (1 s stand, launch, 0.5 s hopping with roll and turn), each with fresh noise and biases and the
    filter started from the truth plus a draw from its initial covariance: the run- and time-averaged NEES of the
    11-state error lies inside the two-sided 95 % band of chi2(11 x 12) / 12 = [8.50, 13.81] (the slow study below
    runs 100)."""
    base = PitchEkfConfig(gyro_bias_random_walk_rad_per_s_rts=0.007 * DEG, ir_ground_std_m=0.0)  # a flat floor
    cfg = AttitudeEkfConfig(base=base, gyro_bias_random_walk_xz_rad_per_s_rts=0.007 * DEG)
    res = nees_monte_carlo_3d(12, 0, Hopping3dConfig(base=HoppingConfig(run_s=0.5)), cfg)
    lo, hi = res.bounds
    assert (lo, hi) == pytest.approx(tuple(chi2.ppf([0.025, 0.975], 132) / 12))
    assert lo < res.mean_anees < hi
    assert res.fraction_inside > 0.5  # per tick: the runs' errors are correlated in time (biases)
    assert np.all((res.per_state > 0.2) & (res.per_state < 2.5))  # 12 draws of each bias: chi2(12) / 12 < 2.2


def test_yaw_drift_is_bounded_by_the_gyro_figures():
    """After a 1 s stand the zero-rate updates leave sigma_b0 = 0.041 deg/s on the z bias (the filter's own std
    agrees within 25 %); over 3 s of hopping with a 20 deg/s turn the yaw error stays within 3 sigma of
    sqrt(sigma_b0^2 t^2 + N^2 t + K^2 t^3 / 3) (N the angle random walk 0.036 deg/sqrt(s), K the datasheet's bias
    random walk), plus 0.05 deg for the stand and launch."""
    cfg3 = Hopping3dConfig(base=HoppingConfig(run_s=3.0))
    tr = hopping_trajectory_3d(cfg3)
    acfg = AttitudeEkfConfig()
    sb0 = stand_gyro_bias_std_rad_per_s(cfg3.base.stand_s, acfg)
    assert math.degrees(sb0) == pytest.approx(0.041, abs=0.002)
    t0 = cfg3.base.stand_s
    after = tr.t_s >= t0
    bound = 3.0 * yaw_std_bound_rad(tr.t_s[after] - t0, sb0, acfg.base.sensors.imu) + 0.05 * DEG
    for seed in range(4):
        run = simulate_sensors_3d(tr, rng=np.random.default_rng(100 + seed))
        est = run_attitude_ekf(run, acfg)
        k_launch = int(np.argmax(after))
        assert math.sqrt(est[k_launch].covariance[5, 5]) == pytest.approx(sb0, rel=0.25)
        yaw_err = wrap_angle_rad(np.array([e.yaw_rad for e in est]) - tr.rpy_rad[:, 2])
        assert np.all(np.abs(yaw_err[after]) <= bound)


def test_delayed_ir_replay_equals_applying_each_reading_at_its_measurement_time(truth3d):
    """The history replay is exact: a filter given each IR reading 20 ms late (as the sensors deliver them) ends in
    the state and covariance of one given it at its measurement time with zero latency (quasi-static updates and
    re-acquisition, which act at arrival time, switched off)."""
    run = simulate_sensors_3d(truth3d.__class__(**{k: v[:900] for k, v in vars(truth3d).items()}),
                              rng=np.random.default_rng(7))  # fmt: skip
    base = PitchEkfConfig(static_accel_tolerance_m_per_s2=0.0, reacquire_after_rejections=10_000)
    ir0 = replace(base.sensors.ir, latency_s=0.0)
    delayed = AttitudeEkf(AttitudeEkfConfig(base=base))
    lag = round(base.sensors.ir.latency_s / base.tick_s)
    moved: dict[int, dict[str, IrSample]] = {}
    for k, smp in enumerate(run.samples):
        for ir in (smp.ir_front, smp.ir_rear):
            if ir is not None and k >= lag:
                moved.setdefault(k - lag, {})[ir.sensor] = replace(ir, t_s=run.samples[k - lag].t_s)
    for k, smp in enumerate(run.samples):
        delayed.update(smp if k >= lag else replace(smp, ir_front=None, ir_rear=None))
    last = len(run.samples) - lag  # readings measured after this have not reached the delayed filter yet
    assert delayed.update_counts["ir_front"] > 50
    ref = AttitudeEkf(AttitudeEkfConfig(base=replace(base, sensors=replace(base.sensors, ir=ir0))))
    for k, smp in enumerate(run.samples[:last]):
        now = moved.get(k, {})
        ref.update(replace(smp, ir_front=now.get("ir_front"), ir_rear=now.get("ir_rear")))
    # the delayed filter has applied exactly the readings measured before tick `last`: the reference goes on to
    # the end with the IMU alone
    for smp in run.samples[last:]:
        ref.update(replace(smp, ir_front=None, ir_rear=None))
    assert np.abs(delayed.x - ref.x).max() < 1e-9
    assert np.abs(delayed.P - ref.P).max() < 1e-9 * np.abs(ref.P).max()


def _sample(t, gyro, accel, ir=None) -> SensorSample:
    imu = ImuSample(t, np.asarray(gyro, float), np.asarray(accel, float))
    return SensorSample(t_s=t, imu=imu, ir_front=ir, ir_rear=None, encoders=None)


def test_bad_inputs_are_refused_by_the_existing_gates():
    """NaN and beyond-full-scale IMU readings are refused (handled as missing), a NaN stamp refuses the sample,
    impossible IR codes are dropped; the state stays finite and the health says degraded."""
    ekf = AttitudeEkf()
    t, k = 0.0, 0
    for k in range(200):
        t = 0.002 * k
        ekf.update(_sample(t, [0.001 * (-1) ** k, 0.0, 0.0], [0.0, 0.0, G + 0.01 * (-1) ** k]))
    cases = [
        (_sample(t + 0.002, [math.nan, 0.0, 0.0], [0.0, 0.0, G]), "imu_not_finite"),
        (_sample(t + 0.004, [0.0, 0.0, 10.0], [0.0, 0.0, G]), "imu_beyond_full_scale"),
        (_sample(t + 0.006, [0.0, 0.0, 0.0], [0.0, 0.0, 80.0]), "imu_beyond_full_scale"),
        (_sample(t + 0.008, [0.0, 0.0, 0.0], [0.0, 0.0, G], IrSample(t + 0.008, 5000, "ir_front")),
         "ir_code_out_of_adc_range"),
        (_sample(t + 0.010, [0.0, 0.0, 0.0], [0.0, 0.0, G], IrSample(t + 0.010, 100, "ir_front")),
         "ir_out_of_sensor_range"),
        (SensorSample(math.nan, None, None, None, None), "time_not_finite"),
    ]  # fmt: skip
    for sample, reason in cases:
        est = ekf.update(sample)
        assert reason in [r.reason for r in est.rejections]
        assert np.isfinite(est.nominal).all() and np.isfinite(est.covariance).all()
    assert ekf.rejection_counts["imu_beyond_full_scale"] == 2
    assert est.flags == frozenset({"sample_rejected"})
    assert ekf.update(_sample(t + 0.012, [0.0, 0.0, 0.0], [0.0, 0.0, G])).health.level == "degraded"


def test_config_is_validated():
    with pytest.raises(Exception, match="base"):
        AttitudeEkfConfig(base=object())  # type: ignore[arg-type]
    with pytest.raises(Exception, match="zero_rate_std_rad_per_s"):
        AttitudeEkfConfig(zero_rate_std_rad_per_s=-1.0)
    with pytest.raises(Exception, match="AttitudeEkfConfig"):
        AttitudeEkf(PitchEkfConfig())  # type: ignore[arg-type]


# ---------------------------------------------------------------------------------------------- long studies
@pytest.mark.slow
def test_nees_long_study():
    """50 runs with 1 s of hopping: inside the 95 % band of chi2(11 x 50) / 50 = [9.74, 12.34]; no state
    overconfident (e^2 / P < 1.5), the x accelerometer bias conservative (the gravity update's 0.01 rad allowance).
    Over 3 s of hopping the average falls to ~9 (conservative: the zero-rate update's 0.05 deg/s sway allowance
    and the vertical channel's impact allowance, docs/estimation.md)."""
    base = PitchEkfConfig(gyro_bias_random_walk_rad_per_s_rts=0.007 * DEG)
    cfg = AttitudeEkfConfig(base=base, gyro_bias_random_walk_xz_rad_per_s_rts=0.007 * DEG)
    res = nees_monte_carlo_3d(50, 1000, Hopping3dConfig(base=HoppingConfig(run_s=1.0)), cfg)
    lo, hi = res.bounds
    assert lo < res.mean_anees < hi
    assert np.all((res.per_state > 0.25) & (res.per_state < 1.5))


@pytest.mark.slow
def test_yaw_drift_over_a_minute():
    """20 seeds x 60 s of hopping and turning: the RMS over the seeds of the yaw error at 60 s is within the 99 %
    chi-square range of the bound's sigma (sqrt(chi2(20) / 20) in [0.57, 1.45])."""
    cfg3 = Hopping3dConfig(base=HoppingConfig(run_s=60.0))
    tr = hopping_trajectory_3d(cfg3)
    acfg = AttitudeEkfConfig()
    sigma = float(yaw_std_bound_rad(tr.t_s[-1] - cfg3.base.stand_s, stand_gyro_bias_std_rad_per_s(1.0, acfg),
                                    acfg.base.sensors.imu))  # fmt: skip
    final = []
    for seed in range(20):
        run = simulate_sensors_3d(tr, rng=np.random.default_rng(2000 + seed))
        final.append(wrap_angle_rad(run_attitude_ekf(run, acfg)[-1].yaw_rad - tr.rpy_rad[-1, 2]))
    ratio = math.sqrt(np.mean(np.square(final))) / sigma
    lo, hi = (math.sqrt(v / 20) for v in chi2.ppf([0.005, 0.995], 20))
    assert lo < ratio < hi


def test_sagittal_filter_untouched_by_the_3d_one():
    """Building and running the 3-D filter changes nothing of the sagittal one (same samples, same estimates)."""
    tr = hopping_trajectory(HoppingConfig(run_s=0.5))
    run = simulate_sensors(tr, rng=np.random.default_rng(5))
    a = [e.pitch_rad for e in map(PitchEkf().update, run.samples)]
    AttitudeEkf().update(run.samples[0])
    b = [e.pitch_rad for e in map(PitchEkf().update, run.samples)]
    assert a == b
