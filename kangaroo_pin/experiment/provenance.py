"""What a run was made with, for its log: software versions, the git commit, the models' and the gait database's
hashes, the terrain, the names of the model-shaped fields' columns.

``run_provenance(exp)`` is stored as the log's root attribute ``provenance_json``; ``field_descriptions(exp)`` as
the attributes ``columns`` / ``column_units`` / ``description`` of the fields it names (docs/runlog.md).
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import platform
import subprocess
from pathlib import Path
from typing import TYPE_CHECKING, Any

from kangaroo_pin import __version__
from kangaroo_pin.control.database import GaitDatabase, default_database_path
from kangaroo_pin.experiment.sensor_record import SENSOR_FIELD_INFO, SENSORS_CHANNEL
from kangaroo_pin.model import KangarooModel
from kangaroo_pin.robot.conventions import ACTUATED_JOINTS
from kangaroo_pin.terrain_io import terrain_definition

if TYPE_CHECKING:
    from kangaroo_pin.experiment.setup import Experiment

__all__ = [
    "run_provenance",
    "field_descriptions",
    "git_commit",
    "file_sha256",
    "PACKAGES",
]

PACKAGES: tuple[str, ...] = ("pin", "numpy", "scipy", "osqp", "numba", "h5py")
"""The distributions whose versions a log records (besides Python and kangaroo-pin)."""
_SOURCE_DIR = Path(__file__).resolve().parents[2]
_XYZ = ["x", "y", "z"]


def git_commit(directory: Path = _SOURCE_DIR) -> dict[str, Any]:
    """``{"commit": sha, "dirty": bool}`` of the git checkout holding ``directory`` (the package's source), or
    ``{"commit": "", "dirty": None}`` when it is not one (an installed wheel) or git is missing. ``dirty``: tracked
    files differ from the commit."""
    try:
        sha = subprocess.run(
            ["git", "-C", str(directory), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=10, check=True
        ).stdout.strip()
        status = subprocess.run(
            ["git", "-C", str(directory), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout
    except (OSError, subprocess.SubprocessError):
        return {"commit": "", "dirty": None}
    return {"commit": sha, "dirty": bool(status.strip())}


def file_sha256(path: str | Path) -> str:
    """The SHA-256 of a file's bytes (hex), or "" if it cannot be read."""
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return ""


def _model(robot: KangarooModel | None) -> dict[str, Any]:
    if robot is None:
        return {}
    return {"urdf_path": str(robot.urdf_path), "urdf_sha256": file_sha256(robot.urdf_path), "root": robot.root}


def _database(db: GaitDatabase | None) -> dict[str, Any]:
    """The gait database the controller played: its file (absolute path, "" for one built in memory), the SHA-256 of
    that file's bytes, and whether it is the shipped one."""
    if db is None:
        return {}
    return {
        "path": db.source_path,
        "sha256": db.file_sha256,
        "shipped": bool(db.file_sha256) and db.file_sha256 == file_sha256(default_database_path()),
    }


def _versions() -> dict[str, str]:
    out = {"python": platform.python_version(), "kangaroo_pin": __version__}
    for name in PACKAGES:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = ""
    return out


def run_provenance(exp: Experiment) -> dict[str, Any]:
    """The run's provenance: versions, git commit (and whether the tree had changes), the controller's and the
    plant's URDF (path and SHA-256), the gait database (path, SHA-256, shipped or not), the terrain's definition, the
    control period [s], the contact candidates."""
    git = git_commit()
    backend = exp.backend
    plant: KangarooModel | None = getattr(backend, "robot", None)
    return {
        "software_version": __version__,
        "git_commit": git["commit"],
        "git_dirty": git["dirty"],
        "versions": _versions(),
        "controller_model": _model(exp.controller.robot),
        "plant_model": _model(plant),
        "urdf_sha256": file_sha256(exp.controller.robot.urdf_path),
        "database": _database(getattr(exp.controller, "database", None)),
        "terrain": terrain_definition(getattr(backend, "terrain", None)),
        "control_period_s": backend.control_period_s,
        "contact_names": list(backend.contact_names),
        "joint_names": plant.joint_names if plant is not None else [],
    }


def _configuration_columns(robot: KangarooModel) -> tuple[list[str], list[str], list[str], list[str]]:
    """(q's column names, their units, v's column names, their units) of a sagittal-root model (revolute joints);
    the names carry the units (``x_m``, ``pitch_rad``, ``hip_left_rad_per_s``)."""
    joints = robot.joint_names
    q_units = ["m", "m", "rad"] + ["rad"] * len(joints)
    v_units = ["m/s", "m/s", "rad/s"] + ["rad/s"] * len(joints)
    coords = ["x", "z", "pitch", *joints]
    suffix = {"m": "_m", "rad": "_rad", "m/s": "_m_per_s", "rad/s": "_rad_per_s"}
    q_cols = [c + suffix[u] for c, u in zip(coords, q_units)]
    v_cols = [c + suffix[u] for c, u in zip(coords, v_units)]
    return q_cols, q_units, v_cols, v_units


def field_descriptions(exp: Experiment | None) -> dict[str, dict[str, dict[str, Any]]]:
    """Per channel, per field, the ``describe`` arguments (columns, units, descriptions) of the runner's channels;
    the model-shaped ones (q, v, contacts) only with ``exp`` and a sagittal-root plant."""
    out: dict[str, dict[str, dict[str, Any]]] = {
        SENSORS_CHANNEL: {k: dict(v) for k, v in SENSOR_FIELD_INFO.items()},
        "command": {
            "volts": {"unit": "V", "columns": [*ACTUATED_JOINTS]},
            "stance": {"description": "the controller's phase is stance"},
        },
        "estimate": {"health": {"description": "the estimate's health: 0 ok, 1 degraded, 2 lost"}},
        "truth": {"com_m": {"columns": _XYZ}},
    }
    if exp is None:
        return out
    names = list(exp.backend.contact_names)
    out["truth"]["contact_active"] = {"columns": names}
    out["truth"]["contact_points_m"] = {"columns": [names, _XYZ], "description": "world frame"}
    plant: KangarooModel | None = getattr(exp.backend, "robot", None)
    if plant is not None and plant.root == "sagittal":
        q_cols, q_units, v_cols, v_units = _configuration_columns(plant)
        out["truth"]["q"] = {"unit": "m, rad", "columns": q_cols, "column_units": q_units}
        out["truth"]["v"] = {"unit": "m/s, rad/s", "columns": v_cols, "column_units": v_units}
    return out
