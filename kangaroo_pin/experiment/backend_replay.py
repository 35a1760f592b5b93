"""A log-replay backend: a run log's sensor samples fed to the onboard stack again, its truth to the runner.

:class:`ReplayBackend` implements the robot's contract (:class:`~kangaroo_pin.robot.backend.Backend`) from a log's
``sensors`` channel: ``reset`` returns the first sample the logged controller received, each ``step`` the next,
whatever the command (the logged robot already moved). It also implements
:class:`~kangaroo_pin.sim.truth.TruthBackend` from the log's ``truth`` channel (which must have a row per tick:
``log_every_ticks`` 1), so the experiment runner judges a replayed run exactly as it judged the logged one, with no
simulator in the loop. Pushes are in the logged motion already (``apply_impulse`` does nothing).

Run with the logged controller config, the controller computes the very commands it sent in the run: the backend
compares each command with the logged ``command/volts`` of its tick (:attr:`ReplayBackend.max_command_difference_v`).
With another config it is an open-loop replay: the sensors do not answer the new commands, which is what estimator
work wants (the estimate from the same data) and not a test of a controller.

>>> backend = ReplayBackend(read_run_log("runs/NAME"))
>>> exp = build_experiment(logged_config(run), backend_factory=lambda *a, **k: backend)
>>> result = run(exp)        # the logged run's summary, computed again from its sensors
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from kangaroo_pin.errors import SimulationError
from kangaroo_pin.experiment.sensor_record import SENSORS_CHANNEL, sensor_samples
from kangaroo_pin.robot.samples import MotorCommand, SensorSample
from kangaroo_pin.runlog import RunLog, RunLogError
from kangaroo_pin.sim.plant import CANDIDATE_NAMES
from kangaroo_pin.sim.truth import TruthDetail, TruthState

__all__ = ["ReplayBackend"]


class ReplayBackend:
    """The samples and truth of a run log as a backend (see the module docstring).

    Args:
        run: the log, read with its ``sensors`` channel (and ``truth`` for :meth:`truth_state`).
    Raises:
        RunLogError: the log has no sensors channel (written before format 3), or it is empty.
    Attributes:
        commands: the commands received, one per step.
        max_command_difference_v: the largest |command - logged command| over the steps so far [V] (NaN before a
            step or without a logged command channel of one row per tick).
    """

    def __init__(self, run: RunLog) -> None:
        if not run.has(SENSORS_CHANNEL) or len(run.channel(SENSORS_CHANNEL)["t_s"]) == 0:
            raise RunLogError(
                f"{run.path}: no sensors channel to replay (logs have it from format 3; this one is format "
                f"{run.format_version}); run the experiment again with this version"
            )
        self.run = run
        self._samples: list[SensorSample] = sensor_samples(run.channel(SENSORS_CHANNEL))
        self._tick_t_s = np.asarray(run.channel(SENSORS_CHANNEL)["t_s"])
        n = len(self._samples)
        self._truth = run.channels.get("truth") if run.has("truth") else None
        if self._truth is not None and len(self._truth["t_s"]) not in (n, n - 1):
            self._truth = None  # logged every k-th tick: no truth for most ticks
        cmd = run.channels.get("command")
        self._logged_volts = cmd["volts"] if cmd is not None and len(cmd["t_s"]) in (n, n - 1) else None
        period = run.provenance.get("control_period_s")
        self._period_s = float(period) if period else float(np.median(np.diff(self._tick_t_s))) if n > 1 else 0.002
        names = run.provenance.get("contact_names")
        self._contact_names: tuple[str, ...] = tuple(names) if names else CANDIDATE_NAMES
        self._k = -1
        self.commands: list[MotorCommand] = []
        self.max_command_difference_v = math.nan

    # ------------------------------------------------------------------ Backend
    @property
    def control_period_s(self) -> float:
        """The logged run's control period [s]."""
        return self._period_s

    @property
    def has_truth(self) -> bool:
        """The log has a truth row per tick: the runner can judge the replayed run (:meth:`truth_state`)."""
        return self._truth is not None

    @property
    def n_samples(self) -> int:
        """The samples the log holds (the logged run's ticks)."""
        return len(self._samples)

    def reset(self, seed: int) -> SensorSample:
        """Back to the log's first sample (``seed`` is the log's: the noise is in the samples)."""
        self._k = 0
        self.commands = []
        self.max_command_difference_v = math.nan
        return self._samples[0]

    def step(self, command: MotorCommand) -> SensorSample:
        """The next logged sample (the command is recorded and compared with the logged one).

        The logged run's last step produced a sample its controller never received (the run ended on that tick):
        that step gives the last logged sample again.

        Raises:
            SimulationError: the logged run's simulation failed at this step (its truth ends a tick before its
                samples; the message is the logged cause's), or the log has no further tick.
        """
        if self._k < 0:
            raise SimulationError("ReplayBackend.step() before reset()")
        self._compare(command)
        self.commands.append(command)
        self._k += 1
        n = len(self._samples)
        n_truth = len(self._truth["t_s"]) if self._truth is not None else n
        if self._k > n_truth:
            cause = str((self.run.summary or {}).get("failure_cause") or "")
            prefix = "simulation diverged: "
            raise SimulationError(
                cause[len(prefix) :]
                if cause.startswith(prefix)
                else f"the log {self.run.path} ends here (its run stopped after {n_truth} ticks)"
            )
        return self._samples[min(self._k, n - 1)]

    def _compare(self, command: MotorCommand) -> None:
        if self._logged_volts is None or self._k >= len(self._logged_volts):
            return
        d = float(np.max(np.abs(command.as_array() - self._logged_volts[self._k])))
        if not d <= self.max_command_difference_v:  # NaN at first
            self.max_command_difference_v = d

    def close(self) -> None:
        """Nothing to release (idempotent)."""

    # ------------------------------------------------------------------ TruthBackend
    @property
    def contact_names(self) -> tuple[str, ...]:
        return self._contact_names

    def _truth_row(self) -> int:
        if self._truth is None:
            raise RunLogError(
                f"{self.run.path}: the truth channel does not hold one row per tick (log_every_ticks > 1, or no "
                f"truth); a replay can feed the sensors but not judge the run"
            )
        return min(max(self._k - 1, 0), len(self._truth["t_s"]) - 1)

    def truth_state(self) -> TruthState:
        """The logged truth after the last step; before the first step the first row's state at the first sample's
        time (the runner reads only its time there)."""
        i = self._truth_row()
        tr = self._truth
        assert tr is not None
        q, v = tr["q"][i], tr["v"][i]
        t = float(tr["t_s"][i]) if self._k > 0 else float(self._tick_t_s[0])
        return TruthState(
            t_s=t,
            x_m=float(q[0]),
            z_m=float(q[1]),
            pitch_rad=float(tr["pitch_rad"][i]),
            vx_m_per_s=float(v[0]),
            q=q.copy(),
            v=v.copy(),
            contact_active=tr["contact_active"][i].copy(),
        )

    def truth_detail(self) -> TruthDetail:
        """The logged COM [m], contact points [m] and energy [J] after the last step."""
        i = self._truth_row()
        tr = self._truth
        assert tr is not None
        points = tr["contact_points_m"][i].copy()
        return TruthDetail(com_m=tr["com_m"][i].copy(), contact_points_m=points, energy_j=float(tr["energy_j"][i]))

    def apply_impulse(self, impulse_world_ns: Any) -> None:
        """Nothing: the logged motion has the run's pushes in it."""
