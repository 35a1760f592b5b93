"""``--database``: a run records the gait database it played (path and SHA-256) in its provenance, and ``kangaroo
run --from-log`` plays the same file again, or says that it is gone or has changed."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from kangaroo_pin.cli import main
from kangaroo_pin.control.database import default_database_path, load_default_database, save_database
from kangaroo_pin.errors import ConfigError
from kangaroo_pin.experiment.provenance import file_sha256
from kangaroo_pin.experiment.rebuild import logged_database
from kangaroo_pin.runlog import read_run_log


def _own_database(path: Path, version: str) -> Path:
    """The shipped database's entries in a file of other bytes (another software_version in its metadata)."""
    db = dataclasses.replace(load_default_database(), software_version=version)
    return save_database(db, path)


def _run_json(capsys: pytest.CaptureFixture[str], argv: list[str], status: int = 0) -> dict:
    assert main(argv) == status
    return json.loads(capsys.readouterr().out)


def test_a_run_records_its_database_and_the_rerun_plays_it(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    db = _own_database(tmp_path / "db" / "own.npz", "own-1")
    assert file_sha256(db) != file_sha256(default_database_path())
    a, b = tmp_path / "a", tmp_path / "b"
    first = _run_json(capsys, ["run", "--strides", "1", "--database", str(db), "--out", str(a), "--no-plots", "--json"])
    recorded = read_run_log(a, channels=False).provenance["database"]
    assert recorded == {"path": str(db.resolve()), "sha256": file_sha256(db), "shipped": False}
    assert logged_database(read_run_log(a, channels=False)) == db.resolve()
    again = _run_json(capsys, ["run", "--from-log", str(a), "--out", str(b), "--no-plots", "--json"])
    assert again["reproduces_log"] is True and again["differences"] == {}
    assert again["pitch_rms_deg"] == first["pitch_rms_deg"]
    assert read_run_log(b, channels=False).provenance["database"] == recorded  # the rerun played the same file

    _own_database(db, "own-2")  # the same path, other bytes: the rerun would not be the run
    assert main(["run", "--from-log", str(a), "--out", str(tmp_path / "c"), "--no-plots"]) == 2
    err = capsys.readouterr().err
    assert "has changed since the run" in err and str(db.resolve()) in err and "--database" in err
    db.unlink()
    assert main(["run", "--from-log", str(a), "--out", str(tmp_path / "d"), "--no-plots"]) == 2
    assert "is gone" in capsys.readouterr().err
    assert not (tmp_path / "c").exists() and not (tmp_path / "d").exists()  # refused before anything was written


class _Log:
    def __init__(self, database: dict | None) -> None:
        self.path = Path("runs/x/log.h5")
        self.provenance = {} if database is None else {"database": database}


def test_the_shipped_database_and_older_logs_need_no_file(tmp_path: Path) -> None:
    shipped = default_database_path()
    assert logged_database(_Log({"path": "/elsewhere/default_database.npz", "sha256": file_sha256(shipped)})) is None
    assert logged_database(_Log(None)) is None  # a log from before the record: the shipped database
    with pytest.raises(ConfigError, match="built in memory"):
        logged_database(_Log({"path": "", "sha256": "", "shipped": False}))
