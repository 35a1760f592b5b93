"""The randomized plant against the current controller: success rate, per-parameter pass rate, failure causes.

    python benchmarks/randomized_baseline.py [--draws 30] [--strides 100] [--first-seed 0] [--bins 3] [--mode M]
                                             [--single-seeds 1] [--single-strides 100]

Runs ``ExperimentConfig(randomize=True)`` on seeds first-seed .. first-seed + draws - 1 (one draw of the
randomized plant each, kangaroo_pin.experiment.randomize; tuning seeds, 0-999 only), one process, and writes
benchmarks/results/randomized_baseline.json: every draw's parameters, strides, failure cause and time, pitch RMS;
the success rate (all strides completed); per randomized parameter the success rate and the median strides in
``bins`` equal-width bins of its range; the failure causes. Then, one at a time, each randomized parameter at
either end of its range with everything else nominal (and the 1 N s pushes, the sensor faults alone), on seeds
0 .. single-seeds - 1: which parameter alone breaks the controller. The defaults take about 10 minutes on one
core.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Any

from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import RESULTS  # noqa: E402

from kangaroo_pin.config_io import apply_overrides  # noqa: E402
from kangaroo_pin.experiment import ExperimentConfig, run_experiment  # noqa: E402
from kangaroo_pin.experiment.randomize import RANDOMIZED_RANGES, RandomizedRange, draw_plant  # noqa: E402

TUNING_SEEDS = range(0, 1000)
"""The seeds this baseline may use (tuning discipline: headline figures come from seeds >= 10,000)."""


def one_draw(seed: int, strides: int, mode: str) -> dict[str, Any]:
    """Run the draw of ``seed``; its parameters (in the tables' units) and the run's figures."""
    cfg = apply_overrides(ExperimentConfig(strides=strides, seed=seed, randomize=True), {"controller.mode": mode})
    plant, dist = draw_plant(seed)
    s = run_experiment(cfg, None, progress=False).summary()
    return {
        "seed": seed,
        "params": {r.field: getattr(plant, r.field) * r.shown for r in RANDOMIZED_RANGES},
        "push_impulse_ns": dist.push_impulse_ns,
        "completed": bool(s["completed"]),
        "strides_completed": s["strides_completed"],
        "failure_cause": s["failure_cause"],
        "failure_time_s": s["failure_time_s"],
        "stopped": s["stopped"],
        "pitch_rms_deg": s["pitch_rms_deg"],
        "forward_speed_m_per_s": s["forward_speed_m_per_s"],
    }


def binned(runs: list[dict[str, Any]], r: RandomizedRange, n_bins: int) -> list[dict[str, Any]]:
    """Success counts of the runs in ``n_bins`` equal-width bins of r's range (the tables' units)."""
    lo, hi = r.low * r.shown, r.high * r.shown
    lo, hi = min(lo, hi), max(lo, hi)
    out = []
    for b in range(n_bins):
        a, z = lo + (hi - lo) * b / n_bins, lo + (hi - lo) * (b + 1) / n_bins
        inside = [x for x in runs if a <= x["params"][r.field] < z or (b == n_bins - 1 and x["params"][r.field] == z)]
        ok = sum(x["completed"] for x in inside)
        strides = sorted(x["strides_completed"] for x in inside)
        median = strides[len(strides) // 2] if strides else None
        out.append({"low": a, "high": z, "runs": len(inside), "completed": ok, "median_strides": median})
    return out


def single_cases() -> list[tuple[str, dict[str, Any], float]]:
    """(name, ExperimentConfig overrides, value in the tables' units) of the one-at-a-time cases."""
    cases = []
    for r in RANDOMIZED_RANGES:
        for end in (r.low, r.high):
            cases.append((r.field, {f"plant.{r.field}": end}, end * r.shown))
    cases.append(("pushes", {"disturbances.pushes": True, "disturbances.push_impulse_ns": 1.0}, 1.0))
    cases.append(("sensor_faults", {"disturbances.sensor_faults": True}, 1.0))
    return cases


def one_single(case: tuple[str, dict[str, Any], float], seed: int, strides: int, mode: str) -> dict[str, Any]:
    name, overrides, shown = case
    cfg = apply_overrides(ExperimentConfig(strides=strides, seed=seed), {"controller.mode": mode, **overrides})
    s = run_experiment(cfg, None, progress=False).summary()
    return {
        "parameter": name,
        "value": shown,
        "seed": seed,
        "completed": bool(s["completed"]),
        "strides_completed": s["strides_completed"],
        "failure_cause": s["failure_cause"],
        "pitch_rms_deg": s["pitch_rms_deg"],
        "forward_speed_m_per_s": s["forward_speed_m_per_s"],
    }


def cause_of(run: dict[str, Any]) -> str:
    cause = run["failure_cause"] or "none"
    return cause.split(" (")[0]  # "body pitch beyond 45 deg (45.5 deg)" -> one cause


def print_report(result: dict[str, Any]) -> None:
    runs = result["runs"]
    n, ok = len(runs), sum(r["completed"] for r in runs)
    strides = sorted(r["strides_completed"] for r in runs)
    print(f"\nrandomized plant, {result['mode']}: {ok} / {n} draws completed {result['strides']} strides")
    print(f"strides completed: min {strides[0]}, median {strides[len(strides) // 2]}, max {strides[-1]}")
    print("\nper parameter, runs completing / runs (median strides) in each bin of its range:")
    for row in result["per_parameter"].values():
        cells = "  ".join(
            f"[{b['low']:.3g}, {b['high']:.3g}): {b['completed']}/{b['runs']} ({b['median_strides']})"
            for b in row["bins"]
        )
        print(f"  {row['label']:<46} {cells}")
    print(f"\none at a time (everything else nominal), {result['single_strides']} strides:")
    for r in result["single"]:
        print(
            f"  {r['parameter']:<28} {r['value']:>8.4g}  seed {r['seed']}: {r['strides_completed']:>4} strides, "
            f"pitch RMS {r['pitch_rms_deg']:.2f} deg, {r['failure_cause'] or 'completed'}"
        )
    print("\nfailure causes:", ", ".join(f"{c} ({k})" for c, k in result["failure_causes"].items()))
    for r in runs:
        if not r["completed"]:
            t = r["failure_time_s"]
            print(
                f"  seed {r['seed']}: {r['strides_completed']} strides, {r['failure_cause']}"
                + (f" at {t:.2f} s" if t is not None and not math.isnan(t) else "")
            )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--draws", type=int, default=30, help="draws (seeds) to run (default 30)")
    ap.add_argument("--strides", type=int, default=100, help="strides asked per run (default 100)")
    ap.add_argument("--first-seed", type=int, default=0, help="first seed (default 0; seeds must stay within 0-999)")
    ap.add_argument("--bins", type=int, default=3, help="bins per parameter range (default 3)")
    ap.add_argument("--mode", default="closed-loop", help="controller mode (default closed-loop)")
    ap.add_argument("--single-seeds", type=int, default=1, help="seeds per one-at-a-time case (default 1; 0: none)")
    ap.add_argument("--single-strides", type=int, default=100, help="strides per one-at-a-time case (default 100)")
    ap.add_argument("--out", type=Path, default=RESULTS / "randomized_baseline.json")
    args = ap.parse_args(argv)
    seeds = range(args.first_seed, args.first_seed + args.draws)
    if args.draws < 1 or args.strides < 1 or args.bins < 1:
        ap.error("--draws, --strides and --bins must be positive")
    if seeds[0] not in TUNING_SEEDS or seeds[-1] not in TUNING_SEEDS:
        ap.error(f"seeds {seeds[0]}-{seeds[-1]}: a baseline for tuning uses seeds 0-999 only")
    t0 = time.perf_counter()
    runs = [one_draw(s, args.strides, args.mode) for s in tqdm(seeds, desc="draws", file=sys.stderr)]
    jobs = [(case, seed) for case in single_cases() for seed in range(args.single_seeds)]
    single = [
        one_single(case, seed, args.single_strides, args.mode)
        for case, seed in tqdm(jobs, desc="one at a time", file=sys.stderr)
    ]
    result: dict[str, Any] = {
        "mode": args.mode,
        "strides": args.strides,
        "seeds": [seeds[0], seeds[-1]],
        "completed": sum(r["completed"] for r in runs),
        "draws": len(runs),
        "per_parameter": {r.field: {"label": r.label, "bins": binned(runs, r, args.bins)} for r in RANDOMIZED_RANGES},
        "failure_causes": dict(Counter(cause_of(r) for r in runs if not r["completed"]).most_common()),
        "runs": runs,
        "single_strides": args.single_strides,
        "single": single,
        "wall_time_s": time.perf_counter() - t0,
        "machine": platform.platform(),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2))
    print_report(result)
    print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
