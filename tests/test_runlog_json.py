"""One JSON convention across the commands: a ``schema`` key first, ``null`` for no failure, the run's per-stride
rows in ``run --json``, and nothing but the JSON on stdout."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from kangaroo_pin.cli import main
from kangaroo_pin.runlog import read_run_log


def _json(capsys: pytest.CaptureFixture[str], argv: list[str], status: int = 0) -> dict:
    assert main(argv) == status
    text = capsys.readouterr().out
    return json.loads(text)  # the whole of stdout is one JSON object


def test_every_json_output_starts_with_its_schema(capsys: pytest.CaptureFixture[str]) -> None:
    for argv, schema in (
        (["rslip", "stride", "--json"], "kangaroo.rslip.stride/2"),
        (["rslip", "fixed-points", "--beta", "58", "--json"], "kangaroo.rslip.fixed_points/2"),
        (["model", "show", "--json"], "kangaroo.model.show/2"),
        (["sim", "drop", "--duration", "0.05", "--json"], "kangaroo.sim.drop/2"),
    ):
        out = _json(capsys, argv)
        assert next(iter(out)) == "schema" and out["schema"] == schema


def test_no_failure_is_null_in_rslip_as_in_run(capsys: pytest.CaptureFixture[str]) -> None:
    assert _json(capsys, ["rslip", "stride", "--json"])["failure_cause"] is None
    failed = _json(capsys, ["rslip", "stride", "--speed", "0.5", "--alpha", "80", "--json"], status=1)
    assert failed["failure_cause"] == "motion_reversed"


def test_run_json_carries_the_per_stride_rows(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = _json(capsys, ["run", "--strides", "1", "--seed", "2", "--out", str(tmp_path / "r"), "--no-plots", "--json"])
    assert out["schema"] == "kangaroo.run/2" and out["failure_cause"] is None
    logged = read_run_log(tmp_path / "r", channels=False).summary
    assert logged is not None and out["per_stride"] == logged["per_stride"]
    assert len(out["per_stride"]) == out["strides_completed"] == 1
    assert set(out["per_stride"][0]) >= {"index", "touchdown_s", "stance_time_s", "forward_speed_m_per_s"}
