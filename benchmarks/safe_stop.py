"""The safe stop on request: how often the robot sits down safely, and how long it takes.

    python benchmarks/safe_stop.py [--seeds 20] [--first-seed 10000] [--workers 2]

On the nominal plant, on the randomized plant (``randomize=true``: every parameter, the sensors' mounting and
faults included), from the periodic 1.8 and 2.0 m/s gaits (faster than the braking stance takes in one stride: the
stop slows the gait first) and just after an operator's speed-up (1.5 -> 1.7 m/s at 2.5 s), seeds first-seed ..
first-seed + seeds - 1 (nobody tuned on them: the first seed must be >= 10,000), the stop is requested at
``stop_at_s`` = 3 s plus a fraction of a stride period (a golden-ratio sequence, so the requests fall all over the
stride). A run that fell before its request says nothing about the stop and is
counted apart. Writes benchmarks/results/safe_stop.json (every run, and per plant: alive at the request, sat down
safely, fell during the stop, request-to-rest times) and prints it.
"""

from __future__ import annotations

import argparse
import math
import time
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np
from _results import write_results
from robustness import speed_condition
from tqdm import tqdm

from kangaroo_pin.config_io import apply_overrides
from kangaroo_pin.experiment import ExperimentConfig, run_experiment

FIRST_HEADLINE_SEED = 10_000
STOP_AT_S = 3.0  # about the ninth stride
STRIDE_PERIOD_S = 0.345  # the commanded condition's (spreads the requests over one stride)


def periodic_gait(speed_m_per_s: float) -> tuple[str, ...]:
    """Overrides commanding the robustness benchmark's speed case at ``speed_m_per_s`` (:func:`speed_condition`)."""
    return tuple(f"{k}={v!r}" for k, v in speed_condition(speed_m_per_s).items())


def _one(job: tuple[int, int, tuple[str, ...]]) -> dict[str, Any]:
    return one_run(*job)


def one_run(seed: int, first_seed: int, extra: tuple[str, ...]) -> dict[str, Any]:
    """The stop requested in one run; its outcome."""
    phase = (0.6180339887 * (seed - first_seed)) % 1.0
    t_stop = STOP_AT_S + STRIDE_PERIOD_S * phase
    cfg = apply_overrides(ExperimentConfig(strides=60, seed=seed), [f"stop_at_s={t_stop:.4f}", *extra])
    r = run_experiment(cfg, progress=False)
    fell_before = r.failure_time_s is not None and r.failure_time_s < t_stop
    return {
        "seed": seed,
        "stop_at_s": t_stop,
        "outcome": "fell_before_request" if fell_before else ("stopped_safely" if r.stopped else "fell_in_stop"),
        "failure_cause": r.failure_cause,
        "failure_time_s": r.failure_time_s,
        "request_to_rest_s": (r.stopped_time_s - t_stop) if r.stopped_time_s is not None else None,
        "strides_completed": r.strides_completed,
    }


def summary(runs: list[dict[str, Any]]) -> dict[str, Any]:
    kinds = ("stopped_safely", "fell_in_stop", "fell_before_request")
    counts = {k: sum(r["outcome"] == k for r in runs) for k in kinds}
    times = [r["request_to_rest_s"] for r in runs if r["request_to_rest_s"] is not None]
    return {
        "runs": len(runs),
        "alive_at_request": counts["stopped_safely"] + counts["fell_in_stop"],
        **counts,
        "request_to_rest_s_median": float(np.median(times)) if times else math.nan,
        "request_to_rest_s_worst": float(max(times)) if times else math.nan,
        "falls_in_stop": [(r["seed"], r["failure_cause"]) for r in runs if r["outcome"] == "fell_in_stop"],
    }


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--seeds", type=int, default=20, help="seeds per plant (default 20)")
    ap.add_argument("--first-seed", type=int, default=FIRST_HEADLINE_SEED, help="first seed (>= 10000)")
    ap.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    args = ap.parse_args()
    if args.workers < 1:
        ap.error(f"--workers must be >= 1 (got {args.workers})")
    if args.seeds < 1:
        ap.error(f"--seeds must be >= 1 (got {args.seeds})")
    if args.first_seed < FIRST_HEADLINE_SEED:
        ap.error(f"--first-seed {args.first_seed}: headline seeds start at {FIRST_HEADLINE_SEED} (0-999: tuning)")
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    plants = {
        "nominal": (),
        "randomized": ("randomize=true",),
        "gait 1.8 m/s": periodic_gait(1.8),
        "gait 2.0 m/s": periodic_gait(2.0),
        "speed-up 1.5 -> 1.7 m/s at 2.5 s": ("speed_changes=[[2.5, 1.7]]",),
    }
    t0 = time.perf_counter()
    out: dict[str, Any] = {"seeds": [seeds[0], seeds[-1]], "stop_at_s": f"{STOP_AT_S} + {STRIDE_PERIOD_S} x phase"}
    with (
        tqdm(total=len(plants) * len(seeds), desc="stop runs", unit="run") as bar,
        ProcessPoolExecutor(args.workers) as pool,
    ):
        for name, extra in plants.items():
            runs = []
            for r in pool.map(_one, [(s, seeds[0], extra) for s in seeds]):
                runs.append(r)
                bar.update(1)
            out[name] = {**summary(runs), "every_run": runs}
    out["wall_time_s"] = time.perf_counter() - t0
    write_results("safe_stop", out)


if __name__ == "__main__":
    main()
