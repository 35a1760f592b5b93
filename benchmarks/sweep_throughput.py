"""Sweep throughput on this machine: closed-loop runs per minute through the sweep executor with 1 and 2 workers
(local processes and a Dask LocalCluster), as a ratio, and the projection per worker for a cluster.

    python benchmarks/sweep_throughput.py [--items 12] [--strides 10] [--rounds 2]

Each configuration runs the same ``--items`` runs of the ``run`` task (closed loop, ``--strides`` strides, seeds
10000 on) into a fresh store, so nothing is cached; its wall time includes starting the workers (the imports and the
first run's set-up, about 2 s a worker). The configurations alternate round by round and each keeps its best round
(the least disturbed by other work on the machine; every round is recorded, with the load average). Figures: runs
per minute (items / wall time), the mean time of one run on a worker, the 2-worker / 1-worker ratio (2.0 would be
perfect scaling), and per worker: runs per minute, simulated strides per second, and headline runs (300 strides)
per hour, which is what one cluster core of this speed adds. Keep it small: a few minutes of CPU.

Writes benchmarks/results/sweep_throughput.json and prints it.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

from kangaroo_pin.sweep import experiment_run_task, run_sweep, summarize

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import write_results  # noqa: E402

HEADLINE_STRIDES: int = 300
FIRST_SEED: int = 10_000
CONFIGURATIONS: tuple[tuple[str, str | None, int], ...] = (
    ("processes, 1 worker", None, 1),
    ("processes, 2 workers", None, 2),
    ("dask local, 1 worker", "local", 1),
    ("dask local, 2 workers", "local", 2),
)
"""(name, scheduler, workers) of each measured configuration."""


def measure(scheduler: str | None, workers: int, n_items: int, strides: int) -> dict:
    """One configuration: ``n_items`` closed-loop runs of ``strides`` strides into a fresh store."""
    params = [{"controller.mode": "closed-loop", "strides": strides, "seed": FIRST_SEED + i} for i in range(n_items)]
    with tempfile.TemporaryDirectory(prefix="kangaroo-throughput-") as store:
        t0 = time.perf_counter()
        records = run_sweep(
            experiment_run_task, params, store=store, scheduler=scheduler, workers=workers, progress=False
        )
        wall = time.perf_counter() - t0
    s = summarize(records)
    if s["failed"]:
        raise RuntimeError(f"{s['failed']} runs raised: {s['errors']}")
    strides_done = sum(r["result"]["strides_completed"] for r in records)
    per_run = s["task_time_mean_s"]
    return {
        "scheduler": scheduler or "processes",
        "workers": workers,
        "runs": n_items,
        "strides_completed": strides_done,
        "wall_time_s": wall,
        "runs_per_minute": 60.0 * n_items / wall,
        "run_time_mean_s": per_run,
        "per_worker_runs_per_minute": 60.0 / per_run,
        "per_worker_strides_per_s": strides_done / s["task_time_total_s"],
    }


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--items", type=int, default=12, help="runs per configuration and round")
    ap.add_argument("--strides", type=int, default=10, help="strides per run")
    ap.add_argument("--rounds", type=int, default=2, help="rounds (each configuration keeps its best)")
    args = ap.parse_args(argv)
    rounds: dict[str, list[dict]] = {name: [] for name, _, _ in CONFIGURATIONS}
    for _ in range(args.rounds):
        for name, sched, workers in CONFIGURATIONS:
            load = os.getloadavg()[0]
            rounds[name].append({**measure(sched, workers, args.items, args.strides), "load_1min_before": load})
    best = {name: max(rs, key=lambda r: r["runs_per_minute"]) for name, rs in rounds.items()}
    one, two = best["processes, 1 worker"], best["processes, 2 workers"]
    strides_per_s = one["per_worker_strides_per_s"]
    return write_results(
        "sweep_throughput",
        {
            "machine": {"cpus": os.cpu_count(), "note": "2 cores shared with other work; see each round's load"},
            "condition": {"controller.mode": "closed-loop", "strides": args.strides, "first_seed": FIRST_SEED},
            "best": best,
            "ratio_2_over_1_workers": {
                "processes": two["runs_per_minute"] / one["runs_per_minute"],
                "dask_local": best["dask local, 2 workers"]["runs_per_minute"]
                / best["dask local, 1 worker"]["runs_per_minute"],
            },
            "dask_over_processes_2_workers": best["dask local, 2 workers"]["runs_per_minute"] / two["runs_per_minute"],
            "projection_per_cluster_worker": {
                "strides_per_s": strides_per_s,
                "runs_per_minute_at_measured_strides": one["per_worker_runs_per_minute"],
                "headline_runs_per_hour": 3600.0 * strides_per_s / HEADLINE_STRIDES,
                "note": "one single-threaded worker per core of this machine's speed; runs that fail early are shorter",
            },
            "rounds": rounds,
        },
    )


if __name__ == "__main__":
    main()
