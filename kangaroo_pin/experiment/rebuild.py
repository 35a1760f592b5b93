"""A logged experiment rebuilt from its log: the config it ran and the robot description its controller used.

``kangaroo run --from-log RUN`` runs :func:`logged_config` again (the simulation is deterministic given the config,
so the summary comes out the same but for the wall time); ``kangaroo estimate RUN`` and the log-replay backend
read the same config. A log records its URDF and its gait database by path and SHA-256 (format 3): the shipped
file is taken whatever its path was on the machine that ran it, another one where its recorded path still holds the
same bytes (else a ConfigError says which file is gone or changed).
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any

from kangaroo_pin.control.database import default_database_path
from kangaroo_pin.errors import ConfigError
from kangaroo_pin.experiment.config import ExperimentConfig, experiment_config_from_log_dict
from kangaroo_pin.experiment.provenance import file_sha256
from kangaroo_pin.model import default_urdf_path
from kangaroo_pin.runlog import RunLog, RunLogError

__all__ = ["logged_config", "logged_urdf", "logged_database", "summary_differences", "RUN_DEPENDENT_KEYS"]

RUN_DEPENDENT_KEYS: frozenset[str] = frozenset({"wall_time_s", "real_time_factor", "out_dir"})
"""Summary keys that describe the computer's run, not the experiment (left out of a reproduction's comparison)."""


def logged_config(run: RunLog) -> ExperimentConfig:
    """The experiment the log ran (its ``config_json``).

    Raises:
        RunLogError: a format-1 log, whose controller settings were stored as a Python repr (not rebuildable).
    """
    cfg, note = experiment_config_from_log_dict(run.config, run.format_version)
    if note:
        raise RunLogError(f"{run.path}: cannot rebuild the run: {note}")
    return cfg


def logged_urdf(run: RunLog, *, warn: bool = True) -> Path | None:
    """The URDF the run's controller used: None for the shipped one (by hash), else its recorded path.

    A log without provenance (format 1-2) gives None (those runs could only be made with the shipped URDF through
    ``kangaroo run``; a ``--urdf`` given then is not recorded), with a note on stderr if ``warn``.

    Raises:
        ConfigError: the recorded URDF is not the shipped one and its file is gone or has changed.
    """
    model = run.provenance.get("controller_model") or {}
    sha = model.get("urdf_sha256", "")
    if not sha:
        if warn:
            print(
                f"kangaroo: {run.path} does not record its URDF (format {run.format_version}); "
                "assuming the shipped one",
                file=sys.stderr,
            )
        return None
    if sha == file_sha256(default_urdf_path()):
        return None
    path = Path(model.get("urdf_path", ""))
    if path.is_file() and file_sha256(path) == sha:
        return path
    raise ConfigError(
        f"{run.path}: the run's URDF {path} (sha256 {sha[:12]}...) is not the shipped one and that file is gone or "
        f"has changed; pass --urdf with the file the run used"
    )


def logged_database(run: RunLog) -> Path | None:
    """The gait database file the run's controller played: None for the shipped one (by hash, or a log that does not
    record its database: format 1-2 and format-3 logs before the record, whose ``kangaroo run`` took the shipped one
    unless ``--database`` was given), else its recorded path, checked against the recorded SHA-256.

    Raises:
        ConfigError: the run played a database built in memory (no file), or its file is gone or has other bytes.
    """
    db = run.provenance.get("database") or {}
    if not db:
        return None
    sha, path = str(db.get("sha256", "")), Path(str(db.get("path", "")))
    if not sha:
        raise ConfigError(
            f"{run.path}: the run's gait database was built in memory, not loaded from a file; pass --database with "
            "a file holding it"
        )
    if sha == file_sha256(default_database_path()):
        return None
    if not path.is_file():
        raise ConfigError(
            f"{run.path}: the run's gait database {path} (sha256 {sha[:12]}...) is gone; pass --database with the "
            "file the run used"
        )
    now = file_sha256(path)
    if now != sha:
        raise ConfigError(
            f"{run.path}: the run's gait database {path} has changed since the run (sha256 {now[:12]}..., the run "
            f"recorded {sha[:12]}...); pass --database with the file the run used"
        )
    return path


def _as_logged(value: Any) -> Any:
    """``value`` as the log's JSON gives it back (tuples as lists, numpy scalars as numbers)."""
    return json.loads(json.dumps(value, default=lambda o: o.item() if hasattr(o, "item") else str(o)))


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return bool(a == b)


def summary_differences(logged: dict[str, Any], new: dict[str, Any]) -> dict[str, tuple[Any, Any]]:
    """The summary keys whose values differ between a logged run and its rerun, as (logged, new); the keys of
    :data:`RUN_DEPENDENT_KEYS` and keys only one side has (a newer version's additions) are not compared. Floats are
    compared exactly (NaN equals NaN)."""
    new_json = _as_logged(new)
    out = {}
    for key in sorted(set(logged) & set(new_json) - RUN_DEPENDENT_KEYS):
        if not _same(logged[key], new_json[key]):
            out[key] = (logged[key], new_json[key])
    return out
