"""The sweep executor: local processes and a Dask LocalCluster, results stored as they arrive, resume, failures."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import psutil
import pytest

from kangaroo_pin import __version__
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


#: how long a stopped sweep and its workers may take to end: a safety net, not a speed figure
STOP_TIMEOUT_S = 180.0


_HELD = textwrap.dedent("""
    import signal
    import sys
    # Ctrl-C as in a terminal: a process started in the background of a non-interactive shell inherits SIGINT
    # ignored (POSIX shells do that when job control is off), and Python keeps an ignored SIGINT ignored
    signal.signal(signal.SIGINT, signal.default_int_handler)
    from kangaroo_pin.sweep import check_task, run_sweep
    params = [{"x": x, "wait_for": "" if x < 3 else sys.argv[2]} for x in range(12)]
    run_sweep(check_task, params, store=sys.argv[1], workers=2, progress=False)
""")


def _held_params(gate: Path) -> list[dict]:
    """Items 0-2 finish at once; items 3-11 wait until ``gate`` exists (so a stopped sweep has stored exactly 3)."""
    return [{"x": x, "wait_for": "" if x < 3 else str(gate)} for x in range(12)]


def _start_held_sweep(tmp_path: Path) -> tuple[subprocess.Popen, Path, Path, list[psutil.Process]]:
    """A local sweep in a subprocess that has stored items 0-2 and whose two workers wait: (process, store, gate,
    its worker processes)."""
    store, gate, script = tmp_path / "store", tmp_path / "gate", tmp_path / "sweep.py"
    script.write_text(_HELD)
    proc = subprocess.Popen([sys.executable, str(script), str(store), str(gate)], stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    while not ((store / RESULTS_FILE).is_file() and len(_lines(store)) >= 3):
        assert proc.poll() is None and time.monotonic() < deadline, proc.stderr.read().decode() if proc.stderr else ""
        time.sleep(0.05)
    workers = psutil.Process(proc.pid).children(recursive=True)
    assert len(workers) == 2
    return proc, store, gate, workers


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.kill()
        proc.wait()


def test_interrupted_sweep_resumes(tmp_path: Path) -> None:
    proc, store, gate, workers = _start_held_sweep(tmp_path)
    try:
        proc.send_signal(signal.SIGINT)  # Ctrl-C
        proc.wait(timeout=STOP_TIMEOUT_S)
    finally:
        _stop(proc)
    assert not psutil.wait_procs(workers, timeout=STOP_TIMEOUT_S)[1], "the interrupted sweep's workers must end with it"
    assert len(load_results(store)) == 3  # items 0-2; the held ones were not stored
    gate.touch()
    recs = run_sweep(check_task, _held_params(gate), store=store, workers=0, progress=False)
    assert [r["cached"] for r in recs] == [True] * 3 + [False] * 9
    assert all(r["status"] == "ok" for r in recs) and len(_lines(store)) == 12


def test_kill_9_of_a_sweep_ends_its_workers(tmp_path: Path) -> None:
    proc, store, gate, workers = _start_held_sweep(tmp_path)
    try:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=STOP_TIMEOUT_S)
        alive = psutil.wait_procs(workers, timeout=STOP_TIMEOUT_S)[1]
    finally:
        _stop(proc)
        for w in workers:
            if w.is_running():
                w.kill()
    assert not alive, "workers of a killed sweep must not keep running (they watch their parent)"
    assert len(load_results(store)) == 3


def test_a_second_sweep_on_a_busy_store_is_refused(tmp_path: Path) -> None:
    proc, store, gate, _ = _start_held_sweep(tmp_path)
    try:
        with pytest.raises(SweepError, match=f"another sweep \\(pid {proc.pid} .*is running on the store"):
            run_sweep(check_task, _held_params(gate), store=store, workers=0, progress=False)
        gate.touch()
        assert proc.wait(timeout=STOP_TIMEOUT_S) == 0
    finally:
        _stop(proc)
    assert len(_lines(store)) == 12  # every item once
    again = run_sweep(check_task, _held_params(gate), store=store, workers=0, progress=False)  # the lock is free
    assert all(r["cached"] for r in again)


def test_keys_compare_numbers_by_value(tmp_path: Path, capsys) -> None:
    assert params_key({"x": 1, "y": [2, 3]}, "t") == params_key({"x": 1.0, "y": [2.0, 3.0]}, "t")
    assert params_key({"x": True}, "t") != params_key({"x": 1}, "t")
    from kangaroo_pin.cli import main

    base = ["sweep", "check", "--store", str(tmp_path), "--workers", "0", "--no-progress", "--json"]
    assert main([*base, "--param", "x=1,2"]) == 0
    capsys.readouterr()
    assert main([*base, "--param", "x=1.0,2.0"]) == 0
    assert [r["cached"] for r in json.loads(capsys.readouterr().out)["results"]] == [True, True]


def test_results_of_another_software_version_are_run_again(tmp_path: Path) -> None:
    first = run_sweep(check_task, grid(x=[1, 2]), store=tmp_path, workers=0, progress=False)
    assert {r["software_version"] for r in first} == {__version__}
    lines = _lines(tmp_path)
    lines[0]["software_version"] = "0.0.1"  # written by older code
    (tmp_path / RESULTS_FILE).write_text("".join(json.dumps(x) + "\n" for x in lines))
    recs = run_sweep(check_task, grid(x=[1, 2]), store=tmp_path, workers=0, progress=False)
    assert [r["cached"] for r in recs] == [False, True]


def test_an_all_failed_sweep_exits_1_and_names_each_failed_item(tmp_path: Path, capsys) -> None:
    from kangaroo_pin.cli import main

    args = ["sweep", "model.com", "--seeds", "2", "--param", "n_samples=-1", "--store", str(tmp_path)]
    assert main([*args, "--workers", "0", "--no-progress"]) == 1
    err = capsys.readouterr().err
    assert "failed: n_samples=-1, seed=0:" in err and "failed: n_samples=-1, seed=1:" in err
    ok = ["sweep", "check", "--param", "x=1", "--param", "fail=false,true", "--store", str(tmp_path / "c")]
    assert main([*ok, "--workers", "0", "--no-progress"]) == 0  # some items measured: 0, the failed one listed
    assert "failed: x=1, fail=True: ValueError: asked to fail" in capsys.readouterr().err


def test_torn_last_line_is_ignored(tmp_path: Path) -> None:
    run_sweep(check_task, grid(x=[1]), store=tmp_path, workers=0, progress=False)
    with (tmp_path / RESULTS_FILE).open("a") as f:
        f.write('{"key": "abc", "sta')  # killed mid-write
    recs = run_sweep(check_task, grid(x=[1, 2]), store=tmp_path, workers=0, progress=False)
    assert [r["cached"] for r in recs] == [True, False]
    assert len(load_results(tmp_path)) == 2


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
    assert (s["n_items"], s["n_ok"], s["n_failed"], s["n_ran_now"]) == (6, 3, 3, 0 + 6)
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
    assert spec.resolve_parameter("qp.w_tail") == "controller.qp.w_tail"  # the only field ending so
    assert spec.resolve_parameter("body_mass_scale") == "plant.body_mass_scale"
    with pytest.raises(SweepError, match=r"'kp_nm_per_rad' is ambiguous.*controller\.servo\.hip_gains\.kp_nm_per_rad"):
        spec.check_parameter("kp_nm_per_rad")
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
    assert "'controller.qp.w_tal' is not a parameter" in capsys.readouterr().err
