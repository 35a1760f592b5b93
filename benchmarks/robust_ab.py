"""A/B runs of controller options against the defaults on the same draws and cases, per seed.

    python benchmarks/robust_ab.py --variant NAME [--set controller.stance.x=1 ...] --block BLOCK [--block ...]
                                   [--out benchmarks/results/robust_ab.jsonl]
    python benchmarks/robust_ab.py --compare NAME [--against defaults] [--out ...]

A block is ``CASE:FIRST-LAST:STRIDES``, e.g. ``randomized:0-47:50``, ``nominal:0-4:100``, ``mass-15:0-4:100``.
Cases: ``randomized`` (``ExperimentConfig(randomize=True)``: the seed's draw of the randomized plant),
``nominal``, and the single cases of benchmarks/robustness.py (:data:`SINGLE_CASES`, the same configs). Each
run appends one JSON line (variant, case, seed, strides asked, completed strides, pitch RMS, failure cause,
the overrides), one process, runs in order; a (variant, case, seed, strides) already in the file is skipped, so
the defaults run once and every candidate is compared with them on exactly the same draws.

``--compare`` prints, per case and seed block, the strides completed in all, the runs completed, the draws where
the candidate lasted longer / shorter, the mean of log((strides + 1) / (strides_default + 1)) as a factor, and
the median pitch RMS of the runs both completed. Tuning seeds (0-999) unless ``--untuned`` (seeds from 10,000,
which nobody tunes on: measure an accepted change there once, for its headline figures).
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import RESULTS  # noqa: E402

from kangaroo_pin.config_io import apply_overrides  # noqa: E402
from kangaroo_pin.experiment import ExperimentConfig, run_experiment  # noqa: E402

#: case -> ExperimentConfig overrides by dotted name (benchmarks/robustness.py's single cases)
SINGLE_CASES: dict[str, dict[str, Any]] = {
    "nominal": {},
    "mass-15": {"plant.body_mass_scale": 0.85},
    "stiff-20": {"plant.leg_stiffness_scale": 0.8},
    "ground10": {"plant.terrain_amplitude_m": 0.01},
    "sink15": {"plant.ground_sinkage_m": 0.015},
    "push1": {"disturbances.pushes": True, "disturbances.push_impulse_ns": 1.0},
}


def parse_block(text: str) -> tuple[str, range, int]:
    """``CASE:FIRST-LAST:STRIDES`` -> (case, seeds, strides)."""
    case, seeds, strides = text.split(":")
    first, last = (int(x) for x in seeds.split("-"))
    if case != "randomized" and case not in SINGLE_CASES:
        raise SystemExit(f"unknown case {case!r}; valid: randomized, {', '.join(SINGLE_CASES)}")
    return case, range(first, last + 1), int(strides)


def parse_value(text: str) -> Any:
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def one_run(case: str, seed: int, strides: int, overrides: dict[str, Any]) -> dict[str, Any]:
    base = ExperimentConfig(strides=strides, seed=seed, randomize=(case == "randomized"))
    cfg = apply_overrides(base, {**SINGLE_CASES.get(case, {}), **overrides})
    t0 = time.perf_counter()
    s = run_experiment(cfg, None, progress=False).summary()
    return {
        "strides_completed": s["strides_completed"],
        "completed": bool(s["completed"]),
        "pitch_rms_deg": s["pitch_rms_deg"],
        "failure_cause": s["failure_cause"],
        "forward_speed_m_per_s": s["forward_speed_m_per_s"],
        "wall_s": time.perf_counter() - t0,
    }


def load(out: Path) -> list[dict[str, Any]]:
    if not out.exists():
        return []
    return [json.loads(line) for line in out.read_text().splitlines() if line.strip()]


def run_blocks(variant: str, overrides: dict[str, Any], blocks: list[str], out: Path, untuned: bool = False) -> None:
    done = {(r["variant"], r["case"], r["seed"], r["strides"]) for r in load(out)}
    for text in blocks:
        case, seeds, strides = parse_block(text)
        for seed in seeds:
            if (seed >= 1000) != untuned or 1000 <= seed < 10000:
                raise SystemExit("tuning seeds 0-999, or with --untuned the seeds from 10,000 (a headline figure)")
            if (variant, case, seed, strides) in done:
                continue
            rec = one_run(case, seed, strides, overrides)
            row = {"variant": variant, "case": case, "seed": seed, "strides": strides, "overrides": overrides, **rec}
            with out.open("a") as f:
                f.write(json.dumps(row) + "\n")
            print(f"{variant} {case} seed {seed}: {rec['strides_completed']} strides, {rec['pitch_rms_deg']:.2f} deg")


def compare(variant: str, against: str, out: Path, seeds: range | None = None) -> None:
    rows = [r for r in load(out) if seeds is None or r["seed"] in seeds]
    idx = {(r["variant"], r["case"], r["seed"], r["strides"]): r for r in rows}
    groups: dict[tuple[str, int], list[tuple[dict, dict]]] = {}
    for (v, case, seed, strides), r in idx.items():
        base = idx.get((against, case, seed, strides))
        if v == variant and base is not None:
            groups.setdefault((case, strides), []).append((base, r))
    for (case, strides), pairs in sorted(groups.items()):
        pairs.sort(key=lambda p: p[0]["seed"])
        sb = sum(b["strides_completed"] for b, _ in pairs)
        sc = sum(c["strides_completed"] for _, c in pairs)
        longer = sum(c["strides_completed"] > b["strides_completed"] for b, c in pairs)
        shorter = sum(c["strides_completed"] < b["strides_completed"] for b, c in pairs)
        fac = math.exp(
            statistics.fmean(math.log((c["strides_completed"] + 1) / (b["strides_completed"] + 1)) for b, c in pairs)
        )
        okb, okc = sum(b["completed"] for b, _ in pairs), sum(c["completed"] for _, c in pairs)
        both = [(b["pitch_rms_deg"], c["pitch_rms_deg"]) for b, c in pairs if b["completed"] and c["completed"]]
        rms = (
            f"pitch RMS (both completed) {statistics.median(x for x, _ in both):.2f} -> "
            f"{statistics.median(y for _, y in both):.2f} deg"
            if both
            else ""
        )
        seeds = f"{pairs[0][0]['seed']}-{pairs[-1][0]['seed']}"
        print(
            f"{case:10s} seeds {seeds:7s} x{strides}: strides {sb} -> {sc}, completed {okb} -> {okc}, "
            f"longer/shorter {longer}/{shorter}, factor {fac:.2f}  {rms}"
        )
        print("   per seed: " + " ".join(f"{b['strides_completed']}/{c['strides_completed']}" for b, c in pairs))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variant", default="defaults")
    ap.add_argument("--set", action="append", default=[], help="dotted ExperimentConfig field=value (JSON value)")
    ap.add_argument("--block", action="append", default=[], help="CASE:FIRST-LAST:STRIDES")
    ap.add_argument("--compare", default=None, help="variant to compare with --against")
    ap.add_argument("--against", default="defaults")
    ap.add_argument("--seeds", default=None, help="compare only seeds FIRST-LAST")
    ap.add_argument("--untuned", action="store_true", help="measure on seeds from 10,000 (once, for a headline)")
    ap.add_argument("--out", type=Path, default=RESULTS / "robust_ab.jsonl")
    args = ap.parse_args(argv)
    if args.compare:
        seeds = None
        if args.seeds:
            first, last = (int(x) for x in args.seeds.split("-"))
            seeds = range(first, last + 1)
        compare(args.compare, args.against, args.out, seeds)
        return 0
    overrides = {k: parse_value(v) for k, v in (s.split("=", 1) for s in args.set)}
    run_blocks(args.variant, overrides, args.block, args.out, args.untuned)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
