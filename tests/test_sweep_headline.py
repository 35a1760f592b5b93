"""benchmarks/headline.py runs through the sweep executor: every run one stored item, resumable, the table built
from the records."""

from __future__ import annotations

import json
from pathlib import Path

from benchmark_module import load_benchmark  # tests/ is on sys.path (rootdir conftest)

from kangaroo_pin.sweep import load_results, params_key

ROOT = Path(__file__).resolve().parent.parent


def _headline():
    return load_benchmark("headline")


def test_the_headline_is_a_resumable_sweep(tmp_path: Path) -> None:
    headline = _headline()
    store, out = tmp_path / "store", tmp_path / "headline.json"
    args = ["--seeds", "1", "--strides", "1", "--workers", "0", "--store", str(store), "--out", str(out)]
    first = headline.main([*args, "--no-progress"])
    assert first["sweep"]["ran_now"] == len(headline.CASES) and first["sweep"]["ok"] == len(headline.CASES)
    stored = load_results(store)
    assert len(stored) == len(headline.CASES)
    nominal = {"controller.mode": "closed-loop", "seed": 10000, "strides": 1}  # headline seeds: 10000 up
    assert stored[params_key(nominal, "run")]["result"]["strides_completed"] == 1
    assert [t["case"] for t in first["table"]] == list(headline.CASES)
    assert all(t["seeds"] == 1 and t["strides_requested"] == 1 for t in first["table"])
    again = headline.main([*args, "--no-progress"])  # resumed: nothing runs again, the same table
    assert again["sweep"]["skipped_cached"] == len(headline.CASES) and again["sweep"]["ran_now"] == 0
    assert again["table"] == first["table"] and again["runs"] == first["runs"]
    assert json.loads(out.read_text())["table"] == first["table"]
