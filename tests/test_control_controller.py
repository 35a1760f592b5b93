"""The controller: phase detection, servo, the fallback on an unsolved QP, bad conditions; a short run."""

from __future__ import annotations

import math

import numpy as np
import pytest
from kangaroo_pin.control.controller import Controller, ControllerConfig
from kangaroo_pin.control.phase import (
    FLIGHT,
    STANCE,
    PhaseDetector,
    PhaseDetectorConfig,
)
from kangaroo_pin.control.pitch_qp import QpResult
from kangaroo_pin.control.servo import RateEstimator, torque_limits, voltage_for_torque

from kangaroo_pin.errors import ControlError, ParameterError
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
    est = RateEstimator(1, smoothing=0.0)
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

            monkeypatch.setattr(ctl, "_solve_qp", unsolved)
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

    res = run_experiment(ExperimentConfig(strides=2, seed=1), tmp_path / "run",
                         progress=False)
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
    ol = run_experiment(ExperimentConfig(strides=6, seed=seed, controller=ControllerConfig(mode="tail-feedforward")),
                        progress=False)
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
    speed, a = st.predicted_touchdown(0.2, 0.0, 0.2 - 1.5 ** 2 * math.sin(D(44)) ** 2 / (2 * 9.81), 9.81)
    assert a == pytest.approx(D(44), abs=1e-9) and speed == 1.5


def test_experiment_refuses_an_unplayable_condition_before_writing_anything(tmp_path):
    from kangaroo_pin.experiment import ExperimentConfig, run_experiment

    with pytest.raises(ControlError):
        run_experiment(ExperimentConfig(controller=ControllerConfig(speed_m_per_s=0.5)), tmp_path / "bad",
                       progress=False)
    assert not (tmp_path / "bad").exists()


def test_gait_config_validation():
    from kangaroo_pin.control.gait import GaitStabilizerConfig

    with pytest.raises(ParameterError, match="forward_speed"):
        GaitStabilizerConfig(forward_speed="radar")
    with pytest.raises(ParameterError, match="speed_feedback"):
        GaitStabilizerConfig(speed_feedback_rad_per_m_per_s=-1.0)


def test_controller_config_refuses_out_of_range_settings():
    with pytest.raises(ParameterError, match="stance_world_weight"):
        ControllerConfig(stance_world_weight=1.5)
    with pytest.raises(ParameterError, match="phase_signal"):
        ControllerConfig(phase_signal="loudness")
    with pytest.raises(ParameterError, match="touchdown_leg_rate_scale"):
        ControllerConfig(touchdown_leg_rate_scale=-0.1)
