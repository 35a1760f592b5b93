"""The controller: phase detection, servo, the fallback on an unsolved QP, bad conditions; a short run."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from kangaroo_pin.control.config import ServoConfig, StanceConfig
from kangaroo_pin.control.controller import Controller, ControllerConfig
from kangaroo_pin.control.modes import ClosedLoop, OpenLoop, TailFeedforward, TickContext, make_mode
from kangaroo_pin.control.phase import (
    FLIGHT,
    STANCE,
    PhaseDetector,
    PhaseDetectorConfig,
)
from kangaroo_pin.control.pitch_qp import QpResult
from kangaroo_pin.control.servo import RateEstimator, torque_limits, voltage_for_torque
from kangaroo_pin.errors import ControlError, ParameterError
from kangaroo_pin.estimation import PitchEkfConfig
from kangaroo_pin.robot.conventions import PAPER_TOUCHDOWN
from kangaroo_pin.robot.drives import HIP_MOTOR


def test_voltage_for_torque_inverts_the_drive_model():
    for tau, rate in ((1.0, 0.0), (-2.5, 10.0), (3.0, -5.0)):
        v = voltage_for_torque(HIP_MOTOR, tau, rate)
        got, _ = HIP_MOTOR.torque_nm(v, rate)
        assert got == pytest.approx(tau, rel=1e-9)
    lo, hi = torque_limits(HIP_MOTOR, 0.0)
    assert hi == pytest.approx(HIP_MOTOR.peak_torque_nm) and lo == pytest.approx(-HIP_MOTOR.peak_torque_nm)
    lo, hi = torque_limits(HIP_MOTOR, HIP_MOTOR.no_load_speed_rad_per_s)  # at no-load speed: no more forward torque
    assert hi == pytest.approx(0.0, abs=1e-9) and lo < 0


def test_rate_estimator_differentiates_encoder_angles():
    est = RateEstimator(1)
    for k in range(5):
        r = est.update(0.002 * k, np.array([3.0 * 0.002 * k]))
    assert r[0] == pytest.approx(3.0)


def test_phase_detector_needs_confirmation_and_minimum_durations():
    det = PhaseDetector(PhaseDetectorConfig(), expected_stance_s=0.14, expected_flight_s=0.2, t0_s=0.0)
    g = 9.81
    assert det.update(0.05, 3 * g) is None  # too early in the flight: ignored
    assert det.update(0.1, 3 * g) is None  # first confirming sample
    ev = det.update(0.102, 3 * g)
    assert ev is not None and ev.kind == "touchdown" and ev.t_s == pytest.approx(0.1) and det.phase == STANCE
    assert det.update(0.12, 0.0) is None  # a dip inside the minimum stance time is ignored
    assert det.update(0.20, 0.1 * g) is None
    ev = det.update(0.202, 0.1 * g)
    assert ev.kind == "liftoff" and det.phase == FLIGHT
    assert det.update(0.21, None) is None  # a missing IMU sample keeps the phase


def test_a_loaded_leg_inside_the_minimum_flight_time_cancels_the_liftoff():
    """A touchdown-level force inside the minimum flight time with the ground right below (a false lift-off on a
    yielding ground) resumes the stance it ended: its start and measured time as before; a shake higher up or
    without a height estimate is still gated, and a real flight's touchdown is an ordinary one."""
    g = 9.81
    det = PhaseDetector(PhaseDetectorConfig(), expected_stance_s=0.14, expected_flight_s=0.2, t0_s=0.0)
    det.update(0.10, 3 * g, 0.0)
    det.update(0.102, 3 * g, 0.0)  # touchdown at 0.1
    det.update(0.20, 0.1 * g, 0.0)
    assert det.update(0.202, 0.1 * g, 0.0).kind == "liftoff"  # at 0.2, 0.1 s of stance
    assert det.measured_stance_s == pytest.approx(0.1)
    # 10 ms later (minimum flight 70 ms): loaded again, 3 cm above the touchdown height: a shake, ignored
    assert det.update(0.21, 1.2 * g, 0.03) is None and det.update(0.212, 1.2 * g, 0.03) is None
    # without a height estimate the minimum flight time gates
    assert det.update(0.214, 1.2 * g, None) is None and det.update(0.216, 1.2 * g, None) is None
    assert det.phase == FLIGHT
    det.update(0.218, 1.2 * g, 0.002)
    ev = det.update(0.220, 1.2 * g, 0.002)
    assert ev is not None and ev.kind == "touchdown" and ev.cancels_liftoff and ev.t_s == pytest.approx(0.218)
    assert det.phase == STANCE and det.phase_start_s == pytest.approx(0.1) and det.measured_stance_s is None
    # the resumed stance is past its minimum time: the real lift-off comes with the force's next dip
    det.update(0.24, 0.1 * g, 0.01)
    ev = det.update(0.242, 0.1 * g, 0.01)
    assert ev.kind == "liftoff" and not ev.cancels_liftoff and det.measured_stance_s == pytest.approx(0.14)
    # after the minimum flight time a touchdown is an ordinary one, and measures the flight
    det.update(0.44, 3 * g, 0.0)
    ev = det.update(0.442, 3 * g, 0.0)
    assert ev.kind == "touchdown" and not ev.cancels_liftoff and det.measured_flight_s == pytest.approx(0.2)


def test_a_condition_outside_the_database_is_refused_before_any_run():
    with pytest.raises(ControlError, match="outside the database's coverage"):
        Controller(ControllerConfig(speed_m_per_s=3.5))
    with pytest.raises(ParameterError, match="valid modes"):
        ControllerConfig(mode="magic")  # type: ignore[arg-type]


def test_the_fallback_acts_on_an_unsolved_qp(monkeypatch):
    """An unsolved QP is never acted on: the tick uses the servos' nominal torques, and it is counted."""
    from kangaroo_pin.sim.backend_sim import SimBackend, SimConfig

    def drive(ctl, failing):
        backend = SimBackend(SimConfig(keep_truth_log=False))
        s = backend.reset(3)
        if failing:

            def unsolved(*args, **kwargs):
                return QpResult(False, "forced failure", np.full(2, np.nan), 0.0, math.nan, math.nan, (), 0.0)

            monkeypatch.setattr(ctl.qp, "solve_problem", unsolved)
            monkeypatch.setattr(ctl.qp, "solve", unsolved)
        records = []
        for _ in range(40):
            s = backend.step(ctl.step(s))
            records.append(ctl.last)
        return records

    closed = Controller(ControllerConfig(mode="closed-loop"))
    recs = drive(closed, failing=True)
    assert closed.qp_failures == 40
    assert all(r.qp is not None and not r.qp.solved for r in recs)
    assert all(np.all(np.isfinite(r.volts)) for r in recs)
    # with the QP failing, the torques are the servos' alone: the same as the feed-forward playback's servos
    # would give for the same references (the tail follows its database trajectory)
    ff = Controller(ControllerConfig(mode="tail-feedforward"))
    recs_ff = drive(ff, failing=False)
    assert recs[0].tail_torque_nm == pytest.approx(recs_ff[0].tail_torque_nm, abs=1e-9)


def test_a_short_closed_loop_run_is_judged_and_logged(tmp_path):
    """The runner drives the controller against the plant, judges the run from the truth and logs all of it."""
    from kangaroo_pin.experiment import ExperimentConfig, run_experiment
    from kangaroo_pin.runlog import read_run_log

    res = run_experiment(ExperimentConfig(strides=2, seed=1), tmp_path / "run", progress=False)
    assert res.strides_completed >= 1, res.summary()
    assert res.ok or res.failure_cause  # either it completed or it says why not
    assert res.estimate_rms_error_deg < 1.0
    log = read_run_log(tmp_path / "run")
    assert log.status == "complete" and log.summary["strides_completed"] == res.strides_completed
    for ch in ("truth", "estimate", "command", "qp"):
        assert log.has(ch)
    kinds = {k for _, k, _ in log.events()}
    assert {"touchdown", "liftoff", "detected_touchdown"} <= kinds


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_short_closed_loop_run_completes(seed):
    """A few strides of closed loop complete on every seed, with the pitch held (the open-loop playback falls)."""
    from kangaroo_pin.experiment import ExperimentConfig, run_experiment

    res = run_experiment(ExperimentConfig(strides=6, seed=seed), progress=False)
    assert res.ok, res.summary()
    assert res.pitch_max_deg < 20.0
    ol = run_experiment(
        ExperimentConfig(strides=6, seed=seed, controller=ControllerConfig(mode="tail-feedforward")), progress=False
    )
    assert not ol.ok and ol.strides_completed < res.strides_completed


def test_gait_stabilizer_law():
    import math

    from kangaroo_pin.control.gait import GaitStabilizer
    from kangaroo_pin.params import RSlipParams
    from kangaroo_pin.rslip import next_alpha

    D = math.radians
    st = GaitStabilizer.from_rslip(1.5, D(44), D(58), RSlipParams())
    assert st.lam > 1.0 and st.rho < 0.0  # the template's fixed point is unstable; beta moves alpha_next down
    for alpha in (D(41), D(44), D(47)):
        beta = st.landing_angle(alpha)
        # the chosen landing angle brings the next touchdown angle back to the commanded one (to first order)
        assert next_alpha(1.5, alpha, beta) == pytest.approx(D(44), abs=D(0.3))
    # ballistic prediction of the touchdown angle from height and vertical velocity
    speed, a = st.predicted_touchdown(0.2, 0.0, 0.2 - 1.5**2 * math.sin(D(44)) ** 2 / (2 * 9.81), 9.81)
    assert a == pytest.approx(D(44), abs=1e-9) and speed == 1.5


def test_experiment_refuses_an_unplayable_condition_before_writing_anything(tmp_path):
    from kangaroo_pin.experiment import ExperimentConfig, run_experiment

    with pytest.raises(ControlError):
        run_experiment(
            ExperimentConfig(controller=ControllerConfig(speed_m_per_s=0.5)), tmp_path / "bad", progress=False
        )
    assert not (tmp_path / "bad").exists()


def test_gait_config_validation():
    from kangaroo_pin.control.gait import GaitStabilizerConfig

    with pytest.raises(ParameterError, match="alpha_range_rad"):
        GaitStabilizerConfig(alpha_range_rad=(1.0, 0.5))
    with pytest.raises(ParameterError, match="speed_feedback"):
        GaitStabilizerConfig(speed_feedback_rad_per_m_per_s=-1.0)


def test_controller_config_refuses_out_of_range_settings():
    with pytest.raises(ParameterError, match="stance.stiff_fraction"):
        StanceConfig(stiff_fraction=1.5)
    with pytest.raises(ParameterError, match="touchdown_leg_rate_scale"):
        ServoConfig(touchdown_leg_rate_scale=-0.1)
    with pytest.raises(ParameterError, match="lookup"):
        ControllerConfig(lookup="closest")  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="servo = .* must be a ServoConfig"):
        ControllerConfig(servo=StanceConfig())  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="speed_m_per_s"):
        ControllerConfig(speed_m_per_s=-1.0)


def test_controller_config_is_nested_plain_typed_fields():
    """Every field is a plain value or a nested frozen dataclass of them, so a config file can reach each one by
    its dotted name; the defaults are the paper's condition."""
    cfg = ControllerConfig()
    assert (cfg.speed_m_per_s, cfg.alpha_rad, cfg.beta_rad) == (
        PAPER_TOUCHDOWN.speed_m_per_s,
        PAPER_TOUCHDOWN.alpha_rad,
        PAPER_TOUCHDOWN.beta_rad,
    )
    assert isinstance(cfg.ekf, PitchEkfConfig)

    def leaves(obj, prefix=""):
        for f in dataclasses.fields(obj):
            value = getattr(obj, f.name)
            if dataclasses.is_dataclass(value):
                yield from leaves(value, f"{prefix}{f.name}.")
            else:
                yield f"{prefix}{f.name}", value

    found = dict(leaves(cfg))
    assert {
        "servo.hip_gains.kp_nm_per_rad",
        "stance.stiff_fraction",
        "qp.kp_per_s2",
        "gait.enabled",
        "phase.confirm_samples",
        "hip_motor.gear_ratio",
        "mode",
    } <= set(found)
    for name, value in found.items():
        if name.startswith("ekf."):
            continue  # the estimator's config (its own module's contract)
        ok = isinstance(value, (bool, int, float, str)) or (
            isinstance(value, tuple) and all(isinstance(v, (int, float)) for v in value)
        )
        assert ok, f"{name} = {value!r} is not a plain typed value"
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.stance.stiff_fraction = 0.5  # type: ignore[misc]
    # a nested override builds a new config with everything else unchanged
    other = dataclasses.replace(cfg, stance=dataclasses.replace(cfg.stance, stiff_fraction=0.4))
    assert other.stance.stiff_fraction == 0.4 and other.qp == cfg.qp


# ---------------------------------------------------------------- the mode policies
@pytest.fixture(scope="module")
def closed_policy():
    ctl = Controller(ControllerConfig(mode="closed-loop"))
    return ctl.mode


def test_make_mode_maps_each_key_to_its_policy():
    ctl = Controller(ControllerConfig(mode="open-loop"))
    for mode, cls in (("open-loop", OpenLoop), ("tail-feedforward", TailFeedforward), ("closed-loop", ClosedLoop)):
        policy = make_mode(ControllerConfig(mode=mode), ctl.belief, ctl.qp)
        assert type(policy) is cls and policy.name == mode
    assert isinstance(ctl.mode, OpenLoop) and ctl.stabilizer is None
    assert Controller(ControllerConfig(mode="tail-feedforward")).stabilizer is None


def test_playback_policies_play_the_database():
    ff = TailFeedforward(ControllerConfig(), None, None)  # type: ignore[arg-type]
    ol = OpenLoop(ControllerConfig(), None, None)  # type: ignore[arg-type]
    ref = (0.9, 2.0, -30.0)
    assert ff.tail_reference(ref, 0.785) == ref
    assert ol.tail_reference(ref, 0.785) == (0.785, 0.0, 0.0)  # the tail is held at its flight-start angle
    assert ff.stance_tail_start(0.6, 3.0, 1.0, 0.785) == (0.6, 3.0)  # from the measured tail
    assert ol.stance_tail_start(0.6, 3.0, 1.0, 0.785) == (0.785, 0.0)
    for p in (ff, ol):
        assert p.stance_tail_target(0.2, 0.785) == 0.785
        assert p.flight_tail_offset(0.6, 0.785) == 0.0
        assert p.hips_stiff(True, 0.1, 0.12) and p.hips_stiff(False, None, 0.12)
        assert p.liftoff_hip_angle(-0.4, None, 0.05) == -0.4
        assert p.flight_time(0.2, 0.25) == 0.2
        torques = (1.0, 2.0, 3.0)
        assert p.correct(None, torques, ((-6, 6),) * 3, True, False, TickContext()) == (torques, None)
        assert not p.world_frame_legs and not p.uses_gait_law


def test_closed_loop_policy_decisions(closed_policy):
    p = closed_policy
    s = p.config.stance
    assert p.world_frame_legs and p.uses_gait_law
    assert p.stance_tail_start(0.6, 3.0, 1.0, 0.785) == (0.6, 1.0)  # the reference rate: the measured one rings
    lim = s.tail_return_limit_rad
    assert p.stance_tail_target(0.785 - 1.0, 0.785) == pytest.approx(0.785 - 1.0 + lim)  # at most lim per stance
    assert p.stance_tail_target(0.7, 0.785) == pytest.approx(0.785)
    assert p.flight_tail_offset(0.6, 0.785) == pytest.approx(0.6 - 0.785)
    T = 0.12
    assert p.hips_stiff(True, 0.5 * s.stiff_fraction * T, T) and not p.hips_stiff(True, 2 * s.stiff_fraction * T, T)
    assert p.hips_stiff(False, None, T)
    assert p.flight_time(0.2, 0.25) == 0.25
    assert p.liftoff_hip_angle(-0.4, None, 0.05) == -0.4  # without an estimate: as measured
    # the stance pitch integral: gain x lift-off error per stride, within its limit; reset clears it
    est = _Estimate(ok=True)
    p.reset()
    p.on_liftoff(est, 0.02)
    assert p.pitch_integral_rad == pytest.approx(s.pitch_integral_gain * 0.02)
    p.on_liftoff(_Estimate(ok=False), 0.02)  # an unusable estimate does not integrate
    assert p.pitch_integral_rad == pytest.approx(s.pitch_integral_gain * 0.02)
    for _ in range(1000):
        p.on_liftoff(est, 0.5)
    assert p.pitch_integral_rad == pytest.approx(s.pitch_integral_limit_rad)
    p.reset()
    assert p.pitch_integral_rad == 0.0


class _Estimate:
    def __init__(self, ok: bool) -> None:
        self.ok = ok
        self.pitch_rad, self.pitch_rate_rad_per_s = 0.03, 0.0
        self.height_m, self.vertical_velocity_m_per_s = 0.3, 0.5


def test_closed_loop_correction_in_flight_moves_the_tail_only(closed_policy):
    """Flight: the QP's correction goes to the tail (the hips' box is a point), within the tail drive's limits,
    and it drives the pitch acceleration to the target dynamics'."""
    p = closed_policy
    ctx = TickContext()
    ctx.joint_angles_rad = np.array([-0.5, -0.5, 0.8])
    ctx.joint_rates_rad_per_s = np.zeros(3)
    ctx.forward_speed_m_per_s = 1.0
    bounds = ((-6.0, 6.0), (-6.0, 6.0), (-6.0, 6.0))
    (t_l, t_r, t_t), res = p.correct(_Estimate(ok=True), (0.5, 0.5, 0.1), bounds, False, True, ctx)
    assert res is not None and res.solved, res
    assert (t_l, t_r) == (0.5, 0.5) and res.x[1] == 0.0
    assert t_t == pytest.approx(0.1 + res.x[0]) and -6.0 <= t_t <= 6.0
    target = -p.config.qp.kp_per_s2 * 0.03  # pitch 0.03 rad nose-down, at rest: pull it back
    assert res.pitch_acc_target_rad_per_s2 == pytest.approx(target)
    # nothing binds: the tail reaches the target pitch acceleration but for the small weight on its torque
    assert res.pitch_acc_predicted_rad_per_s2 == pytest.approx(target, rel=0.05)


def test_public_names_the_runner_reads():
    """The names a runner uses instead of private state."""
    from kangaroo_pin.sim.backend_sim import SimBackend, SimConfig

    ctl = Controller()
    backend = SimBackend(SimConfig(keep_truth_log=False))
    s = backend.reset(0)
    ctl.reset(s.t_s)
    assert ctl.estimate is None and ctl.last is None and ctl.qp_solves == 0
    for _ in range(250):
        s = backend.step(ctl.step(s))
    assert ctl.estimate is not None and ctl.last is not None and ctl.last.t_s == ctl.estimate.t_s
    assert ctl.qp_solves == 250 and ctl.qp_failures == 0
    assert ctl.touchdowns >= 1 and [e.kind for e in ctl.events][0] == "touchdown"
    assert ctl.entry is not None and ctl.nominal_entry is not None
    assert isinstance(ctl.landing_angles, list)


def test_a_false_liftoff_on_a_yielding_ground_is_cancelled_and_its_stride_updates_undone():
    """On a ground that yields 15 mm (seed 0) the first stance ends weak: the specific force dips below the lift-off
    threshold at about 0.22 s, but the legs are loaded again about 25 ms later. The controller takes the lift-off
    back (no flight leg swing against the ground) and undoes that lift-off's per-stride updates: every landing
    angle chosen belongs to a lift-off that stood."""
    from kangaroo_pin.config_io import apply_overrides
    from kangaroo_pin.experiment import ExperimentConfig
    from kangaroo_pin.experiment.setup import build_experiment

    # the scenario as traced without the lift-off momentum target (with it the first stance's contacts differ)
    overrides = {"plant.ground_sinkage_m": 0.015, "controller.stance.liftoff_momentum_gain": 0.0}
    cfg = apply_overrides(ExperimentConfig(strides=5, seed=0), overrides)
    exp = build_experiment(cfg)
    ctl, backend = exp.controller, exp.backend
    sample = backend.reset(cfg.seed)
    ctl.reset(sample.t_s)
    in_contact_stance: list[bool] = []
    while backend.truth_state().t_s < 0.265:
        cmd = ctl.step(sample)
        sample = backend.step(cmd)
        if 0.255 <= backend.truth_state().t_s and backend.truth_state().contact_active.any():
            in_contact_stance.append(ctl.phase.phase == STANCE)
    cancels = [e.t_s for e in ctl.events if e.text == "touchdown: lift-off cancelled"]
    assert ctl.cancelled_liftoffs == len(cancels) >= 1
    assert 0.24 <= cancels[0] <= 0.26
    n_liftoff_events = sum(e.kind == "liftoff" for e in ctl.events)
    assert ctl.liftoffs == n_liftoff_events - ctl.cancelled_liftoffs
    assert len(ctl.landing_angles) == ctl.liftoffs
    assert in_contact_stance and all(in_contact_stance)  # legs on the ground after the cancel: stance
