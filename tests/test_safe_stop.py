"""The safe stop: its stage machine, its swing, the sitting posture's physics, and stops in closed loop."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import sympy as sp

from kangaroo_pin.control.safe_stop import (
    IMU_LOST,
    STOP_FLIGHT,
    STOP_IDLE,
    STOP_REQUESTED,
    STOP_SITTING,
    STOP_SLOWING,
    STOP_STOPPED,
    SafeStop,
    SafeStopConfig,
)
from kangaroo_pin.control.servo import voltage_for_torque
from kangaroo_pin.control.trajectories import QuinticSwing
from kangaroo_pin.errors import ParameterError
from kangaroo_pin.experiment import ExperimentConfig, run_experiment
from kangaroo_pin.experiment.judge import Judge
from kangaroo_pin.fault_study import closed_loop_fault_run, fault_catalogue
from kangaroo_pin.model import load_robot
from kangaroo_pin.robot.drives import HIP_MOTOR, TAIL_MOTOR
from kangaroo_pin.runlog import read_run_log
from kangaroo_pin.sim.plant import CANDIDATE_NAMES, Plant

DEG = math.pi / 180.0


# ---------------------------------------------------------------- the stage machine
def _sitting_stop(cfg: SafeStopConfig | None = None) -> SafeStop:
    stop = SafeStop(cfg or SafeStopConfig())
    stop.request(1.0, "requested")
    assert stop.on_liftoff()
    stop.on_touchdown(1.3, -50 * DEG, 45 * DEG)
    return stop


def test_stages_follow_the_stride():
    stop = SafeStop(SafeStopConfig())
    assert stop.stage == STOP_IDLE and not stop.active and not stop.in_control
    stop.on_touchdown(0.5, 0.0, 0.0)  # nothing requested: nothing happens
    assert not stop.on_liftoff() and stop.stage == STOP_IDLE
    stop.request(1.0, "requested")
    assert stop.stage == STOP_REQUESTED and stop.active and not stop.in_control
    stop.request(1.1, "another reason")  # idempotent: the first reason stays
    assert stop.reason == "requested" and stop.requested_s == 1.0
    stop.on_touchdown(1.2, 0.0, 0.0)  # a touchdown before the braking flight: the gait's stance runs on
    assert stop.stage == STOP_REQUESTED
    assert stop.on_liftoff() and stop.stage == STOP_FLIGHT and not stop.in_control
    stop.on_touchdown(1.5, -50 * DEG, 45 * DEG)
    assert stop.stage == STOP_SITTING and stop.in_control
    stop.reset()
    assert stop.stage == STOP_IDLE and stop.reason is None


def test_a_requested_stop_from_a_fast_flight_slows_first_for_a_bounded_number_of_strides():
    cfg = SafeStopConfig(brake_forward_speed_max_m_per_s=1.15, max_slowing_strides=3)
    fast, slow = 1.4, 1.0  # flights' forward speeds [m/s]
    stop = SafeStop(cfg)
    stop.request(1.0, "requested")
    assert stop.must_slow(fast) and not stop.must_slow(slow) and not stop.must_slow(None)
    assert not stop.on_liftoff(fast) and stop.stage == STOP_SLOWING and stop.slowing_strides == 1
    stop.on_touchdown(1.3, 0.0, 0.0)  # a slowing stride's touchdown: the gait's stance runs on
    assert stop.stage == STOP_SLOWING and not stop.in_control
    assert stop.on_liftoff(slow) and stop.stage == STOP_FLIGHT  # slow enough: this flight brakes
    # never more than max_slowing_strides: then it brakes whatever the speed
    capped = SafeStop(cfg)
    capped.request(1.0, "requested")
    assert [capped.on_liftoff(fast) for _ in range(4)] == [False, False, False, True]
    assert capped.stage == STOP_FLIGHT and capped.slowing_strides == 3
    # an unknown speed (the estimate degraded) brakes at once
    unknown = SafeStop(cfg)
    unknown.request(1.0, "requested")
    assert unknown.on_liftoff(None) and unknown.stage == STOP_FLIGHT
    # a stop the estimate's or the IMU's loss started never slows: the gait cannot run on without the estimate
    for reason in ("estimator lost", IMU_LOST):
        health = SafeStop(cfg)
        health.request(1.0, reason)
        assert health.by_health and not health.must_slow(fast) and health.on_liftoff(fast)
    never = SafeStop(SafeStopConfig(brake_forward_speed_max_m_per_s=math.inf))
    never.request(1.0, "requested")
    assert never.on_liftoff(10.0)


def test_lost_estimate_and_lost_imu_request_the_stop_after_their_time():
    cfg = SafeStopConfig(lost_for_s=0.2, imu_missing_for_s=0.1)
    stop = SafeStop(cfg)
    for k in range(100):  # lost for 0.198 s, then back: no stop
        stop.watch_health(k * 0.002, k < 99, False)
    assert not stop.active
    t0 = 1.0
    for k in range(102):
        stop.watch_health(t0 + k * 0.002, True, False)
    assert (
        stop.active and stop.reason == "estimator lost" and stop.requested_s == pytest.approx(t0 + 0.2, abs=0.0021)
    )  # within a tick
    stop = SafeStop(cfg)
    for k in range(51):
        stop.watch_health(k * 0.002, False, True)
    assert stop.reason == "IMU lost" and stop.requested_s == pytest.approx(0.1, abs=0.0021)
    never = SafeStop(replace(cfg, on_lost=False, imu_missing_for_s=math.inf))
    for k in range(5000):
        never.watch_health(k * 0.002, True, True)
    assert not never.active


def test_sitting_references_ramp_to_the_posture_and_keep_the_legs_forward():
    cfg = SafeStopConfig()
    stop = _sitting_stop(cfg)
    stop.track_pitch(1.3, 0.0, 0.0, True)
    hip, _, tail, _ = stop.references(1.3)
    assert hip == pytest.approx(-50 * DEG) and tail == pytest.approx(45 * DEG)  # continuous at the touchdown
    # the body sat back as planned: the ramp ends at the posture
    stop.track_pitch(1.3 + cfg.sit_ramp_s, -23 * DEG, 0.0, True)
    hip, _, tail, _ = stop.references(1.3 + cfg.sit_ramp_s)
    assert hip == pytest.approx(cfg.sit_hip_rad) and tail == pytest.approx(cfg.tail_sit_rad)
    # the body pitched nose-down: the legs' world angle stays at the limit, forward of the vertical
    stop.track_pitch(1.3 + cfg.sit_ramp_s, 20 * DEG, 0.0, True)
    hip, _, _, _ = stop.references(1.3 + cfg.sit_ramp_s)
    assert hip + 20 * DEG == pytest.approx(cfg.sit_leg_max_rad)


def test_an_untrusted_pitch_is_carried_on_by_the_rate():
    stop = SafeStop(SafeStopConfig())
    stop.track_pitch(0.0, 0.1, 5.0, True)
    stop.track_pitch(0.1, 9.0, 0.5, False)  # the lost filter says 9 rad: not used
    assert stop.pitch_rad == pytest.approx(0.1 + 0.5 * 0.1)
    stop.track_pitch(0.2, -0.2, 0.0, True)
    assert stop.pitch_rad == pytest.approx(-0.2)


def test_rest_is_declared_after_a_still_window_only():
    cfg = SafeStopConfig(still_rate_rad_per_s=0.05, still_time_s=0.3)
    stop = _sitting_stop(cfg)
    tol = cfg.still_rate_rad_per_s * cfg.still_time_s
    angles = [0.2, 0.2, 0.0]
    t = 2.0
    for _ in range(140):  # 0.28 s still: not yet
        stop.watch_rest(t, angles, 0.0)
        t += 0.002
    assert stop.stage == STOP_SITTING
    stop.watch_rest(t, [0.2 + 2 * tol, 0.2, 0.0], 0.0)  # a joint moved: the window starts again
    t += 0.002
    for _ in range(149):
        stop.watch_rest(t, [0.2 + 2 * tol, 0.2, 0.0], 0.0)
        t += 0.002
    assert stop.stage == STOP_SITTING
    for _ in range(5):
        stop.watch_rest(t, [0.2 + 2 * tol, 0.2, 0.0], 0.0)
        t += 0.002
    assert stop.stage == STOP_STOPPED and stop.stopped_s is not None
    # a body still turning at 2x the still rate never comes to rest, however still the joints
    turning = _sitting_stop(cfg)
    for k in range(1000):
        turning.watch_rest(2.0 + 0.002 * k, angles, 2.0 * cfg.still_rate_rad_per_s)
    assert turning.stage == STOP_SITTING


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("lost_for_s", -1.0),
        ("imu_missing_for_s", -0.1),
        ("imu_missing_for_s", math.nan),
        ("brake_beta_rad", 2.0),
        ("brake_forward_speed_max_m_per_s", 0.0),
        ("brake_forward_speed_max_m_per_s", math.nan),
        ("slow_to_speed_m_per_s", -1.0),
        ("max_slowing_strides", 1.5),
        ("max_slowing_strides", -1),
    ],
)
def test_bad_settings_are_refused_with_their_name(field, value):
    with pytest.raises(ParameterError, match=field):
        SafeStopConfig(**{field: value})


# ---------------------------------------------------------------- the re-planned swing
def test_quintic_swing_meets_its_boundary_conditions():
    swing = QuinticSwing(0.3, 4.0, -0.8, 0.12)
    q, qd, qdd = swing.state(0.0)
    assert (q, qd, qdd) == pytest.approx((0.3, 4.0, 0.0))
    assert swing.state(0.12 - 1e-12) == pytest.approx((-0.8, 0.0, 0.0), abs=1e-6)
    assert swing.state(0.5) == (-0.8, 0.0, 0.0)
    h = 1e-6  # rates and accelerations are the derivatives of the angle (central differences)
    for t in (0.01, 0.05, 0.1):
        q_m, qd_m, _ = swing.state(t - h)
        q_p, qd_p, _ = swing.state(t + h)
        _, qd, qdd = swing.state(t)
        assert (q_p - q_m) / (2 * h) == pytest.approx(qd, rel=1e-6)
        assert (qd_p - qd_m) / (2 * h) == pytest.approx(qdd, rel=1e-5)


def test_quintic_swing_coefficients_solve_the_boundary_value_problem():
    """The coefficients in QuinticSwing.state are the solution of the six boundary conditions (sympy)."""
    s, q0, v, d = sp.symbols("s q0 v d")
    c = sp.symbols("c3:6")
    q = q0 + v * s + c[0] * s**3 + c[1] * s**4 + c[2] * s**5
    sol = sp.solve([q.subs(s, 1) - q0 - d, sp.diff(q, s).subs(s, 1), sp.diff(q, s, 2).subs(s, 1)], c)
    assert sp.simplify(sol[c[0]] - (10 * d - 6 * v)) == 0
    assert sp.simplify(sol[c[1]] - (-15 * d + 8 * v)) == 0
    assert sp.simplify(sol[c[2]] - (6 * d - 3 * v)) == 0


# ---------------------------------------------------------------- the sitting posture is statically stable
def test_sitting_on_the_arcs_and_the_tail_is_a_stable_rest():
    """Put down in the sitting posture (body 24 deg nose-up, legs 10 deg forward of the vertical, tail on its
    lower stop) with the joints held on their encoders only, the plant comes to rest on the arcs and the tail tip
    with the body clear of the ground and the COM between the two supports; and again after a push."""
    robot = load_robot()
    pitch, leg = -24 * DEG, -10 * DEG
    q = robot.nominal_configuration(z=0.205, pitch=pitch, hip=leg - pitch, tail=0.0)
    plant = Plant(robot)
    plant.set_state(q, np.zeros(robot.nv))
    iq = [robot.q_index(j) for j in ("hip_left", "hip_right", "tail")]
    iv = [robot.v_index(j) for j in ("hip_left", "hip_right", "tail")]
    refs, gains = (leg - pitch, leg - pitch, -6 * DEG), ((20.0, 1.0), (20.0, 1.0), (40.0, 1.2))
    motors = (HIP_MOTOR, HIP_MOTOR, TAIL_MOTOR)

    def hold(duration_s: float) -> None:
        for k in range(int(round(duration_s / plant.dt))):
            if k % 4 == 0:  # the 500 Hz controller on the 2 kHz plant
                volts = [
                    voltage_for_torque(m, kp * (r - plant.q[i]) - kd * plant.v[j], plant.v[j])
                    for m, r, (kp, kd), i, j in zip(motors, refs, gains, iq, iv)
                ]
                plant.set_voltages(np.array(volts))
            plant.step()

    hold(2.0)
    for push in (0.0, 0.3):  # [m/s] forward, then settle again
        if push:
            dv = np.zeros(robot.nv)
            dv[0] = push
            plant.add_velocity(dv)
            hold(2.0)
        active = {n for n, a in zip(CANDIDATE_NAMES, plant.contact_active) if a}
        assert active == {"arc_left", "arc_right", "tail_tip"}
        assert np.max(np.abs(plant.v)) < 1e-2
        assert -30 * DEG < plant.q[2] < -15 * DEG
        x_com = plant.com()[0]
        x_arc = plant.points[CANDIDATE_NAMES.index("arc_left")][0]
        x_tail = plant.points[CANDIDATE_NAMES.index("tail_tip")][0]
        assert x_tail < x_com < x_arc


def test_the_judge_lets_a_sitting_robot_rest_on_its_tail_only():
    names = CANDIDATE_NAMES
    judge = Judge(names, 0.35, 0.2)

    class State:
        pitch_rad, vx_m_per_s, t_s = -0.4, -0.3, 10.0
        contact_active = np.array([n in ("arc_left", "arc_right", "tail_tip") for n in names])

    st = State()
    assert "tail_tip" in judge.failure(st)  # running: the tail on the ground is a fall
    assert judge.failure(st, sitting=True) is None  # sitting: a support; backwards rocking is no failure
    st.contact_active = np.array([n in ("arc_left", "body_rear_bottom") for n in names])
    assert "body_rear_bottom" in judge.failure(st, sitting=True)
    st.contact_active = np.zeros(len(names), dtype=bool)
    st.pitch_rad = 0.9
    assert "pitch" in judge.failure(st, sitting=True)


# ---------------------------------------------------------------- closed loop
def test_a_requested_stop_sits_the_robot_down_and_ends_the_run(tmp_path):
    res = run_experiment(ExperimentConfig(strides=40, seed=3, stop_at_s=3.0), tmp_path, progress=False)
    assert res.failure_cause is None and not res.ok
    assert res.stopped == "stopped safely: requested at 3 s"
    assert 3.0 < res.stopped_time_s < 7.0
    s = res.summary()
    assert s["stopped"] == res.stopped and s["completed"] is False and s["failure_cause"] is None
    stages = [detail for _, kind, detail in read_run_log(tmp_path / "log.h5").events() if kind == "safe_stop"]
    assert [d.split(":")[0] for d in stages] == ["requested", "flight", "sitting", "stopped"], stages
    assert all(d.endswith("requested at 3 s") for d in stages)


def test_a_braking_touchdown_the_database_cannot_play_takes_the_nearest_playable_velocity_angle():
    """A slowing gait's flights reach 60-70 deg velocity angles, where the database has no 40 deg landing (seed 105
    from 2.0 m/s: the stop then landed at the gait's 58 deg, bounced into a flight and struck its front). The
    braking entry steps the velocity angle towards the commanded one until it can be played."""
    from kangaroo_pin.control.config import ControllerConfig
    from kangaroo_pin.control.controller import Controller
    from kangaroo_pin.errors import DatabaseError

    ctl = Controller(ControllerConfig())
    db, brake = ctl.database, ctl.config.safe_stop.brake_beta_rad
    with pytest.raises(DatabaseError):  # the premise
        db.lookup(1.5, 65.0 * DEG, brake, "interpolate", clamp=True)
    steep = db.lookup(1.5, 65.0 * DEG, 50.0 * DEG, "interpolate", clamp=True)
    braking = ctl._braking_entry(steep)
    assert braking.beta_rad == pytest.approx(brake)
    assert ctl.config.alpha_rad <= braking.alpha_rad < 65.0 * DEG and braking.speed_m_per_s == pytest.approx(1.5)
    assert ctl.events[-1].text.startswith("safe stop: braking entry at alpha ")
    playable = db.lookup(1.5, 50.0 * DEG, 50.0 * DEG, "interpolate", clamp=True)  # no step where it can be played
    n_events = len(ctl.events)
    assert ctl._braking_entry(playable).alpha_rad == pytest.approx(50.0 * DEG) and len(ctl.events) == n_events


def _periodic_gait(speed_m_per_s: float) -> tuple[str, ...]:
    """Overrides commanding the robustness benchmark's speed case at ``speed_m_per_s`` (the template's periodic
    gait at the paper's 44 deg velocity angle)."""
    from benchmark_module import load_benchmark

    return load_benchmark("safe_stop").periodic_gait(speed_m_per_s)


def _stop_run(seed: int, stop_at_s: float, overrides: tuple[str, ...], tmp_path=None, **kw):
    from kangaroo_pin.config_io import apply_overrides

    cfg = apply_overrides(ExperimentConfig(strides=60, seed=seed, stop_at_s=stop_at_s, **kw), list(overrides))
    return run_experiment(cfg, tmp_path, progress=False)


@pytest.mark.parametrize("seed", [0, 1])
def test_a_stop_from_the_2_m_per_s_gait_slows_before_it_brakes_and_sits(tmp_path, seed: int):
    """From the 2 m/s gait the braking stance (40 deg) leaves the body pitching nose-down over its legs: braking at
    once, every stop fell on tuning seeds 0-1 (20 of 20, asked for at 3-3.36 s; the premise, checked here). The
    stop that slows the gait to 1.5 m/s first sits (0 of 18 fell; nose-down at most 11 deg)."""
    gait = _periodic_gait(2.0)
    at_once = _stop_run(seed, 3.1, (*gait, "controller.safe_stop.brake_forward_speed_max_m_per_s=inf"))
    assert at_once.failure_cause is not None and at_once.stopped is None
    res = _stop_run(seed, 3.1, gait, tmp_path)
    assert res.failure_cause is None and res.stopped == "stopped safely: requested at 3.1 s", res.failure_cause
    events = read_run_log(tmp_path / "log.h5").events()
    stages = [d.split(":")[0] for _, kind, d in events if kind == "safe_stop"]
    assert stages == ["requested", "slowing", "flight", "sitting", "stopped"], stages
    assert any(kind == "controller" and "safe stop: slowing to 1.5 m/s" in d for _, kind, d in events)


@pytest.mark.parametrize("stop_at_s", [1.52, 1.58, 1.64, 1.70])
def test_a_stop_asked_for_just_after_a_speed_up_sits_wherever_it_lands_in_the_stride(stop_at_s: float):
    """The operator's sequence (1.5 -> 1.7 m/s at 0.55 s, then a stop) at fixed simulated times across the stride
    where, braking at once and with the IR ground term on, 12 of 12 stops fell on seed 0 (1.52-1.74 s)."""
    ground = ("controller.ekf.ir_ground_std_m=0.008",)
    res = _stop_run(0, stop_at_s, ground, speed_changes=((0.55, 1.7),))
    assert res.failure_cause is None and res.stopped is not None, res.failure_cause


@pytest.mark.parametrize("seed", [3, 5])
def test_a_lost_imu_stops_the_robot_instead_of_a_fall(seed: int):
    """The catalogue's 1 s IMU dropout, which the gait alone does not survive on these seeds (the premise, checked:
    which seeds those are moves with the controller): the robot sits down. On tuning seeds 0-11 the stop sits 10 of
    12 (falls on 2 and 11: the braking stance pitches the body nose-down with the tail already high from the
    flight's tail law; without the IR ground term 11 of 12: docs/control.md)."""
    case = {c.name: c for c in fault_catalogue(3.0)}["imu_dropout_1s"]
    gait_only = closed_loop_fault_run(
        case, seed=seed, strides=30, overrides=("controller.safe_stop.imu_missing_for_s=inf",)
    )
    assert gait_only.outcome == "fell"
    res = closed_loop_fault_run(case, seed=seed, strides=30)
    assert res.outcome == "stopped_safely", res
