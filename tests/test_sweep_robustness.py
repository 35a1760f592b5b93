"""benchmarks/robustness.py: a part of the case set measured now merges with an earlier result, each part saying
which code measured it, the table in the case set's order."""

from __future__ import annotations

import json
from pathlib import Path

from benchmark_module import load_benchmark  # tests/ is on sys.path (rootdir conftest)

ROOT = Path(__file__).resolve().parent.parent


def _robustness():
    return load_benchmark("robustness")


def test_a_part_measured_now_merges_with_the_earlier_cases(tmp_path: Path) -> None:
    rob = _robustness()
    store = tmp_path / "store"
    common = ["--max-seeds", "1", "--max-strides", "1", "--workers", "0", "--store", str(store), "--no-progress"]
    first_out, merged_out = tmp_path / "first.json", tmp_path / "merged.json"
    first = rob.main(["--cases", "sensor faults", *common, "--out", str(first_out)])
    assert [t["case"] for t in first["table"]] == ["sensor faults"] and "nominal" in first["cases_not_run"]
    merged = rob.main(["--cases", "nominal", *common, "--out", str(merged_out), "--merge-with", str(first_out)])
    assert [t["case"] for t in merged["table"]] == ["nominal", "sensor faults"]  # the case set's order
    assert merged["table"][1] == first["table"][0]  # the earlier case's row as it was measured
    assert sorted(r["case"] for r in merged["runs"]) == ["nominal", "sensor faults"]
    assert [p["cases"] for p in merged["parts"]] == [["sensor faults"], ["nominal"]]
    assert all(p["measured_at"]["code_hash"] for p in merged["parts"])
    assert "nominal" not in merged["cases_not_run"] and "sensor faults" not in merged["cases_not_run"]
    assert json.loads(merged_out.read_text())["table"] == merged["table"]
    again = rob.main(["--cases", "nominal", *common, "--out", str(merged_out), "--merge-with", str(merged_out)])
    assert [p["cases"] for p in again["parts"]] == [["sensor faults"], ["nominal"]]  # re-merging keeps one part each
