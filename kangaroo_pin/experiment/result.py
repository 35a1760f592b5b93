"""What a run measured, from the simulation's truth, and its summary (the figures every report and sweep reads)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from kangaroo_pin.control.heading import HeadingReference
from kangaroo_pin.experiment.config import ExperimentConfig
from kangaroo_pin.experiment.judge import Judge, StrideRow

__all__ = ["ExperimentResult", "result_from_judge", "three_d_figures"]


@dataclass
class ExperimentResult:
    """What a run measured (from the simulation's truth). Angles in degrees, other figures SI; the per-tick traces
    (time [s], true pitch [rad], the estimate's error [rad]) for studies that judge a stretch of the run.

    ``stopped``: "stopped safely: <reason>" when the controller's safe stop ended the run (the robot sat down and
    came to rest, at ``stopped_time_s``): not a failure, and not a completed run either. ``realtime``: a real-time
    run's clock and link figures (:mod:`kangaroo_pin.experiment.realtime`; empty for a simulated run). ``homing``:
    what the homing before the run found (:mod:`kangaroo_pin.experiment.homing_run`; empty without homing).
    ``three_d``: on the 3-D plant (``config.model == "3d"``), its figures (:func:`three_d_figures`: roll RMS and
    maximum [deg], heading change [deg], the path in the plane [m]), which the summary carries at its top level;
    empty on the sagittal plant. ``contact_bounces``: breaks in the legs' contact too short to be a stride's flight
    (:class:`~kangaroo_pin.experiment.judge.Judge`; not counted as strides)."""

    config: ExperimentConfig
    strides_completed: int
    failure_cause: str | None
    failure_time_s: float | None
    sim_time_s: float
    wall_time_s: float
    pitch_rms_deg: float
    pitch_max_deg: float
    estimate_rms_error_deg: float
    forward_speed_m_per_s: float
    rslip_forward_speed_m_per_s: float
    qp_failures: int
    qp_solves: int
    rows: list[StrideRow] = field(default_factory=list)
    out_dir: str | None = None
    trace_t_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    trace_pitch_rad: np.ndarray = field(default_factory=lambda: np.zeros(0))
    trace_estimate_error_rad: np.ndarray = field(default_factory=lambda: np.zeros(0))
    estimator: dict[str, Any] = field(default_factory=dict)
    stopped: str | None = None
    stopped_time_s: float | None = None
    realtime: dict[str, Any] = field(default_factory=dict)
    homing: dict[str, Any] = field(default_factory=dict)
    three_d: dict[str, Any] = field(default_factory=dict)
    contact_bounces: int = 0

    @property
    def ok(self) -> bool:
        """The run completed the requested strides without a failure."""
        return self.failure_cause is None and self.strides_completed >= self.config.strides

    def summary(self) -> dict[str, Any]:
        """The run's figures as a flat dict (plus ``condition`` and ``disturbances`` groups), as logged."""
        c, ctl, plant, dist = self.config, self.config.controller, self.config.plant, self.config.disturbances
        speed_err = (
            (100.0 * (self.forward_speed_m_per_s - self.rslip_forward_speed_m_per_s) / self.rslip_forward_speed_m_per_s)
            if math.isfinite(self.forward_speed_m_per_s)
            else math.nan
        )
        return (
            {
                "controller": ctl.mode,
                "seed": c.seed,
                "strides_requested": c.strides,
                "strides_completed": self.strides_completed,
                "contact_bounces": self.contact_bounces,
                "completed": self.ok,
                "failure_cause": self.failure_cause,
                "failure_time_s": self.failure_time_s,
                "stopped": self.stopped,
                "stopped_time_s": self.stopped_time_s,
                "pitch_rms_deg": self.pitch_rms_deg,
                "pitch_max_deg": self.pitch_max_deg,
                "estimate_rms_error_deg": self.estimate_rms_error_deg,
                "forward_speed_m_per_s": self.forward_speed_m_per_s,
                "rslip_forward_speed_m_per_s": self.rslip_forward_speed_m_per_s,
                "forward_speed_error_percent": speed_err,
                "qp_failures": self.qp_failures,
                "qp_solves": self.qp_solves,
                "sim_time_s": self.sim_time_s,
                "wall_time_s": self.wall_time_s,
                "real_time_factor": self.sim_time_s / self.wall_time_s if self.wall_time_s > 0 else math.nan,
                "condition": {
                    "speed_m_per_s": ctl.speed_m_per_s,
                    "alpha_deg": math.degrees(ctl.alpha_rad),
                    "beta_deg": math.degrees(ctl.beta_rad),
                },
                "disturbances": {
                    "body_mass_scale": plant.body_mass_scale,
                    "leg_stiffness_scale": plant.leg_stiffness_scale,
                    "terrain_amplitude_m": plant.terrain_amplitude_m,
                    "pushes": dist.pushes,
                    "sensor_faults": dist.sensor_faults,
                },
                "estimator": self.estimator,
                "out_dir": self.out_dir,
            }
            | {key: group for key, group in (("realtime", self.realtime), ("homing", self.homing)) if group}
            | self.three_d
        )


def three_d_figures(judge: Judge, reference: HeadingReference | None = None) -> dict[str, Any]:
    """A 3-D run's figures from its judge and the commanded path ``reference`` (None: straight): ``model``,
    ``roll_rms_deg``, ``roll_max_deg`` and ``roll_mean_deg`` (signed: a turn's lean, positive with the left side up)
    over every tick; the heading change ``heading_change_deg`` (the true yaw,
    unwrapped, last tick minus first; positive to the left) and the path's over the same time,
    ``heading_change_commanded_deg``; ``heading_error_rms_deg`` and ``heading_error_final_deg``, the true heading
    against the path's at every tick; ``turn_rate_commanded_deg_per_s`` and ``turn_path``; ``lateral_offset_m`` (the
    base's final y) and ``path_xy_m``: the base's (x, y) at the start and at each truth touchdown [m]. Empty for a
    sagittal judge."""
    if not judge.free_flyer:
        return {}
    reference = reference or HeadingReference(0.0)
    roll = np.array(judge.rolls_rad) if judge.rolls_rad else np.zeros(1)
    heading = np.array(judge.headings_rad) if judge.headings_rad else np.zeros(1)
    t = np.array(judge.times_s) if judge.times_s else np.zeros(1)
    t0 = float(t[0])
    commanded = np.array([reference.heading_rad(float(ti) - t0) for ti in t])
    error = (heading - heading[0]) - commanded
    path = [[float(x), float(y)] for x, y in judge.path_xy_m]
    return {
        "model": "3d",
        "roll_rms_deg": math.degrees(float(np.sqrt(np.mean(roll * roll)))),
        "roll_max_deg": math.degrees(float(np.max(np.abs(roll)))),
        "roll_mean_deg": math.degrees(float(np.mean(roll))),
        "heading_change_deg": math.degrees(float(heading[-1] - heading[0])),
        "heading_change_commanded_deg": math.degrees(float(commanded[-1])),
        "heading_error_rms_deg": math.degrees(float(np.sqrt(np.mean(error * error)))),
        "heading_error_final_deg": math.degrees(float(error[-1])),
        "turn_rate_commanded_deg_per_s": math.degrees(reference.turn_rate_rad_per_s),
        "turn_path": reference.path,
        "lateral_offset_m": path[-1][1] if path else 0.0,
        "path_xy_m": path,
    }


def result_from_judge(
    config: ExperimentConfig,
    judge: Judge,
    *,
    failure: str | None,
    failure_t: float | None,
    sim_time_s: float,
    wall_time_s: float,
    rslip_speed_m_per_s: float,
    qp_failures: int,
    qp_solves: int,
    out_dir: str | None,
    estimator: dict[str, Any] | None = None,
    stopped: str | None = None,
    stopped_t: float | None = None,
    homing: dict[str, Any] | None = None,
) -> ExperimentResult:
    """The result of a judged run: pitch and estimate-error RMS over every tick, mean stride speed."""
    p = np.array(judge.pitches_rad) if judge.pitches_rad else np.zeros(1)
    est_err = judge.estimate_errors_rad
    speeds = [r.forward_speed_m_per_s for r in judge.rows]
    return ExperimentResult(
        config=config,
        strides_completed=judge.strides,
        contact_bounces=judge.bounces,
        failure_cause=failure,
        failure_time_s=failure_t,
        sim_time_s=sim_time_s,
        wall_time_s=wall_time_s,
        pitch_rms_deg=math.degrees(float(np.sqrt(np.mean(p * p)))),
        pitch_max_deg=math.degrees(float(np.max(np.abs(p)))),
        estimate_rms_error_deg=math.degrees(float(np.sqrt(np.mean(np.square(est_err))))) if est_err else math.nan,
        forward_speed_m_per_s=float(np.mean(speeds)) if speeds else math.nan,
        rslip_forward_speed_m_per_s=rslip_speed_m_per_s,
        qp_failures=qp_failures,
        qp_solves=qp_solves,
        rows=judge.rows,
        out_dir=out_dir,
        trace_t_s=np.array(judge.times_s),
        trace_pitch_rad=np.array(judge.pitches_rad),
        trace_estimate_error_rad=np.array(est_err),
        estimator=estimator or {},
        stopped=stopped,
        stopped_time_s=stopped_t if stopped is not None else None,
        homing=homing or {},
        three_d=three_d_figures(
            judge, HeadingReference(config.controller.lateral.turn_rate_rad_per_s, config.controller.lateral.turn_path)
        ),
    )
