"""The run: the controller against a judged backend, tick by tick, logged and judged from the truth.

One tick: the controller steps on the last sensor sample; a push that is due goes to the backend; the backend steps
with the controller's command; the runner reads the backend's truth (:meth:`TruthBackend.truth_state`), the judge
counts strides and applies the failure rules, the logger writes the channels. The runner uses the controller only
through its public names (``step``, ``reset``, ``last``, ``events``, ``nominal_entry``, ``qp_failures``, and the
estimate and tick record read through :func:`controller_estimate` / :func:`controller_record`) and the backend only
through :class:`~kangaroo_pin.sim.truth.TruthBackend`, so a network or log-replay backend can stand in for the
simulation.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tqdm import tqdm

from kangaroo_pin import interrupts
from kangaroo_pin.control.controller import Controller, TickRecord
from kangaroo_pin.control.database import GaitDatabase, load_database
from kangaroo_pin.control.safe_stop import STOP_STOPPED
from kangaroo_pin.errors import ConfigError, ControlError, SimulationError
from kangaroo_pin.estimation import PitchEstimate
from kangaroo_pin.experiment.config import ExperimentConfig
from kangaroo_pin.experiment.judge import Judge
from kangaroo_pin.experiment.log import RunLogger
from kangaroo_pin.experiment.result import ExperimentResult, result_from_judge
from kangaroo_pin.experiment.setup import BackendFactory, Experiment, build_experiment
from kangaroo_pin.runlog import LOG_FILE_NAME
from kangaroo_pin.sim.truth import TruthState

__all__ = [
    "run_experiment",
    "run",
    "controller_estimate",
    "controller_record",
    "estimator_report",
    "Outcome",
    "run_end",
    "judged_result",
    "log_tick",
    "log_safe_stop_stage",
    "push_if_due",
    "new_judge",
    "calibrate_gyro_at_rest",
]


# ---------------------------------------------------------------- the controller's state the runner reads
def controller_estimate(ctl: Controller) -> PitchEstimate:
    """The controller's last pitch estimate (ControlError before its first step)."""
    if ctl.estimate is None:
        raise ControlError("the controller has no pitch estimate before its first step()")
    return ctl.estimate


def controller_record(ctl: Controller) -> TickRecord:
    """What the controller did on its last tick (ControlError before its first step)."""
    record = ctl.last
    if record is None:
        raise ControlError("the controller has no tick record before its first step()")
    return record


def estimator_report(ctl: Controller) -> dict[str, Any]:
    """The estimator's counts over the run: ticks per health reason, refusals per reason, re-initialisations."""
    ekf = ctl.ekf
    return {
        "health_ticks": ekf.health_counts,
        "health_transitions": len(ekf.health_transitions),
        "refusals": dict(ekf.rejection_counts),
        "reinitialisations": len(ekf.reinit_times_s),
    }


# ---------------------------------------------------------------- the loop
@dataclass
class Outcome:
    """How a run's loop ended: after ``ticks`` ticks, with the judge's failure (and its time [s]), or the safe stop
    (``stopped``: "stopped safely: <reason>"), or neither (the requested strides)."""

    ticks: int
    failure: str | None
    failure_t: float | None
    stopped: str | None = None


def run_experiment(
    config: ExperimentConfig | None = None,
    out_dir: str | Path | None = None,
    *,
    progress: bool = True,
    overwrite: bool = False,
    viewer: Any = None,
    backend_factory: BackendFactory | None = None,
    urdf: str | Path | None = None,
    database: GaitDatabase | str | Path | None = None,
) -> ExperimentResult:
    """Run one experiment; log it to ``out_dir/log.h5`` (if given) and return what it measured.

    Args:
        config: the experiment (default ``ExperimentConfig()``).
        out_dir: run directory for the log (None: no log).
        progress: a strides progress bar on stderr.
        overwrite: replace an existing log.
        viewer: anything with ``show(q, contact_points_m, *, t_s, pitch_rad, pitch_est_rad, strides)`` (e.g. a
            LiveViewer: the readout's time [s], true and estimated pitch [rad], strides completed), called every tick.
        backend_factory: builds the backend (default SimBackend; see :mod:`kangaroo_pin.experiment.setup`).
        urdf: a robot description for the controller and the plant (default: the shipped one).
        database: a gait database, or its file (default: the shipped one).
    Raises:
        ControlError: before anything runs or is written, if the commanded condition is not in the database.
        ModelError, DatabaseError: before anything runs or is written, if ``urdf`` or ``database`` is unusable.
    """
    config = config or ExperimentConfig()
    db = load_database(database) if isinstance(database, (str, Path)) else database
    exp = build_experiment(config, backend_factory, urdf=urdf, database=db)
    return run(exp, out_dir, progress=progress, overwrite=overwrite, viewer=viewer)


def run(
    exp: Experiment,
    out_dir: str | Path | None = None,
    *,
    progress: bool = True,
    overwrite: bool = False,
    viewer: Any = None,
) -> ExperimentResult:
    """Run an experiment that :func:`build_experiment` built (the arguments as for :func:`run_experiment`)."""
    logger = (
        RunLogger(Path(out_dir) / LOG_FILE_NAME, exp.config, overwrite=overwrite, experiment=exp)
        if out_dir is not None
        else None
    )
    backend = exp.backend
    judge = new_judge(exp)
    bar = (
        tqdm(
            total=exp.config.strides,
            desc=f"{exp.config.controller.mode} strides",
            file=sys.stderr,
            leave=False,
            dynamic_ncols=True,
        )
        if progress
        else None
    )
    t_wall = time.perf_counter()
    try:
        outcome = _loop(exp, judge, logger, viewer, bar)
    except BaseException as exc:
        if logger:
            logger.abort(exc)
        raise
    finally:
        if bar:
            bar.close()
    wall = time.perf_counter() - t_wall
    result = judged_result(exp, judge, outcome, (outcome.ticks + 1) * backend.control_period_s, wall, out_dir)
    if logger:
        logger.finish(result.summary(), result.rows, outcome.failure, outcome.failure_t)
    backend.close()
    return result


def _loop(exp: Experiment, judge: Judge, logger: RunLogger | None, viewer: Any, bar: Any) -> Outcome:
    """Tick until the requested strides, a failure, or the time limit."""
    ctl, backend, pushes = exp.controller, exp.backend, exp.pushes
    every = exp.config.log_every_ticks
    sample = backend.reset(exp.config.seed)
    ctl.reset(sample.t_s)
    calibrate_gyro_at_rest(ctl, backend)
    state = backend.truth_state()
    stop_at, stop_stage = exp.config.stop_at_s, ctl.safe_stop.stage
    tick = speeds_given = 0
    for tick in range(exp.n_ticks):
        interrupts.check()  # a Ctrl-C / SIGTERM whose first raise Python swallowed (kangaroo_pin.interrupts)
        if stop_at is not None and state.t_s >= stop_at:
            ctl.request_stop(f"requested at {stop_at:g} s")
        speeds_given = scripted_speed_if_due(exp, state.t_s, speeds_given, logger)
        if logger:
            logger.sensors(state.t_s, sample)  # every sample the controller receives (log_every_ticks or not)
        cmd = ctl.step(sample)
        if pushes is not None:
            push_if_due(exp, state.t_s, logger)
        try:
            sample = backend.step(cmd)
        except SimulationError as exc:
            return Outcome(tick, f"simulation diverged: {exc}", backend.truth_state().t_s)
        state = backend.truth_state()
        rec = controller_record(ctl)
        strides_before = judge.strides
        touchdown, liftoff = judge.observe(state, rec.pitch_est_rad)
        if bar and judge.strides > strides_before:
            bar.update(1)
        if logger:
            log_tick(logger, exp, judge, state, touchdown, liftoff, tick % every == 0)
            stop_stage = log_safe_stop_stage(logger, ctl, state.t_s, stop_stage)
        if viewer is not None:
            contacts = backend.truth_detail().contact_points_m[state.contact_active]
            viewer.show(
                state.q.copy(),
                contacts,
                t_s=state.t_s,
                pitch_rad=state.pitch_rad,
                pitch_est_rad=rec.pitch_est_rad,
                strides=judge.strides,
            )
        end = run_end(exp, judge, state, tick)
        if end is not None:
            return end
    return Outcome(tick, "time limit reached before the requested strides", state.t_s)


def new_judge(exp: Experiment) -> Judge:
    """The judge of ``exp``'s run: its backend's contact candidates, the commanded gait's period and flight time,
    and on the 3-D model the 3-D rules (roll limit, heading, the path)."""
    entry = exp.controller.nominal_entry
    return Judge(exp.backend.contact_names, entry.period_s, entry.flight_time_s, free_flyer=exp.config.model == "3d")


def calibrate_gyro_at_rest(ctl: Controller, backend: Any) -> None:
    """The stand before the run: the controller's gyro calibration (its lateral layer's bias) from the backend's
    readings with the robot held still, when the controller asks for one (``Controller.gyro_calibration_s``)."""
    duration = ctl.gyro_calibration_s
    if duration <= 0.0:
        return
    at_rest = getattr(backend, "gyro_at_rest", None)
    if at_rest is None:
        raise ConfigError(
            f"the controller asks for a {duration:g} s gyro calibration at rest, which this backend "
            f"({type(backend).__name__}) cannot give; set controller.lateral.gyro_calibration_s=0 to run without"
        )
    ctl.calibrate_gyro(at_rest(duration))


def run_end(exp: Experiment, judge: Judge, state: TruthState, tick: int) -> Outcome | None:
    """The run's end at this tick's truth, if it came: the judge's failure (the tail tip is a support while the
    safe stop sits the robot down), the safe stop at rest, or the requested strides done."""
    stop = exp.controller.safe_stop
    failure = judge.failure(state, sitting=stop.in_control)
    if failure:
        return Outcome(tick, failure, state.t_s)
    if stop.stage == STOP_STOPPED:
        return Outcome(tick, None, None, f"stopped safely: {stop.reason}")
    if judge.strides >= exp.config.strides:
        return Outcome(tick, None, None)
    return None


def judged_result(
    exp: Experiment, judge: Judge, outcome: Outcome, sim_time_s: float, wall_time_s: float, out_dir: str | Path | None
) -> ExperimentResult:
    """The result of a finished loop: the judge's figures and the controller's counts [s for the times]; a 3-D run's
    figures add the gyro bias its calibration at rest found (``gyro_bias_calibrated_deg_per_s``, zeros without)."""
    ctl = exp.controller
    result = result_from_judge(
        exp.config,
        judge,
        failure=outcome.failure,
        failure_t=outcome.failure_t,
        sim_time_s=sim_time_s,
        wall_time_s=wall_time_s,
        rslip_speed_m_per_s=ctl.nominal_entry.mean_forward_speed_m_per_s,
        qp_failures=ctl.qp_failures,
        qp_solves=ctl.qp_solves,
        out_dir=str(out_dir) if out_dir is not None else None,
        estimator=estimator_report(ctl),
        stopped=outcome.stopped,
        stopped_t=ctl.safe_stop.stopped_s,
        homing=getattr(exp.backend, "homing_report", None),  # set by a homed backend (experiment.homing_run)
    )
    if result.three_d and ctl.lateral is not None:
        result.three_d["gyro_bias_calibrated_deg_per_s"] = [
            math.degrees(float(b)) for b in ctl.lateral.gyro_bias_rad_per_s
        ]
    return result


def log_safe_stop_stage(logger: RunLogger, ctl: Controller, t_s: float, last_stage: str) -> str:
    """Log a ``safe_stop`` event if the safe stop moved on from ``last_stage`` (:mod:`kangaroo_pin.control.safe_stop`);
    returns its stage now."""
    stage = ctl.safe_stop.stage
    if stage != last_stage:
        logger.event(t_s, "safe_stop", f"{stage}: {ctl.safe_stop.reason}")
    return stage


def scripted_speed_if_due(exp: Experiment, t_s: float, done: int, logger: RunLogger | None) -> int:
    """Give the controller the scripted speed set-points (``ExperimentConfig.speed_changes``) due at ``t_s`` [s],
    ``done`` of them given before; returns how many have been given now."""
    changes = exp.config.speed_changes
    while done < len(changes) and t_s >= changes[done][0]:
        speed = changes[done][1]
        exp.controller.set_speed_setpoint(speed)
        if logger:
            logger.event(t_s, "speed_setpoint", f"{speed:g} m/s (scripted)")
        done += 1
    return done


def push_if_due(exp: Experiment, t_s: float, logger: RunLogger | None) -> None:
    """Give the backend the push that is due at ``t_s`` (the state before this tick's step), if any."""
    assert exp.pushes is not None
    push = exp.pushes.due(t_s)
    if push is None:
        return
    impulse, ang = push
    exp.backend.apply_impulse(impulse)
    if logger:
        logger.event(t_s, "push", f"{exp.config.disturbances.push_impulse_ns} N s at {math.degrees(ang):.0f} deg")


def log_tick(
    logger: RunLogger, exp: Experiment, judge: Judge, state: TruthState, touchdown: bool, liftoff: bool, channels: bool
) -> None:
    """One tick's events (truth touchdown / lift-off, the controller's detections) and, if ``channels``, rows."""
    t = state.t_s
    if touchdown:
        logger.event(t, "touchdown", "truth")
    if liftoff:
        logger.event(t, "liftoff", "truth")
    ctl = exp.controller
    logger.controller_events(t, ctl.events)
    est = controller_estimate(ctl)
    if ctl.ekf.last_health_change_s == est.t_s:  # the health level changed on this tick
        health = est.health
        logger.event(t, "estimator_health", f"{health.level}: {', '.join(health.reasons) or 'no reasons'}")
    if channels:
        logger.tick(
            state, exp.backend.truth_detail(), judge.in_stance, controller_estimate(ctl), controller_record(ctl)
        )
