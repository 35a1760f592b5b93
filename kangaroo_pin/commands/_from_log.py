"""``kangaroo run --from-log RUN [--replay]``: what the rerun of a logged experiment takes from its log, and the
comparison of the new summary with the logged one."""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from kangaroo_pin.errors import KangarooError
from kangaroo_pin.runlog import RunLog, read_run_log

__all__ = ["FromLog", "from_log_source"]


@dataclass
class FromLog:
    """A logged run to rerun: its log, the controller's URDF and gait database files (None: the shipped ones), the
    replay backend (None: simulate)."""

    run: RunLog
    urdf: Path | None
    database: Path | None = None
    replay: Any = None
    _differences: dict[str, tuple[Any, Any]] = field(default_factory=dict)

    def backend_factory(self) -> Any:
        """The runner's backend factory: the replay backend for any sim config, or None (the simulator)."""
        if self.replay is None:
            return None
        replay = self.replay
        return lambda *args, **kwargs: replay

    def report(self, summary: dict[str, Any]) -> dict[str, Any]:
        """The keys ``kangaroo run --json`` adds: the log, whether the summary is the logged one, what differs."""
        # imported here: see commands/run.py (the experiment package loads the controller and the simulator)
        from kangaroo_pin.experiment.rebuild import summary_differences

        self._differences = summary_differences(self.run.summary or {}, summary)
        out: dict[str, Any] = {
            "from_log_path": str(self.run.path),
            "reproduces_log": not self._differences,
            "differences": {k: {"logged": a, "new": b} for k, (a, b) in self._differences.items()},
        }
        if self.replay is not None:
            out["replay_max_command_difference_v"] = self.replay.max_command_difference_v
        return out

    def print_report(self) -> None:
        """One line on the reproduction, and one per differing key (the text output)."""
        if not self._differences:
            print(f"from log {self.run.path}: the summary is the logged run's (all but the wall time)")
            return
        print(f"from log {self.run.path}: {len(self._differences)} summary keys differ from the logged run's:")
        for key, (a, b) in self._differences.items():
            print(f"  {key}: logged {a!r:.60}, now {b!r:.60}")


def from_log_source(args: argparse.Namespace) -> FromLog | None:
    """The logged run ``--from-log`` names (None without it), with the replay backend if ``--replay``; its URDF and
    gait database unless ``--urdf`` / ``--database`` name others.

    Raises:
        KangarooError: ``--replay`` without ``--from-log``, or a log whose truth cannot judge a replay.
        ConfigError: the run's URDF or gait database file is gone or has changed.
    """
    if not args.from_log:
        if args.replay:
            raise KangarooError("--replay replays a log: pass --from-log RUN with it")
        return None
    from kangaroo_pin.experiment.backend_replay import ReplayBackend  # see report()
    from kangaroo_pin.experiment.rebuild import logged_database, logged_urdf

    run = read_run_log(args.from_log, channels=bool(args.replay))  # the channels only to replay them
    if run.summary is None:
        print(f"kangaroo: {run.path} has no summary (status {run.status}); nothing to compare with", file=sys.stderr)
    urdf = None if args.urdf else logged_urdf(run)
    database = None if args.database else logged_database(run)
    replay = None
    if args.replay:
        replay = ReplayBackend(run)
        if not replay.has_truth:
            raise KangarooError(
                f"{run.path}: --replay needs the truth logged on every tick (the run had log_every_ticks "
                f"{run.config.get('log_every_ticks')}); rerun it without --replay"
            )
    return FromLog(run=run, urdf=urdf, database=database, replay=replay)
