"""Where the margins end: the randomized plant on untuned seeds, success and strides against each parameter.

    python benchmarks/margins.py [--draws 100] [--strides 300] [--first-seed 10000] [--bins 4]

Runs ``ExperimentConfig(randomize=True)`` (kangaroo_pin.experiment.randomize: every parameter drawn at once, with
pushes and sensor faults) on seeds first-seed .. first-seed + draws - 1, which nobody tuned on (the first seed must
be >= 10,000), one process, and writes benchmarks/results/margins.json (every draw, the success rate, the strides
completed, per parameter the success rate and the median strides in ``bins`` equal-width bins of its range, the
failure causes) and benchmarks/results/margins.png (one panel per parameter: median strides and the share of
draws completing, per bin). The parameters most correlated with the strides are the ones that limit the robot.
Prints the table. The defaults take about 10 minutes on one core while the controller fails within a few strides (the
figure, docs/robustness.md).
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

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from scipy.stats import spearmanr  # noqa: E402
from tqdm import tqdm  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import RESULTS  # noqa: E402
from randomized_baseline import binned, cause_of, one_draw  # noqa: E402

from kangaroo_pin.experiment.randomize import RANDOMIZED_RANGES  # noqa: E402

FIRST_HEADLINE_SEED = 10_000
"""Headline figures come from seeds nobody tuned on (tuning uses 0-999)."""


def rank_correlations(runs: list[dict[str, Any]]) -> dict[str, dict[str, float]]:
    """Per parameter, Spearman's rank correlation of its drawn value with the strides completed, and its p-value
    (every parameter is drawn independently, so each is the parameter's own effect averaged over the others)."""
    strides = [r["strides_completed"] for r in runs]
    out = {}
    for r in RANDOMIZED_RANGES:
        values = [run["params"][r.field] for run in runs]
        if len(set(values)) < 3 or len(set(strides)) < 2:
            out[r.field] = {"rho": math.nan, "p": math.nan}
            continue
        rho, p = spearmanr(values, strides)
        out[r.field] = {"rho": float(rho), "p": float(p)}
    return out


def figure(result: dict[str, Any], path: Path) -> None:
    """One panel per parameter: median strides per bin (bars) and the share of draws completing (line)."""
    rows = list(result["per_parameter"].values())
    n_cols = 5
    n_rows = math.ceil(len(rows) / n_cols)
    fig, axes = plt.subplots(n_rows, n_cols, figsize=(3.2 * n_cols, 2.4 * n_rows), squeeze=False)
    top = max((b["median_strides"] or 0) for r in rows for b in r["bins"]) or 1
    for ax, (field, row) in zip(axes.flat, result["per_parameter"].items()):
        centres = [0.5 * (b["low"] + b["high"]) for b in row["bins"]]
        width = 0.8 * (row["bins"][0]["high"] - row["bins"][0]["low"])
        ax.bar(centres, [b["median_strides"] or 0 for b in row["bins"]], width=width, color="tab:blue")
        ax.set_ylim(0, 1.15 * top)
        rho = result["rank_correlation_with_strides"][field]["rho"]
        ax.set_title(f"{row['label']} (rho {rho:+.2f})", fontsize=8)
        ax.tick_params(labelsize=7)
        share = ax.twinx()
        share.plot(centres, [b["completed"] / b["runs"] if b["runs"] else math.nan for b in row["bins"]], "o-", c="k")
        share.set_ylim(0, 1.05)
        share.tick_params(labelsize=7)
    for ax in list(axes.flat)[len(rows) :]:
        ax.axis("off")
    fig.suptitle(
        f"randomized plant, seeds {result['seeds'][0]}-{result['seeds'][1]}: median strides per bin (bars, left) and"
        f" share completing {result['strides']} strides (line, right)",
        fontsize=10,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def print_table(result: dict[str, Any]) -> None:
    runs = result["runs"]
    strides = sorted(r["strides_completed"] for r in runs)
    print(
        f"\nrandomized plant: {result['completed']} / {len(runs)} draws completed {result['strides']} strides; "
        f"strides completed min {strides[0]}, median {strides[len(strides) // 2]}, max {strides[-1]}"
    )
    print("\nper parameter, strongest rank correlation with the strides first; per bin: done/runs (median strides)")
    corr = result["rank_correlation_with_strides"]
    for field in sorted(corr, key=lambda f: -abs(corr[f]["rho"]) if math.isfinite(corr[f]["rho"]) else 0.0):
        row = result["per_parameter"][field]
        cells = "  ".join(
            f"[{b['low']:.3g}, {b['high']:.3g}): {b['completed']}/{b['runs']} ({b['median_strides']})"
            for b in row["bins"]
        )
        c = corr[field]
        print(f"  {row['label']:<46} rho {c['rho']:+.2f} (p {c['p']:.2g})  {cells}")
    print("\nfailure causes:", ", ".join(f"{c} ({k})" for c, k in result["failure_causes"].items()))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--draws", type=int, default=100, help="draws (seeds) to run (default 100)")
    ap.add_argument("--strides", type=int, default=300, help="strides asked per run (default 300)")
    ap.add_argument("--first-seed", type=int, default=FIRST_HEADLINE_SEED, help="first seed (>= 10000)")
    ap.add_argument("--bins", type=int, default=4, help="bins per parameter range (default 4)")
    ap.add_argument("--out", type=Path, default=RESULTS / "margins.json")
    args = ap.parse_args(argv)
    if args.draws < 1 or args.strides < 1 or args.bins < 1:
        ap.error("--draws, --strides and --bins must be positive")
    if args.first_seed < FIRST_HEADLINE_SEED:
        ap.error(f"--first-seed {args.first_seed}: headline seeds start at {FIRST_HEADLINE_SEED} (0-999: tuning)")
    seeds = range(args.first_seed, args.first_seed + args.draws)
    t0 = time.perf_counter()
    runs = [one_draw(s, args.strides, "closed-loop") for s in tqdm(seeds, desc="draws", file=sys.stderr)]
    result: dict[str, Any] = {
        "strides": args.strides,
        "seeds": [seeds[0], seeds[-1]],
        "draws": len(runs),
        "completed": sum(r["completed"] for r in runs),
        "stopped_safely": sum(bool(r.get("stopped")) for r in runs),
        "per_parameter": {r.field: {"label": r.label, "bins": binned(runs, r, args.bins)} for r in RANDOMIZED_RANGES},
        "rank_correlation_with_strides": rank_correlations(runs),
        "failure_causes": dict(Counter(cause_of(r) for r in runs if not r["completed"]).most_common()),
        "runs": runs,
        "wall_time_s": time.perf_counter() - t0,
        "machine": platform.platform(),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(result, indent=2))
    tmp.replace(args.out)  # a run killed half-way leaves the last complete result in place
    figure(result, args.out.with_suffix(".png"))
    print_table(result)
    print(f"\nwrote {args.out} and {args.out.with_suffix('.png')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
