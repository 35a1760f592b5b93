"""The headline result of issue 7: each controller and disturbance case over many seeds, 300 strides asked.

Cases: open-loop playback, tail feed-forward playback (the paper's robot), closed loop nominal, and closed loop
with +-10 % body mass and leg stiffness between controller and plant, 1 cm ground height variation, random
pushes, and the plant's sensor faults. Each run stops at its first failure (the cause is recorded).

    python benchmarks/headline.py [--seeds 20] [--first-seed 10000] [--strides 300] [--workers 2] [--cases "NAME|NAME"]
    python benchmarks/headline.py --scheduler local --workers 2          # a Dask LocalCluster (dashboard)
    python benchmarks/headline.py --scheduler slurm --jobs 4             # batch jobs (docs/sweep.md)
    python benchmarks/headline.py --scheduler tcp://HOST:8786            # a running Dask cluster

Every run is one item of the sweep task ``run`` (``kangaroo_pin.sweep``), stored as it finishes in
``--store`` (default sweeps/headline): a stopped headline resumes where it was, and runs stored by other code are
run again (``--reuse-stale`` keeps them). Writes benchmarks/results/headline.json (one row per case, with every
seed's figures) and prints the table. ``--cases`` re-measures only the named cases and replaces their rows and runs
in the existing file (for a change that can only affect those cases, e.g. the terrain's code); the others are kept
as they were measured.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from kangaroo_pin.sweep import experiment_run_task, run_sweep, summarize
from kangaroo_pin.sweep.provenance import code_identity

OUT = Path(__file__).resolve().parent / "results" / "headline.json"

CASES: dict[str, dict] = {  # case -> ExperimentConfig fields by dotted name (kangaroo_pin.config_io)
    "open-loop": {"controller.mode": "open-loop"},
    "tail-feedforward": {"controller.mode": "tail-feedforward"},
    "closed-loop": {"controller.mode": "closed-loop"},
    "closed-loop, body mass +10 %": {"controller.mode": "closed-loop", "plant.body_mass_scale": 1.1},
    "closed-loop, body mass -10 %": {"controller.mode": "closed-loop", "plant.body_mass_scale": 0.9},
    "closed-loop, leg stiffness +10 %": {"controller.mode": "closed-loop", "plant.leg_stiffness_scale": 1.1},
    "closed-loop, leg stiffness -10 %": {"controller.mode": "closed-loop", "plant.leg_stiffness_scale": 0.9},
    "closed-loop, 1 cm uneven ground": {"controller.mode": "closed-loop", "plant.terrain_amplitude_m": 0.005},
    "closed-loop, random pushes": {"controller.mode": "closed-loop", "disturbances.pushes": True},
    "closed-loop, sensor faults": {"controller.mode": "closed-loop", "disturbances.sensor_faults": True},
}


RUN_FIGURES: tuple[str, ...] = (
    "strides_completed",
    "completed",
    "failure_cause",
    "failure_time_s",
    "pitch_rms_deg",
    "pitch_max_deg",
    "estimate_rms_error_deg",
    "forward_speed_m_per_s",
    "rslip_forward_speed_m_per_s",
    "forward_speed_error_percent",
    "qp_failures",
    "real_time_factor",
)
"""The figures of each run kept in headline.json."""


def case_config(case: str, seed: int, strides: int):
    """The ExperimentConfig of a headline case."""
    from kangaroo_pin.config_io import apply_overrides
    from kangaroo_pin.experiment import ExperimentConfig

    return apply_overrides(ExperimentConfig(seed=seed, strides=strides), CASES[case])


def items(cases: list[str], seeds: list[int], strides: int) -> list[tuple[str, dict]]:
    """(case, the ``run`` task's parameters) of every run: the case's fields, the seed, the strides."""
    return [(c, {**CASES[c], "seed": s, "strides": strides}) for c in cases for s in seeds]


def run_row(case: str, record: dict) -> dict:
    """One run's row of headline.json from its sweep record."""
    if record["status"] != "ok":
        raise RuntimeError(f"{case}, seed {record['params']['seed']}: the run raised {record['error']}")
    return {"case": case, "seed": record["params"]["seed"], **{k: record["result"][k] for k in RUN_FIGURES}}


def case_table(rows: list[dict], strides: int) -> list[dict]:
    """One row per case (in CASES order): runs completed, strides reached, pitch, speed, failure causes."""
    table = []
    for case in CASES:
        rs = [r for r in rows if r["case"] == case]
        n = np.array([r["strides_completed"] for r in rs])
        causes = collections.Counter((r["failure_cause"] or "none").split(" (")[0] for r in rs)
        ft = [r["failure_time_s"] for r in rs if r["failure_time_s"] is not None]
        table.append(
            {
                "case": case,
                "seeds": len(rs),
                "strides_requested": strides,
                "runs_completed": int(sum(r["completed"] for r in rs)),
                "strides_min": int(n.min()),
                "strides_median": float(np.median(n)),
                "strides_max": int(n.max()),
                "failure_time_s_median": float(np.median(ft)) if ft else None,
                "pitch_rms_deg_median": float(np.median([r["pitch_rms_deg"] for r in rs])),
                "pitch_max_deg_median": float(np.median([r["pitch_max_deg"] for r in rs])),
                "estimate_rms_error_deg_median": float(np.median([r["estimate_rms_error_deg"] for r in rs])),
                "forward_speed_m_per_s_median": float(np.nanmedian([r["forward_speed_m_per_s"] for r in rs])),
                "rslip_forward_speed_m_per_s": rs[0]["rslip_forward_speed_m_per_s"],
                "failure_causes": dict(causes.most_common()),
            }
        )
    return table


def sweep_runs(args: argparse.Namespace, params: list[dict]) -> list[dict]:
    """Every ``run`` task item of ``params`` through the sweep executor the command line asked for (its store,
    scheduler or scheduler file, workers, jobs, progress and stale policy); the records in ``params``' order."""
    return run_sweep(
        experiment_run_task,
        params,
        store=args.store,
        scheduler=args.scheduler,
        scheduler_file=args.scheduler_file,
        workers=args.workers,
        jobs=args.jobs,
        progress=not args.no_progress,
        reuse_stale=args.reuse_stale,
    )


def add_sweep_options(ap: argparse.ArgumentParser, store: str) -> None:
    """The sweep executor's options of a benchmark run through ``sweep_runs`` (``store``: the default store)."""
    ap.add_argument("--workers", type=int, default=2, help="local worker processes, or LocalCluster workers")
    ap.add_argument("--scheduler", default=None, help="Dask: local, tcp://HOST:PORT, or slurm/pbs/... (jobqueue)")
    ap.add_argument("--scheduler-file", default=None, help="join the Dask scheduler that wrote this file")
    ap.add_argument("--jobs", type=int, default=None, help="batch jobs to submit with --scheduler slurm/pbs/...")
    ap.add_argument("--store", default=store, help="the sweep store (resume: run the same command)")
    ap.add_argument("--reuse-stale", action="store_true", help="keep stored runs of other code")
    ap.add_argument("--no-progress", action="store_true")


def add_case_set_options(ap: argparse.ArgumentParser, out: Path, store: str) -> None:
    """The options of a case-set benchmark run by :func:`sweep_cases`: the seeds (each case's from
    ``--first-seed``), the cases, a reduced run's limits, the result file (``out``) and the sweep's (``store``)."""
    ap.add_argument("--first-seed", type=int, default=10000, help="each case's first seed (headline: 10000 up)")
    ap.add_argument("--cases", default=None, help="'|'-separated case names (default: all)")
    ap.add_argument("--max-seeds", type=int, default=None, help="at most this many seeds a case (a reduced run)")
    ap.add_argument("--max-strides", type=int, default=None, help="at most this many strides a run (reduced)")
    ap.add_argument("--out", type=Path, default=out)
    add_sweep_options(ap, store)


def selected_cases(ap: argparse.ArgumentParser, spec: str | None, known: dict) -> list[str]:
    """The cases ``--cases`` names ('|'-separated; None: all of ``known``), in that order; an unknown one is a usage
    error naming the valid ones."""
    cases = list(known) if spec is None else spec.split("|")
    unknown = [c for c in cases if c not in known]
    if unknown:
        ap.error(f"unknown case(s) {unknown}; valid: {list(known)}")
    return cases


def case_items(
    cases: list[str], table: dict[str, tuple[dict, int, int]], first_seed: int, max_seeds: int | None,
    max_strides: int | None,
) -> list[tuple[str, dict]]:  # fmt: skip
    """(case, the ``run`` task's parameters) of every run of ``table``'s cases (case -> (fields, seeds, strides)),
    each case's seeds from ``first_seed``, cut to ``max_seeds`` / ``max_strides`` for a reduced run."""
    out = []
    for c in cases:
        fields, seeds, strides = table[c]
        n = min(seeds, max_seeds) if max_seeds else seeds
        s = min(strides, max_strides) if max_strides else strides
        out += [(c, {**fields, "seed": first_seed + i, "strides": s}) for i in range(n)]
    return out


def sweep_cases(
    args: argparse.Namespace, label: str, cases: list[str], table: dict[str, tuple[dict, int, int]],
    row_of: Callable[[str, dict], dict], case_row: Callable[[str, list[dict], int], dict],
) -> dict:  # fmt: skip
    """Run ``cases`` of ``table`` through the sweep executor (each case's seeds from ``args.first_seed``, reduced by
    ``args.max_seeds`` / ``args.max_strides``): the result's common part, its ``table`` (``case_row`` of each case's
    runs) and ``runs`` (``row_of`` of each record), with the machine, the wall time, the sweep and the code that
    measured it. ``label`` names the benchmark in the warning about tuning seeds."""
    if args.first_seed < 10000:
        print(
            f"{label}: seeds from {args.first_seed} are tuning seeds; headline figures are on 10000 up", file=sys.stderr
        )
    jobs = case_items(cases, table, args.first_seed, args.max_seeds, args.max_strides)
    t0 = time.perf_counter()
    records = sweep_runs(args, [p for _, p in jobs])
    wall = time.perf_counter() - t0
    rows = [row_of(case, rec) for (case, _), rec in zip(jobs, records)]
    strides = {case: p["strides"] for case, p in jobs}
    return {
        "machine": {"cpus": os.cpu_count(), "load_avg_1min": os.getloadavg()[0]},
        "wall_time_s": wall,
        "reduced": bool(args.max_seeds or args.max_strides),
        "first_seed": args.first_seed,
        "sweep": {
            "store": args.store,
            **{k: v for k, v in summarize(records).items() if k not in ("failures", "errors")},
        },
        "measured_at": code_identity(),
        "table": [case_row(c, [r for r in rows if r["case"] == c], strides[c]) for c in cases],
        "runs": rows,
    }


def write_result(path: Path, result: dict) -> None:
    """``result`` as JSON at ``path``, through a temporary file renamed into place (a killed run never leaves half
    a file)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(result, indent=1))
    os.replace(tmp, path)


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument(
        "--first-seed", type=int, default=10000, help="seeds FIRST..FIRST+N-1 (headline figures: 10000 up, untuned)"
    )
    ap.add_argument("--strides", type=int, default=300)
    ap.add_argument("--cases", default=None, help="'|'-separated case names to re-measure (default: all)")
    ap.add_argument("--out", type=Path, default=OUT, help="the result file (default benchmarks/results/headline.json)")
    add_sweep_options(ap, "sweeps/headline")
    return ap


def main(argv: list[str] | None = None) -> dict:
    ap = _parser()
    args = ap.parse_args(argv)
    cases = selected_cases(ap, args.cases, CASES)
    out: Path = args.out
    previous = json.loads(out.read_text()) if args.cases is not None and out.exists() else None
    if args.cases is not None and previous is None:
        ap.error(f"--cases updates {out}, which does not exist yet: run all cases first")
    if args.first_seed < 10000:
        print(
            f"headline: seeds from {args.first_seed} are tuning seeds; headline figures are on 10000 up",
            file=sys.stderr,
        )
    jobs = items(cases, list(range(args.first_seed, args.first_seed + args.seeds)), args.strides)
    t0 = time.perf_counter()
    records = sweep_runs(args, [p for _, p in jobs])
    wall = time.perf_counter() - t0
    sweep = {k: v for k, v in summarize(records).items() if k not in ("failures", "errors")}
    rows = [run_row(case, rec) for (case, _), rec in zip(jobs, records)]
    updates = []
    if previous is not None:  # keep the other cases' runs as they were measured
        rows = [r for r in previous["runs"] if r["case"] not in cases] + rows
        updates = previous.get("updates", []) + [{"cases": cases, "wall_time_s": wall}]
        wall = previous["wall_time_s"]  # the full run's
    table = case_table(rows, args.strides)
    result = {
        "machine": {"cpus": os.cpu_count()},
        "wall_time_s": wall,
        "sweep": {"store": args.store, "executor": args.scheduler or args.scheduler_file or "processes", **sweep},
        "condition": {"speed_m_per_s": 1.5, "alpha_deg": 44.0, "beta_deg": 58.0},
        "seeds": {"first": args.first_seed, "count": args.seeds},
        "measured_at": code_identity(),
        "table": table,
        "runs": rows,
        **({"updates": updates} if updates else {}),
    }
    write_result(out, result)
    for t in table:
        print(
            f"{t['case']:36s} completed {t['runs_completed']:2d}/{t['seeds']}  strides min/med/max "
            f"{t['strides_min']}/{t['strides_median']:.0f}/{t['strides_max']}  "
            f"pitch RMS {t['pitch_rms_deg_median']:.1f} deg  "
            f"speed {t['forward_speed_m_per_s_median']:.2f} m/s  causes {t['failure_causes']}"
        )
    return result


if __name__ == "__main__":
    main()
