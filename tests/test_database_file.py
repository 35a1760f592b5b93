"""The gait database file: the checksum covers meta.json, every malformed file is a DatabaseError, the format version
is strict, the arrays fit the grid, and `kangaroo database build` never replaces the shipped file unasked."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from kangaroo_pin.cli import main
from kangaroo_pin.control.database import (
    FORMAT_VERSION,
    default_database_path,
    load_database,
    load_default_database,
    save_database,
)
from kangaroo_pin.errors import DatabaseError


@pytest.fixture(scope="module")
def shipped(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A copy of the shipped database file."""
    path = tmp_path_factory.mktemp("db") / "db.npz"
    path.write_bytes(default_database_path().read_bytes())
    return path


def _rewrite_meta(src: Path, dst: Path, change: Callable[[dict], object]) -> Path:
    """``src`` with meta.json replaced by ``change(meta)`` (or meta changed in place when it returns None)."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "meta.json":
                meta = json.loads(data)
                new = change(meta)
                data = json.dumps(meta if new is None else new).encode()
            zout.writestr(item, data)
    return dst


def test_the_checksum_covers_the_grid_and_the_settings(tmp_path: Path, shipped: Path) -> None:
    def shift(m: dict) -> None:
        m["grid"]["speed_m_per_s"] = [v + 0.5 for v in m["grid"]["speed_m_per_s"]]

    shifted = _rewrite_meta(shipped, tmp_path / "shifted.npz", shift)
    with pytest.raises(DatabaseError, match="checksum mismatch"):
        load_database(shifted)  # at bedc92d it loaded, and lookup(2.0 m/s) served the 1.5 m/s entry
    edited = _rewrite_meta(shipped, tmp_path / "edited.npz", lambda m: m["settings"].update(tail_start_rad=0.5))
    with pytest.raises(DatabaseError, match="checksum mismatch"):
        load_database(edited)
    assert load_database(shipped).grid.speed_m_per_s[0] == pytest.approx(1.0)


@pytest.mark.parametrize(
    ("change", "match"),
    [
        (lambda m: m.__delitem__("causes"), "causes"),
        (lambda m: m.__delitem__("grid"), "grid"),
        (lambda m: m.__delitem__("robot_params"), "robot_params"),
        (lambda m: [m], "must be a JSON object"),
        (lambda m: m.update(format_version=None), "format_version None is not valid"),
        (lambda m: m.update(format_version=str(FORMAT_VERSION)), "is not valid"),
        (lambda m: m.update(format_version=FORMAT_VERSION - 0.1), "is not valid"),
        (lambda m: m.update(format_version=True), "is not valid"),
        (lambda m: m.update(format_version=1), "format version 1 is not read any more"),
        (lambda m: m["grid"].update(speed_m_per_s="fast"), "checksum mismatch|not valid"),
    ],
)
def test_malformed_metadata_is_a_database_error(tmp_path: Path, shipped: Path, change, match: str) -> None:
    bad = _rewrite_meta(shipped, tmp_path / "bad.npz", change)
    with pytest.raises(DatabaseError, match=match):
        load_database(bad)


def test_a_flipped_byte_near_the_start_is_a_database_error(tmp_path: Path, shipped: Path) -> None:
    raw = bytearray(shipped.read_bytes())
    raw[64] ^= 0xFF  # inside meta.json's compressed bytes (zlib.error at bedc92d)
    path = tmp_path / "flipped.npz"
    path.write_bytes(bytes(raw))
    with pytest.raises(DatabaseError, match=str(path)):
        load_database(path)


def test_arrays_that_do_not_fit_the_grid_are_refused_at_load(tmp_path: Path) -> None:
    db = load_default_database()
    arrays = dict(db.arrays)
    arrays["stance_time_s"] = arrays["stance_time_s"][:, :, :-1]  # one beta short, checksum consistent
    path = save_database(dataclasses.replace(db, arrays=arrays), tmp_path / "short.npz")
    with pytest.raises(DatabaseError, match="stance_time_s has shape .* but the grid needs"):
        load_database(path)


def test_kangaroo_run_with_a_damaged_database_exits_2_with_the_message(tmp_path: Path, shipped: Path, capsys) -> None:
    raw = bytearray(shipped.read_bytes())
    raw[64] ^= 0xFF
    bad = tmp_path / "bad.npz"
    bad.write_bytes(bytes(raw))
    assert main(["run", "--strides", "1", "--database", str(bad), "--out", str(tmp_path / "r"), "--no-plots"]) == 2
    err = capsys.readouterr().err
    assert "bad.npz" in err and "corrupted" in err and "Traceback" not in err
    assert not (tmp_path / "r" / "log.h5").exists()


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_database_build_without_out_never_replaces_the_shipped_file(tmp_path: Path, monkeypatch, capsys) -> None:
    before = _sha(default_database_path())
    monkeypatch.chdir(tmp_path)
    one = ["--speeds", "1.5", "1.5", "0.1", "--alphas", "44", "44", "2", "--betas", "58", "58", "2", "--workers", "1"]
    assert main(["database", "build", *one]) == 0
    assert _sha(default_database_path()) == before
    built = load_database(tmp_path / "gait_database.npz")
    assert built.grid.shape == (1, 1, 1) and built.status_counts()["ok"] == 1
    assert main(["database", "build", *one]) == 2  # exists: refused
    assert "exists already" in capsys.readouterr().err
    assert main(["database", "build", *one, "--out", str(default_database_path())]) == 2  # the shipped one, unasked
    assert "the shipped database" in capsys.readouterr().err and _sha(default_database_path()) == before
    assert not [p for p in os.listdir(tmp_path) if p.endswith(".tmp")]


def test_database_build_into_an_unwritable_folder_fails_before_the_build(tmp_path: Path, capsys) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("")
    args = ["database", "build", "--speeds", "1.5", "1.5", "0.1", "--alphas", "44", "44", "2", "--betas", "58", "58"]
    assert main([*args, "2", "--out", str(blocker / "db.npz")]) == 2
    err = capsys.readouterr().err
    assert "cannot write the database" in err and "conditions" not in err  # no progress bar: the build never started


def test_save_database_error_is_a_database_error(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(DatabaseError, match="cannot write the database"):
        save_database(load_default_database(), blocker / "db.npz")
    assert np.isfinite(load_default_database().arrays["stance_time_s"]).any()


def test_run_experiment_takes_a_urdf_and_a_database_file(tmp_path: Path) -> None:
    from kangaroo_pin.experiment import ExperimentConfig, run_experiment
    from kangaroo_pin.model import default_urdf_path

    urdf = tmp_path / "robot.urdf"
    urdf.write_text(default_urdf_path().read_text())
    db = tmp_path / "db.npz"
    db.write_bytes(default_database_path().read_bytes())
    result = run_experiment(ExperimentConfig(strides=1), None, progress=False, urdf=urdf, database=db)
    assert result.strides_completed == 1
    with pytest.raises(DatabaseError, match="no such database file"):
        run_experiment(ExperimentConfig(strides=1), None, progress=False, database=tmp_path / "missing.npz")
