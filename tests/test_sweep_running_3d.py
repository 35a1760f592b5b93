"""benchmarks/running_3d.py: the 3-D cases through the sweep executor, each run's heading against the commanded,
a reduced run that does not claim the completion target, the paths figure beside the result."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from benchmark_module import load_benchmark  # tests/ is on sys.path (rootdir conftest)

ROOT = Path(__file__).resolve().parent.parent


def _running_3d():
    return load_benchmark("running_3d")


def test_a_reduced_3d_run_reports_each_case_and_claims_no_target(tmp_path: Path) -> None:
    r3 = _running_3d()
    out = tmp_path / "r3.json"
    args = [
        "--max-seeds",
        "1",
        "--max-strides",
        "2",
        "--workers",
        "0",
        "--store",
        str(tmp_path / "s"),
        "--out",
        str(out),
    ]
    result = r3.main(["--cases", "straight|figure-eight 20 deg/s", *args, "--no-progress"])
    assert result["reduced"] and [t["case"] for t in result["table"]] == ["straight", "figure-eight 20 deg/s"]
    for t in result["table"]:
        assert t["runs_completed"] == 1 and not t["meets"]["completion"]  # 1 of the 20 planned seeds
    eight = next(r for r in result["runs"] if r["case"].startswith("figure"))
    assert len(eight["path_xy_m"]) >= 3 and eight["heading_change_error"] is None  # too short a turn to judge
    assert json.loads(out.read_text())["table"] == result["table"]
    assert (tmp_path / "running_3d_paths.png").stat().st_size > 10_000
    with pytest.raises(SystemExit):
        r3.main(["--cases", "spiral", *args])


def test_the_heading_target_is_judged_on_the_commanded_change() -> None:
    r3 = _running_3d()
    rec = {"status": "ok", "params": {"seed": 10000}, "result": {k: 0.0 for k in r3.RUN_FIGURES_3D}}
    rec["result"].update(completed=True, failure_cause=None, path_xy_m=[[0.0, 0.0]], strides_completed=100)
    rec["result"].update(heading_change_deg=396.0, heading_change_commanded_deg=360.0, roll_rms_deg=2.0)
    row = r3.run_row("circle 10 deg/s", rec)
    assert row["heading_change_error"] == pytest.approx(0.1)
    table = r3.case_row("circle 10 deg/s", [row] * 20, 100)
    assert table["meets"] == {"completion": True, "roll_rms": True, "heading": True}
    late = dict(row, heading_change_error=0.11, roll_rms_deg=3.1)
    assert r3.case_row("circle 10 deg/s", [late] * 20, 100)["meets"] == {
        "completion": True, "roll_rms": False, "heading": False,
    }  # fmt: skip


def test_the_disturbed_3d_cases_run_with_their_own_result_file(tmp_path: Path) -> None:
    r3 = _running_3d()
    out = tmp_path / "d.json"
    common = ["--max-seeds", "1", "--max-strides", "2", "--workers", "0", "--store", str(tmp_path / "s"), "--out"]
    result = r3.main(["--disturbed", "--cases", "straight, pushes 0.5 N s", *common, str(out), "--no-progress"])
    (row,) = result["table"]
    assert row["case"] == "straight, pushes 0.5 N s" and row["seeds_planned"] == 20 and row["runs_completed"] == 1
    assert (tmp_path / "running_3d_disturbed_paths.png").is_file()
    with pytest.raises(SystemExit):  # the headline's cases are not among the disturbed ones
        r3.main(["--disturbed", "--cases", "straight", *common, str(out)])
