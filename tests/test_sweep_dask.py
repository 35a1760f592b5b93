"""The sweep's Dask executors: a LocalCluster (``--scheduler local``), a scheduler's address and its scheduler file,
the workers' code check, and the batch-cluster recipe (dask-jobqueue's SLURM job script; no cluster needed)."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import dask.config
import distributed
import pytest

from kangaroo_pin.cli import main
from kangaroo_pin.sweep import (
    RESULTS_FILE,
    SweepError,
    check_task,
    check_workers,
    code_identity,
    grid,
    job_script,
    load_results,
    run_sweep,
)
from kangaroo_pin.sweep.executor import _Item, _run_dask

ROOT = Path(__file__).resolve().parent.parent
DOC = ROOT / "docs" / "sweep.md"


@pytest.fixture(scope="module")
def cluster(tmp_path_factory: pytest.TempPathFactory):
    """One in-process worker (threads of this process), its scheduler writing a scheduler file."""
    scheduler_file = tmp_path_factory.mktemp("dask") / "scheduler.json"
    with distributed.LocalCluster(
        n_workers=1,
        threads_per_worker=1,
        processes=False,
        dashboard_address=":0",
        silence_logs=40,
        scheduler_kwargs={"scheduler_file": str(scheduler_file)},
    ) as c:
        c.scheduler_file = scheduler_file
        yield c


def test_a_scheduler_address_runs_stores_and_resumes(cluster, tmp_path: Path) -> None:
    params = grid(x=[0.5, 1.5, 2.5]) + [{"x": 7.0, "fail": True}]
    recs = run_sweep(check_task, params, store=tmp_path, scheduler=cluster.scheduler_address, progress=False)
    assert [r["status"] for r in recs] == ["ok", "ok", "ok", "failed"]
    assert [r["result"]["x_squared"] for r in recs[:3]] == [0.25, 2.25, 6.25]
    assert "asked to fail" in recs[3]["error"] and len(load_results(tmp_path)) == 4
    again = run_sweep(
        check_task, params + [{"x": 4.0}], store=tmp_path, scheduler=cluster.scheduler_address, progress=False
    )
    assert [r["cached"] for r in again] == [True] * 4 + [False] and again[-1]["result"]["x_squared"] == 16.0


def test_a_scheduler_file_joins_that_cluster(cluster, tmp_path: Path, capsys) -> None:
    args = ["sweep", "check", "--param", "x=2,3", "--store", str(tmp_path), "--no-progress", "--json"]
    assert main([*args, "--scheduler-file", str(cluster.scheduler_file)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [r["result"]["x_squared"] for r in out["results"]] == [4.0, 9.0]
    assert out["summary"]["executor"] == f"Dask ({cluster.scheduler_file})"
    assert main([*args, "--scheduler-file", str(tmp_path / "none.json")]) == 2
    assert "scheduler file" in capsys.readouterr().err
    assert main([*args, "--scheduler-file", str(cluster.scheduler_file), "--scheduler", "local"]) == 2
    assert "not both" in capsys.readouterr().err


def test_workers_running_other_code_are_refused(cluster, tmp_path: Path) -> None:
    here = code_identity()
    with distributed.Client(cluster.scheduler_address, timeout="10s") as client:
        assert check_workers(client, here) == 1
        other = {**here, "code_hash": "0123456789abcdef", "git_commit": "feedbeef"}
        with pytest.raises(SweepError, match=r"1 of 1 Dask workers run other code than this client.*code 0123456789ab"):
            check_workers(client, other)
        with pytest.raises(SweepError, match="kangaroo-pin 9.9"):
            check_workers(client, {**here, "software_version": "9.9"})
        # a worker that joins after the check: its records are refused, not stored
        got: list[tuple[dict, bool]] = []
        _run_dask(
            client, check_task, [_Item("k1", {"x": 1.0}, "c")], "check", other, lambda r, s=True: got.append((r, s))
        )
    [(rec, stored)] = got
    assert rec["status"] == "failed" and not stored
    assert re.search(
        r"ran kangaroo-pin .* \(code [0-9a-f]{16}, .*\), not kangaroo-pin .*code 0123456789abcdef", rec["error"]
    )


def test_scheduler_local_starts_a_local_cluster_and_prints_its_dashboard(tmp_path: Path, capsys) -> None:
    args = ["sweep", "check", "--param", "x=1,2", "--scheduler", "local", "--workers", "1", "--store", str(tmp_path)]
    assert main([*args, "--no-progress", "--json"]) == 0
    captured = capsys.readouterr()
    assert re.search(r"Dask dashboard: http://[\w.]+:\d+/status", captured.err), captured.err
    assert json.loads(captured.out)["summary"]["executor"] == "Dask (local)"
    recs = load_results(tmp_path)
    assert sorted(r["result"]["x_squared"] for r in recs.values()) == [1.0, 4.0]
    assert {r["pid"] for r in recs.values()} != {os.getpid()}  # ran in the cluster's worker process
    assert len((tmp_path / RESULTS_FILE).read_text().splitlines()) == 2


def test_no_worker_and_no_scheduler_are_clear_errors(tmp_path: Path) -> None:
    with pytest.raises(SweepError, match="cannot connect to the Dask scheduler"):
        run_sweep(check_task, [{"x": 1}], store=tmp_path, scheduler="tcp://127.0.0.1:1", connect_timeout_s=1.0)
    with distributed.LocalCluster(n_workers=0, processes=False, dashboard_address=":0", silence_logs=40) as empty:
        with pytest.raises(SweepError, match="no worker after 1.0 s"):
            run_sweep(check_task, [{"x": 1}], store=tmp_path, scheduler=empty.scheduler_address, connect_timeout_s=1.0)


def _documented_jobqueue_recipe() -> dict:
    """The ``jobqueue.slurm`` settings of the jobqueue.yaml that docs/sweep.md shows, as dotted dask keys."""
    text = DOC.read_text()
    block = re.search(r"```yaml\n(jobqueue:\n.*?)```", text, re.S)
    assert block, "docs/sweep.md shows a jobqueue.yaml"
    out, section = {}, None
    for line in block.group(1).splitlines()[1:]:  # a two-level mapping of scalars and flow lists
        if re.match(r"^  \w+:$", line):
            section = line.strip()[:-1]
        elif line.strip() and not line.strip().startswith("#"):
            key, _, value = line.strip().partition(": ")
            out[f"jobqueue.{section}.{key}"] = json.loads(value) if value[:1] in '["0123456789' else value
    return out


def _normalised(script: str) -> list[str]:
    """The job script's lines with the interpreter's path and the scheduler's address as placeholders."""
    out = re.sub(r"^\S+python\S* -m distributed", "PYTHON -m distributed", script.strip(), flags=re.M)
    return re.sub(r"tcp://[\d.]+:\d+", "tcp://ADDRESS", out).splitlines()


def test_the_documented_slurm_recipe_gives_the_documented_job_script(capsys) -> None:
    recipe = _documented_jobqueue_recipe()
    assert recipe["jobqueue.slurm.cores"] == 32
    with dask.config.set(recipe):
        script = job_script("slurm")
        assert main(["sweep", "--scheduler", "slurm", "--print-job-script"]) == 0
    assert _normalised(capsys.readouterr().out) == _normalised(script)
    shown = re.search(r"\$ kangaroo sweep --scheduler slurm --print-job-script\n(.*?)```", DOC.read_text(), re.S)
    assert shown, "docs/sweep.md shows the job script"
    assert _normalised(script) == _normalised(shown.group(1))
    lines = script.splitlines()
    for directive in ("-p compute", "-A myproject", "--cpus-per-task=32", "--mem=64G", "-t 04:00:00"):
        assert f"#SBATCH {directive}" in lines, script
    assert "export OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1 NUMBA_NUM_THREADS=1" in lines
    worker = next(x for x in lines if "distributed.cli.dask_worker" in x)
    assert worker.startswith(f"{sys.executable} -m distributed.cli.dask_worker tcp://")
    assert "--nthreads 1" in worker and "--nworkers 32" in worker  # one single-threaded worker per core
    assert "--memory-limit 2.00GiB" in worker


def test_batch_cluster_errors(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv("PATH", str(tmp_path))  # no sbatch here
    with dask.config.set(_documented_jobqueue_recipe()):
        with pytest.raises(SweepError, match="submits jobs with sbatch, which is not on this machine's PATH"):
            run_sweep(check_task, [{"x": 1}], store=tmp_path / "s", scheduler="slurm", jobs=2, progress=False)
    with pytest.raises(SweepError, match="unknown batch system 'slurmm'; valid: slurm, pbs"):
        job_script("slurmm")
    with dask.config.set({"jobqueue.slurm.cores": None}):
        with pytest.raises(SweepError, match="set jobqueue.slurm.cores"):
            job_script("slurm")


FAKE_SBATCH = """#!/usr/bin/env bash
# sbatch stand-in: run (a copy of) the job script in a session of its own, print its id as SLURM does
job="$(dirname "$0")/job-$$"
cp "$1" "$job.sh"
setsid bash "$job.sh" > "$job.log" 2>&1 < /dev/null &
echo "Submitted batch job $!"
"""
FAKE_SCANCEL = """#!/usr/bin/env bash
for id in "$@"; do kill -TERM -- "-$id" 2>/dev/null; done
exit 0
"""


def test_a_sweep_on_slurm_runs_on_the_workers_its_jobs_start(tmp_path: Path) -> None:
    """The whole batch path, from the CLI, with the documented jobqueue.yaml (as ~/.config/dask/jobqueue.yaml, the
    job made small) and stand-ins for sbatch and scancel that run the job script on this machine: the job's worker
    joins the sweep's scheduler, runs the items, and is cancelled when the sweep ends."""
    bin_dir, dask_dir = tmp_path / "bin", tmp_path / "dask"
    bin_dir.mkdir()
    dask_dir.mkdir()
    for name, text in (("sbatch", FAKE_SBATCH), ("scancel", FAKE_SCANCEL)):
        (bin_dir / name).write_text(text)
        (bin_dir / name).chmod(0o755)
    yaml_text = re.search(r"```yaml\n(jobqueue:\n.*?)```", DOC.read_text(), re.S).group(1)
    (dask_dir / "jobqueue.yaml").write_text(yaml_text)
    env = {
        **os.environ,
        "PATH": f"{bin_dir}:{os.environ['PATH']}",
        "DASK_CONFIG": str(dask_dir),
        "DASK_JOBQUEUE__SLURM__CORES": "1",
        "DASK_JOBQUEUE__SLURM__MEMORY": "2GiB",
        "DASK_JOBQUEUE__SLURM__JOB_SCRIPT_PROLOGUE": "[]",
    }
    store = tmp_path / "s"
    args = ["sweep", "check", "--param", "x=1,2,3", "--scheduler", "slurm", "--store", str(store), "--json"]
    proc = subprocess.run(
        [sys.executable, "-m", "kangaroo_pin.cli", *args, "--no-progress"],
        env=env,
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "submitted 1 slurm job(s)" in proc.stderr
    assert [r["result"]["x_squared"] for r in json.loads(proc.stdout)["results"]] == [1.0, 4.0, 9.0]
    [script] = bin_dir.glob("job-*.sh")
    assert "#SBATCH -A myproject" in script.read_text() and "--cpus-per-task=1" in script.read_text()
    [log] = bin_dir.glob("job-*.log")
    assert "Start worker at" in log.read_text()  # the job's worker ran the items
    assert len({r["pid"] for r in load_results(store).values()}) == 1
