"""What a sweep's records say and how they are reused: code identity and config hash in every record, stale records
reported and run again (or kept with reuse_stale), per-item run logs, the grid's parameter parsing, the table, the
export to CSV and Parquet."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from kangaroo_pin import __version__
from kangaroo_pin.cli import main
from kangaroo_pin.commands.sweep import parse_param
from kangaroo_pin.runlog import read_run_log
from kangaroo_pin.sweep import (
    RESULTS_FILE,
    SweepError,
    check_task,
    code_identity,
    config_hash,
    export_rows,
    get_task,
    grid,
    load_results,
    params_key,
    provenance,
    register_task,
    run_sweep,
    stale_reason,
    summarize,
)
from kangaroo_pin.sweep.provenance import code_hash, git_commit, source_files, tree_hash

ROOT = Path(__file__).resolve().parent.parent


def _rewrite(store: Path, change) -> None:
    """Apply ``change(record)`` to every stored record (as if older code had written them)."""
    lines = [json.loads(x) for x in (store / RESULTS_FILE).read_text().splitlines() if x.strip()]
    for rec in lines:
        change(rec)
    (store / RESULTS_FILE).write_text("".join(json.dumps(x) + "\n" for x in lines))


def test_every_record_says_which_code_and_config_produced_it(tmp_path: Path) -> None:
    [rec] = run_sweep(check_task, [{"x": 2}], store=tmp_path, workers=0, progress=False)
    ident = code_identity()
    assert rec["software_version"] == __version__ and ident["software_version"] == __version__
    assert rec["code_hash"] == code_hash() and len(rec["code_hash"]) == 16
    assert rec["git_commit"] == git_commit()
    assert rec["git_commit"] is None or len(rec["git_commit"].removesuffix("-dirty")) == 40
    # the config hash covers the defaults the item ran with: given or not, one hash
    assert rec["config_hash"] == config_hash(check_task, {"x": 2.0, "fail": False}) != config_hash(check_task, {"x": 3})
    assert load_results(tmp_path)[rec["key"]]["config_hash"] == rec["config_hash"]


def test_the_code_hash_follows_the_source_not_the_docs(tmp_path: Path) -> None:
    pkg, linked = tmp_path / "pkg", tmp_path / "linked"
    (pkg / "__pycache__").mkdir(parents=True)
    linked.mkdir()
    (pkg / "a.py").write_text("x = 1\n")
    (pkg / "notes.md").write_text("docs")
    (pkg / "__pycache__" / "a.cpython-311.pyc").write_bytes(b"\0")
    (linked / "b.py").write_text("y = 2\n")
    (pkg / "control").symlink_to(linked)  # as kangaroo_pin/control -> ../control
    before = tree_hash(pkg)
    assert [p.relative_to(pkg).as_posix() for p in source_files(pkg)] == ["a.py", "control/b.py"]
    (pkg / "notes.md").write_text("other docs")
    (pkg / "__pycache__" / "a.cpython-311.pyc").write_bytes(b"\1")
    assert tree_hash(pkg) == before
    (linked / "b.py").write_text("y = 3\n")
    assert tree_hash(pkg) != before
    installed = [p.relative_to(provenance._PACKAGE_DIR).parts[0] for p in source_files(provenance._PACKAGE_DIR)]
    assert {"control", "estimation", "urdf", "sweep"} <= set(installed)


def test_a_config_task_hashes_its_whole_resolved_config() -> None:
    run = get_task("run").func
    same = config_hash(run, {"strides": 3, "controller.qp.w_tail": 0.1})  # 0.1 is the default
    assert same == config_hash(run, {"strides": 3.0})
    assert same != config_hash(run, {"strides": 3, "controller.qp.w_tail": 0.2})
    with pytest.raises(SweepError, match="task 'run'.*body_mass_scale"):
        config_hash(run, {"plant.body_mass_scale": 7.0})  # the config refuses it before anything runs


def test_stale_records_are_reported_and_run_again_unless_reused(tmp_path: Path, capsys) -> None:
    base = ["sweep", "check", "--param", "x=1,2", "--store", str(tmp_path), "--workers", "0", "--no-progress"]
    assert main([*base, "--json"]) == 0
    first = json.loads(capsys.readouterr().out)["results"]
    _rewrite(tmp_path, lambda r: r.update(code_hash="0" * 16, git_commit="abc"))  # other code
    assert main([*base, "--json", "--reuse-stale"]) == 0
    out = capsys.readouterr()
    kept = json.loads(out.out)
    assert [r["cached"] for r in kept["results"]] == [True, True]
    assert all(
        r["stale"].startswith("run by kangaroo-pin 0.1.0 (code 0000000000000000, commit abc)") for r in kept["results"]
    )
    assert kept["summary"]["n_stale_reused"] == 2 and "kept (--reuse-stale)" in out.err
    assert main([*base, "--json"]) == 0
    out = capsys.readouterr()
    again = json.loads(out.out)
    assert [r["cached"] for r in again["results"]] == [False, False]
    assert again["summary"]["n_stale_rerun"] == 2 and "stale: 2 stored item(s) run by kangaroo-pin" in out.err
    assert "run again (--reuse-stale keeps such records)" in out.err
    assert [r["key"] for r in again["results"]] == [r["key"] for r in first]
    assert all(not stale_reason(r, code_identity()) for r in load_results(tmp_path).values())  # replaced


def test_records_without_a_code_hash_or_of_another_config_are_stale(tmp_path: Path) -> None:
    run_sweep(check_task, grid(x=[1, 2]), store=tmp_path, workers=0, progress=False)
    _rewrite(tmp_path, lambda r: r.pop("code_hash") if r["params"]["x"] == 1 else r.update(config_hash="f" * 16))
    recs = run_sweep(check_task, grid(x=[1, 2]), store=tmp_path, workers=0, progress=False)
    assert "before records had a code hash" in recs[0]["replaced_stale"]
    assert recs[1]["replaced_stale"].startswith("config hash ffffffffffffffff, not ")
    s = summarize(recs)
    assert (s["stale_rerun"], s["ran_now"], len(s["stale_reasons"])) == (2, 2, 2)


def _run_with_log(log_dir: str = "", x: float = 0.0) -> dict:
    (Path(log_dir) / "note.txt").parent.mkdir(parents=True, exist_ok=True)
    (Path(log_dir) / "note.txt").write_text(f"x={x}")
    return {"x": x}


def test_per_item_run_logs(tmp_path: Path) -> None:
    recs = run_sweep(_run_with_log, grid(x=[1, 2]), store=tmp_path, workers=0, progress=False, logs=True)
    for r in recs:
        assert r["log"] == f"logs/{r['key']}" and "log_dir" not in r["params"]
        assert (tmp_path / r["log"] / "note.txt").read_text() == f"x={r['params']['x']}"
    assert recs[0]["key"] == params_key({"x": 1}, recs[0]["task"])  # the log's place is not part of the key
    with pytest.raises(SweepError, match="writes no run log; tasks that do: run"):
        run_sweep(check_task, [{"x": 1}], store=tmp_path / "c", workers=0, progress=False, logs=True)


def test_the_run_task_writes_each_items_log(tmp_path: Path, capsys) -> None:
    args = ["sweep", "run", "--param", "strides=1", "--param", "controller.alpha_deg=44", "--logs", "--seeds", "1"]
    assert main([*args, "--store", str(tmp_path), "--workers", "0", "--no-progress", "--json"]) == 0
    [res] = json.loads(capsys.readouterr().out)["results"]
    assert res["params"]["controller.alpha_rad"] == pytest.approx(math.radians(44.0), abs=1e-15)
    log = read_run_log(tmp_path / res["log"])
    assert log.summary["strides_completed"] == 1 == res["result"]["strides_completed"]
    assert log.config["controller"]["alpha_rad"] == pytest.approx(math.radians(44.0), abs=1e-15)


def test_parameter_values_ranges_aliases_and_randomize(tmp_path: Path, capsys) -> None:
    assert parse_param("strides=10:30:3") == ("strides", [10, 20, 30])  # integers when ends and step are
    assert parse_param("x=0:1:3") == ("x", [0.0, 0.5, 1.0])
    assert parse_param("x=0.05:0.2:4")[1] == pytest.approx([0.05, 0.1, 0.15, 0.2], abs=1e-15)
    assert parse_param("mode=open-loop,closed-loop") == ("mode", ["open-loop", "closed-loop"])
    assert parse_param("x=5:5:1") == ("x", [5])
    with pytest.raises(SweepError, match="NUM must be >= 1"):
        parse_param("x=0:1:0")
    with pytest.raises(SweepError, match="two numbers and a count"):
        parse_param("x=a:1:3")
    base = ["--store", str(tmp_path), "--workers", "0", "--no-progress"]
    # the same item, however spelled: a short unique name, degrees for a _rad field, an int for a float
    outs = []
    for spelling in (
        ["--param", "speed_m_per_s=1.5", "--param", "controller.alpha_deg=44"],
        ["--param", "controller.speed_m_per_s=1.5", "--param", f"controller.alpha_rad={math.radians(44.0)!r}"],
        ["--param", "speed_m_per_s=1.50", "--param", "alpha_deg=44.0"],
    ):
        assert main(["sweep", "run", "--param", "strides=1", *spelling, *base, "--json"]) == 0
        outs.append(json.loads(capsys.readouterr().out)["results"])
    assert [o[0]["cached"] for o in outs] == [False, True, True] and len({o[0]["key"] for o in outs}) == 1
    assert main(["sweep", "run", "--param", "strides=1", "--randomize", "--seeds", "2", *base, "--json"]) == 0
    res = json.loads(capsys.readouterr().out)["results"]
    assert [(r["params"]["randomize"], r["params"]["seed"]) for r in res] == [(True, 0), (True, 1)]
    assert all(r["status"] == "ok" for r in res), res
    assert main(["sweep", "check", "--randomize", *base]) == 2
    assert "no randomized variant" in capsys.readouterr().err
    assert main(["sweep", "run", "--param", "controller.nope_deg=3", *base]) == 2
    assert "nor a field controller.nope_rad to give in degrees" in capsys.readouterr().err


def test_export_to_csv_and_parquet(tmp_path: Path, capsys) -> None:
    store = tmp_path / "s"
    params = [{"x": 1}, {"x": 2}, {"x": 3, "fail": True}]
    run_sweep(check_task, params, store=store, workers=0, progress=False)
    _rewrite(store, lambda r: r.update(code_hash="1" * 16) if r["params"]["x"] == 2 else None)
    assert main(["sweep", "export", str(store), "--csv", "--parquet", str(tmp_path / "t.parquet"), "--json"]) == 0
    written = json.loads(capsys.readouterr().out)["written"]
    assert [(w["format"], w["n_rows"]) for w in written] == [("csv", 3), ("parquet", 3)]
    assert written[0]["file_path"] == str(store / "results.csv")
    with (store / "results.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    assert [r["params.x"] for r in rows] == ["1", "2", "3"]
    assert [r["result.x_squared"] for r in rows] == ["1.0", "4.0", ""]
    assert [r["status"] for r in rows] == ["ok", "ok", "failed"] and "asked to fail" in rows[2]["error"]
    assert [bool(r["stale"]) for r in rows] == [False, True, False]
    assert {r["code_hash"] for r in rows} == {code_hash(), "1" * 16}
    table = pq.read_table(tmp_path / "t.parquet").to_pylist()
    assert [t["result.x_squared"] for t in table] == [1.0, 4.0, None]
    assert [t["params.fail"] for t in table] == [None, None, True]
    columns, _ = export_rows(store)
    assert columns[:5] == ["key", "task", "status", "error", "stale"]
    assert main(["sweep", "export", str(tmp_path / "empty"), "--csv"]) == 2
    assert "holds no records" in capsys.readouterr().err
    assert main(["sweep", "export", str(store)]) == 2
    assert "--csv [FILE] and/or --parquet [FILE]" in capsys.readouterr().err


def test_export_flattens_nested_results_and_writes_mixed_columns_as_text(tmp_path: Path) -> None:
    run_sweep(_nested, grid(x=[1, 2]), store=tmp_path, workers=0, progress=False)
    columns, rows = export_rows(tmp_path)
    assert "result.group.a" in columns and rows[0]["result.series"] == "[1, 2]"
    assert [r["result.mixed"] for r in rows] == [1, "one"]
    from kangaroo_pin.sweep import export_store

    export_store(tmp_path, tmp_path / "n.parquet", "parquet")
    assert [t["result.mixed"] for t in pq.read_table(tmp_path / "n.parquet").to_pylist()] == ["1", '"one"']
    with pytest.raises(SweepError, match="unknown export format 'xls'; valid: csv, parquet"):
        export_store(tmp_path, tmp_path / "n.xls", "xls")


def _nested(x: int) -> dict:
    return {"group": {"a": x, "b": {"c": -x}}, "series": [1, 2], "mixed": 1 if x == 1 else "one"}


def test_the_table_shows_what_varies_once(tmp_path: Path, capsys) -> None:
    args = ["sweep", "run", "--param", "strides=1", "--seeds", "2", "--store", str(tmp_path), "--workers", "0"]
    assert main([*args, "--no-progress"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == "fixed: controller.mode=closed-loop, strides=1"
    header = out[1].split()
    assert header[:2] == ["seed", "status"] and len(header) == len(set(header))
    assert "controller" not in header


def test_export_is_a_verb_not_a_task_name() -> None:
    with pytest.raises(SweepError, match="'export' is a verb of kangaroo sweep"):
        register_task("export", check_task)
