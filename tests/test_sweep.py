"""The sweep executor: local processes and a Dask LocalCluster, results stored as they arrive, resume, failures."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from kangaroo_pin.sweep import (
    RESULTS_FILE,
    SweepError,
    check_task,
    get_task,
    grid,
    load_results,
    params_key,
    run_sweep,
    summarize,
)


def _lines(store: Path) -> list[dict]:
    return [json.loads(x) for x in (store / RESULTS_FILE).read_text().splitlines() if x.strip()]


def test_params_key_is_stable() -> None:
    assert params_key({"a": 1, "b": 2.5}, "t") == params_key({"b": 2.5, "a": 1}, "t")
    assert params_key({"a": 1}, "t") != params_key({"a": 2}, "t")
    assert params_key({"a": 1}, "t") != params_key({"a": 1}, "u")
    assert len(params_key({}, "t")) == 16


def test_local_processes_store_results_and_failures(tmp_path: Path) -> None:
    params = grid(x=[0, 1, 2, 3], fail=[False]) + [{"x": 9, "fail": True}]
    recs = run_sweep(check_task, params, store=tmp_path, workers=2, progress=False)
    assert [r["status"] for r in recs] == ["ok"] * 4 + ["failed"]
    assert [r["result"]["x_squared"] for r in recs[:4]] == [0.0, 1.0, 4.0, 9.0]
    assert recs[4]["error"] == "ValueError: asked to fail (x=9)" and "Traceback" in recs[4]["traceback"]
    assert all(not r["cached"] for r in recs)
    stored = _lines(tmp_path)
    assert len(stored) == 5 and {s["key"] for s in stored} == {r["key"] for r in recs}
    assert {s["task"] for s in stored} == {"check"}
    s = summarize(recs)
    assert (s["items"], s["ok"], s["failed"], s["ran_now"]) == (5, 4, 1, 5)


def test_restart_skips_done_items_and_can_retry_failed(tmp_path: Path) -> None:
    first = run_sweep(check_task, grid(x=[1, 2]), store=tmp_path, workers=0, progress=False)
    full = grid(x=[1, 2, 3, 4])
    recs = run_sweep(check_task, full, store=tmp_path, workers=0, progress=False)
    assert [r["cached"] for r in recs] == [True, True, False, False]
    assert recs[0]["finished_utc"] == first[0]["finished_utc"]
    assert len(_lines(tmp_path)) == 4  # nothing run twice
    # a failed item stays failed on restart unless asked to retry
    run_sweep(check_task, [{"x": 5, "fail": True}], store=tmp_path, workers=0, progress=False)
    again = run_sweep(check_task, [{"x": 5, "fail": True}], store=tmp_path, workers=0, progress=False)
    assert again[0]["cached"] and again[0]["status"] == "failed"
    retried = run_sweep(
        check_task, [{"x": 5, "fail": True}], store=tmp_path, workers=0, progress=False, retry_failed=True
    )
    assert not retried[0]["cached"]


_STOPPED = textwrap.dedent("""
    import sys
    from kangaroo_pin.sweep import check_task, grid, run_sweep
    run_sweep(check_task, grid(x=list(range(12)), sleep_s=[0.15]), store=sys.argv[1], workers=2, progress=False)
""")


def test_interrupted_sweep_resumes(tmp_path: Path) -> None:
    store = tmp_path / "store"
    script = tmp_path / "sweep.py"
    script.write_text(_STOPPED)
    proc = subprocess.Popen([sys.executable, str(script), str(store)], stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            if (store / RESULTS_FILE).is_file() and len(_lines(store)) >= 3:
                break
            time.sleep(0.05)
        proc.send_signal(signal.SIGINT)  # Ctrl-C
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    n_done = len(load_results(store))
    assert 3 <= n_done < 12, "the sweep should have been stopped part-way"
    recs = run_sweep(check_task, grid(x=list(range(12)), sleep_s=[0.15]), store=store, workers=0, progress=False)
    assert sum(r["cached"] for r in recs) == n_done
    assert all(r["status"] == "ok" for r in recs) and len(load_results(store)) == 12
    assert len(_lines(store)) == 12


def test_torn_last_line_is_ignored(tmp_path: Path) -> None:
    run_sweep(check_task, grid(x=[1]), store=tmp_path, workers=0, progress=False)
    with (tmp_path / RESULTS_FILE).open("a") as f:
        f.write('{"key": "abc", "sta')  # killed mid-write
    recs = run_sweep(check_task, grid(x=[1, 2]), store=tmp_path, workers=0, progress=False)
    assert [r["cached"] for r in recs] == [True, False]
    assert len(load_results(tmp_path)) == 2


def test_dask_local_cluster(tmp_path: Path) -> None:
    import distributed  # the sweep extra

    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None, silence_logs=40
    ) as cluster:
        params = grid(x=[0.5, 1.5, 2.5]) + [{"x": 7.0, "fail": True}]
        recs = run_sweep(check_task, params, store=tmp_path, scheduler=cluster.scheduler_address, progress=False)
        assert [r["status"] for r in recs] == ["ok", "ok", "ok", "failed"]
        assert [r["result"]["x_squared"] for r in recs[:3]] == [0.25, 2.25, 6.25]
        assert "asked to fail" in recs[3]["error"]
        assert len(_lines(tmp_path)) == 4
        again = run_sweep(
            check_task, params + [{"x": 4.0}], store=tmp_path, scheduler=cluster.scheduler_address, progress=False
        )
        assert [r["cached"] for r in again] == [True] * 4 + [False]
        assert again[-1]["result"]["x_squared"] == 16.0


def test_errors(tmp_path: Path) -> None:
    with pytest.raises(SweepError, match="registered tasks: .*check"):
        get_task("nope")
    with pytest.raises(SweepError, match="list of dicts"):
        run_sweep(check_task, [1, 2], store=tmp_path)
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(SweepError, match="store"):
        run_sweep(check_task, [{"x": 1}], store=blocker / "s")
    with pytest.raises(SweepError, match="Dask scheduler"):
        run_sweep(check_task, [{"x": 1}], store=tmp_path, scheduler="tcp://127.0.0.1:1", connect_timeout_s=1.0)


def test_sweep_cli(tmp_path: Path, capsys) -> None:
    from kangaroo_pin.cli import main

    store = tmp_path / "s"
    args = [
        "sweep",
        "check",
        "--param",
        "x=1:3:3",
        "--param",
        "fail=false,true",
        "--store",
        str(store),
        "--workers",
        "0",
        "--no-progress",
    ]
    assert main(args + ["--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    s = out["summary"]
    assert (s["items"], s["ok"], s["failed"], s["ran_now"]) == (6, 3, 3, 0 + 6)
    assert sorted(r["result"]["x_squared"] for r in out["results"] if r["status"] == "ok") == [1.0, 4.0, 9.0]
    assert main(args) == 0  # rerun: all stored, the table says so
    text = capsys.readouterr().out
    assert "ok (stored)" in text and "skipped_cached" in text and "asked to fail" in text
    assert (
        main(
            [
                "sweep",
                "model.com",
                "--seeds",
                "2",
                "--param",
                "n_samples=20",
                "--store",
                str(tmp_path / "m"),
                "--workers",
                "0",
                "--no-progress",
                "--json",
            ]
        )
        == 0
    )
    res = json.loads(capsys.readouterr().out)["results"]
    assert [r["params"]["seed"] for r in res] == [0, 1] and res[0]["result"] != res[1]["result"]
    assert main(["sweep", "check", "--param", "nope=1", "--store", str(store)]) == 2
    assert "has no parameter 'nope'" in capsys.readouterr().err
    assert main(["sweep", "check", "--seeds", "3", "--store", str(store)]) == 2
    assert main(["sweep", "nope"]) == 2
    assert main(["sweep", "--list"]) == 0
    assert "model.com" in capsys.readouterr().out


def test_rslip_stride_task_if_available(tmp_path: Path) -> None:
    spec = get_task("rslip.stride")
    recs = run_sweep(
        spec.func,
        [
            {"speed_m_per_s": 1.5, "alpha_deg": 30.0, "beta_deg": 60.0},
            {"speed_m_per_s": 1.5, "alpha_deg": 30.0, "beta_deg": 120.0},
        ],
        store=tmp_path,
        workers=0,
        progress=False,
    )
    assert recs[0]["status"] == "ok" and recs[0]["result"]["ok"] is True
    assert recs[0]["result"]["stance_time_s"] > 0.05
    assert recs[1]["status"] == "failed" and "beta" in recs[1]["error"]  # invalid condition: recorded


def test_database_condition_task_if_available(tmp_path: Path) -> None:
    spec = get_task("database.condition")
    recs = run_sweep(
        spec.func,
        [{"speed_m_per_s": 1.5, "alpha_deg": 44.0, "beta_deg": 58.0}],
        store=tmp_path,
        workers=0,
        progress=False,
    )
    res = recs[0]["result"]
    assert recs[0]["status"] == "ok" and res["status_name"] == "ok"
    assert len(res["leg_coeffs"]) == 6 and res["stance_time_s"] > 0.05


def test_run_task_is_registered_by_the_sweep_module_itself() -> None:
    """The experiment's sweep task is there without importing the experiment runner (no import side effect)."""
    code = (
        "import sys\nfrom kangaroo_pin.sweep import TASKS\n"
        "print('run' in TASKS, 'kangaroo_pin.experiment' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True).stdout.split()
    assert out == ["True", "False"]


def test_run_task_takes_any_experiment_field_by_its_dotted_name(tmp_path: Path, capsys) -> None:
    spec = get_task("run")
    spec.check_parameter("controller.qp.w_tail")
    spec.check_parameter("plant.body_mass_scale")
    with pytest.raises(SweepError, match=r"no parameter 'qp\.w_tail'.*dotted name, e\.g\. controller\.qp\.w_tail"):
        spec.check_parameter("qp.w_tail")
    from kangaroo_pin.cli import main

    assert (
        main(
            [
                "sweep",
                "run",
                "--param",
                "strides=1",
                "--param",
                "controller.qp.w_tail=0.1,0.2",
                "--store",
                str(tmp_path),
                "--workers",
                "0",
                "--no-progress",
                "--json",
            ]
        )
        == 0
    )
    res = json.loads(capsys.readouterr().out)["results"]
    assert [r["params"]["controller.qp.w_tail"] for r in res] == [0.1, 0.2]
    assert all(r["status"] == "ok" and r["result"]["strides_completed"] == 1 for r in res), res
    assert main(["sweep", "run", "--param", "controller.qp.w_tal=1", "--store", str(tmp_path)]) == 2
    assert "no parameter 'controller.qp.w_tal'" in capsys.readouterr().err
