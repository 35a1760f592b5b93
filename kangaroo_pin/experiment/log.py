"""Logging a run: the experiment's config and provenance, the truth / sensors / estimate / command / qp channels and
the events.

Channels (docs/runlog.md): ``truth`` (t_s, q, v, pitch_rad, com_m, contact_active, contact_points_m, in_stance,
energy_j), ``sensors`` (every sample the controller received, :mod:`kangaroo_pin.experiment.sensor_record`),
``estimate`` (the controller's pitch estimate and its health: 0 ok, 1 degraded, 2 lost), ``command``
(the controller's tick record), ``qp`` (the pitch QP's result, on ticks it ran) and ``events`` (truth touchdowns and
lift-offs, the controller's detected phases, the estimator's health changes, pushes, the failure). The config is
stored as JSON objects (:func:`kangaroo_pin.config_io.to_dict`), what the run was made with as the log's
provenance (:func:`kangaroo_pin.experiment.provenance.run_provenance`), the fields' columns and units as their
attributes.
"""

from __future__ import annotations

import math
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING, Any

from kangaroo_pin.config_io import to_dict
from kangaroo_pin.control.controller import ControllerEvent, TickRecord
from kangaroo_pin.estimation import PitchEstimate
from kangaroo_pin.experiment.config import ExperimentConfig
from kangaroo_pin.experiment.judge import StrideRow
from kangaroo_pin.experiment.provenance import field_descriptions, run_provenance
from kangaroo_pin.experiment.sensor_record import SENSORS_CHANNEL, sensor_record
from kangaroo_pin.robot.samples import SensorSample
from kangaroo_pin.runlog import RunLogWriter
from kangaroo_pin.sim.truth import TruthDetail, TruthState

if TYPE_CHECKING:
    from kangaroo_pin.experiment.setup import Experiment

__all__ = ["RunLogger", "FLUSH_EVERY_RECORDS", "FLUSH_INTERVAL_S"]

FLUSH_EVERY_RECORDS: int = 625
"""Records between the log's flushes (or :data:`FLUSH_INTERVAL_S` of wall time): 125 ticks (0.25 s simulated) of
the five per-tick channels. A flush costs about as much whatever its size (each field's HDF5 extend and write, and
an fsync: milliseconds each on this machine's disk), so flushing less often would speed the run: a synthetic log of
the runner's five channels took 154 us a tick flushed every 125 ticks, 119 us every 500 and 73 us flushed only at
its close (benchmarks/bench_log_flush.py, medians of 3 at load 4.4). Every 500 ticks, though, a logged run's peak
traced memory grew with its length (3.47 MB at 0.6 s to 4.04 MB at 4.8 s simulated; at 125 ticks it stays at the
start-up's 3.47 MB: tests/test_speed_memory.py), so the cadence stays at 125 ticks until that growth is traced."""

FLUSH_INTERVAL_S: float = 1.0
"""The longest wall time between flushes while records are appended [s].

Crash safety: events ride with the rows (``RunLogWriter(events_at_once=False)``; an fsync for each of the ~10
events per simulated second cost a fifth of a logged run, docs/speed.md). So a killed process loses what was
appended since the last flush, rows and events alike: fewer than :data:`FLUSH_EVERY_RECORDS` records (125 ticks,
0.25 s simulated) and, while the run appends every tick, those of the last second of wall time at most (a flush
happens at the first append this long after the previous one). The failure event and the summary are flushed at
once (:meth:`RunLogger.finish`)."""


def state_std(estimate: PitchEstimate, i: int) -> float:
    """The 1-sigma of the estimate's state ``i`` (STATE_NAMES order) from its covariance; NaN without one."""
    cov = estimate.covariance
    return math.sqrt(float(cov[i, i])) if cov is not None else math.nan


class RunLogger:
    """Writes one experiment's log (``path``, a ``.h5`` file); refuses an existing file unless ``overwrite``.

    With ``experiment`` (the built run) the log also holds its provenance (versions, git commit, model hashes, the
    terrain) and the columns of the model-shaped fields (q, v, contacts).
    """

    def __init__(
        self, path: Path, config: ExperimentConfig, *, overwrite: bool = False, experiment: Experiment | None = None
    ) -> None:
        metadata = run_provenance(experiment) if experiment is not None else {}
        self._writer = RunLogWriter(
            path,
            to_dict(config),
            overwrite=overwrite,
            metadata=metadata,
            flush_every=FLUSH_EVERY_RECORDS,
            flush_interval_s=FLUSH_INTERVAL_S,
            events_at_once=False,
        )
        for channel, fields in field_descriptions(experiment).items():
            for name, info in fields.items():
                self._writer.describe(channel, name, **info)
        self._events_seen = 0

    def sensors(self, t_s: float, sample: SensorSample) -> None:
        """The sensor sample the controller is about to receive, at the runner's time ``t_s`` [s]."""
        self._writer.append(SENSORS_CHANNEL, sensor_record(t_s, sample))

    def event(self, t_s: float, kind: str, detail: str = "", value: float = math.nan) -> None:
        """An event at ``t_s`` [s], with the number it carries as ``value`` (RunLogWriter.event)."""
        self._writer.event(t_s, kind, detail, value)

    def controller_events(self, t_s: float, events: list[ControllerEvent]) -> None:
        """Log the controller's events not logged yet, at the tick's time ``t_s``: its phase detector's (``touchdown``,
        ``liftoff``, with a `` (safe stop)`` tail while stopping) as ``detected_<kind>``, its messages
        ("<topic>: <what>", e.g. "safe stop: slowing to 1.5 m/s", "replan: ...") as ``controller`` events with the
        message as the detail; the value is the controller's time of the event [s]."""
        while self._events_seen < len(events):
            ev = events[self._events_seen]
            self._events_seen += 1
            if ev.kind == "message":
                self._writer.event(t_s, "controller", ev.text, value=ev.t_s)
            else:
                self._writer.event(t_s, f"detected_{ev.kind}", "controller", value=ev.t_s)  # its estimated time [s]

    def tick(
        self, state: TruthState, detail: TruthDetail, in_stance: bool, estimate: PitchEstimate, record: TickRecord
    ) -> None:
        """One tick's rows: the truth, the controller's pitch estimate and its tick record."""
        w = self._writer
        w.append(
            "truth",
            {
                "t_s": state.t_s,
                "q": state.q,
                "v": state.v,
                "pitch_rad": state.pitch_rad,
                "com_m": detail.com_m,
                "contact_active": state.contact_active,
                "contact_points_m": detail.contact_points_m,
                "in_stance": in_stance,
                "energy_j": detail.energy_j,
            },
        )
        t = state.t_s
        e = estimate
        w.append(
            "estimate",
            {
                "t_s": t,
                "pitch_rad": e.pitch_rad,
                "pitch_rate_rad_per_s": e.pitch_rate_rad_per_s,
                "height_m": e.height_m,
                "vertical_velocity_m_per_s": e.vertical_velocity_m_per_s,
                "pitch_std_rad": e.pitch_std_rad,
                "health": e.health.code,
                "gyro_bias_rad_per_s": e.gyro_bias_rad_per_s,
                "gyro_bias_std_rad_per_s": state_std(e, 1),
                "accel_bias_z_m_per_s2": e.accel_bias_z_m_per_s2,
                "accel_bias_z_std_m_per_s2": state_std(e, 4),
            },
        )
        rec = record
        w.append(
            "command",
            {
                "t_s": t,
                "volts": rec.volts,
                "hip_ref_rad": rec.hip_ref_rad,
                "tail_ref_rad": rec.tail_ref_rad,
                "hip_torque_nm": rec.hip_torque_nm,
                "tail_torque_nm": rec.tail_torque_nm,
                "stance": rec.phase == "stance",
            },
        )
        if rec.qp is not None:
            qp = rec.qp
            w.append(
                "qp",
                {
                    "t_s": t,
                    "solved": qp.solved,
                    "tail_acc_rad_per_s2": qp.x[0],
                    "hip_correction_nm": qp.x[1],
                    "solve_time_s": qp.solve_time_s,
                    "primal_residual": qp.primal_residual,
                    "active": ",".join(qp.active),
                    "status": qp.status,
                },
            )

    def finish(
        self, summary: dict[str, Any], rows: list[StrideRow], failure: str | None, failure_t: float | None
    ) -> None:
        """The failure event (if any), the summary with its per-stride rows, and status ``complete``."""
        if failure:
            self._writer.event(failure_t or 0.0, "failure", failure)
        self._writer.set_summary(summary | {"per_stride": [asdict(r) for r in rows]})
        self._writer.close("complete")

    def abort(self, exc: BaseException) -> None:
        """Close the log as ``interrupted`` (KeyboardInterrupt) or ``failed`` (the software raised)."""
        self._writer.close("interrupted" if isinstance(exc, KeyboardInterrupt) else "failed", repr(exc))
