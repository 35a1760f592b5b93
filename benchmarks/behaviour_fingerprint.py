"""Behaviour fingerprint: every headline case on a few seeds and strides, the summaries' figures, for refactors.

    python benchmarks/behaviour_fingerprint.py [--seeds 5] [--strides 30] [--workers 2] [--against FILE]

A change that must not change behaviour (a restructure, a speed-up) runs this before and after: the figures of each
run (strides, failure cause and time, pitch RMS and maximum, estimate error, forward speed, QP solves and failures)
must agree exactly, or within a tolerance the change states. Wall-clock figures are left out. Writes
benchmarks/results/behaviour_fingerprint.json and prints a one-line verdict per differing run; with ``--against``
it compares with an earlier fingerprint file and exits 1 when any run differs.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import write_results  # noqa: E402
from headline import CASES, case_config  # noqa: E402

from kangaroo_pin.experiment import run_experiment  # noqa: E402

FIGURES = (
    "strides_completed",
    "completed",
    "failure_cause",
    "failure_time_s",
    "pitch_rms_deg",
    "pitch_max_deg",
    "estimate_rms_error_deg",
    "forward_speed_m_per_s",
    "qp_failures",
    "qp_solves",
    "sim_time_s",
)


def one(job: tuple[str, int, int]) -> dict[str, Any]:
    case, seed, strides = job
    s = run_experiment(case_config(case, seed, strides), None, progress=False).summary()
    return {"case": case, "seed": seed, **{k: s[k] for k in FIGURES}}


def differences(a: list[dict[str, Any]], b: list[dict[str, Any]]) -> list[str]:
    """One line per run whose figures differ between fingerprints ``a`` and ``b`` (NaN equals NaN)."""

    def same(x: Any, y: Any) -> bool:
        return x == y or (isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y))

    keyed = {(r["case"], r["seed"]): r for r in b}
    out = []
    for r in a:
        other = keyed.get((r["case"], r["seed"]))
        if other is None:
            out.append(f"{r['case']} seed {r['seed']}: missing")
            continue
        bad = [f"{k} {r[k]!r} -> {other[k]!r}" for k in FIGURES if not same(r[k], other[k])]
        if bad:
            out.append(f"{r['case']} seed {r['seed']}: " + "; ".join(bad))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5, help="seeds 0..N-1 per case (default 5)")
    ap.add_argument("--strides", type=int, default=30, help="strides asked per run (default 30)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--against", type=Path, default=None, help="an earlier fingerprint JSON to compare with")
    args = ap.parse_args(argv)
    if args.seeds < 1 or args.strides < 1 or args.workers < 1:
        ap.error("--seeds, --strides and --workers must be positive")
    earlier = None
    if args.against is not None:
        try:
            earlier = json.loads(args.against.read_text())["runs"]
        except (OSError, ValueError, KeyError, TypeError) as exc:
            ap.error(f"--against {args.against}: not a fingerprint file written by this script ({exc})")
    jobs = [(case, seed, args.strides) for case in CASES for seed in range(args.seeds)]
    with ProcessPoolExecutor(args.workers) as ex:
        runs = list(tqdm(ex.map(one, jobs), total=len(jobs), desc="fingerprint runs", file=sys.stderr))
    result = {"seeds": args.seeds, "strides": args.strides, "figures": list(FIGURES), "runs": runs}
    if earlier is None:
        write_results("behaviour_fingerprint", result)
        return 0
    diff = differences(earlier, runs)
    print(f"{len(runs) - len(diff)}/{len(runs)} runs identical in every figure")
    for line in diff:
        print(line)
    return 1 if diff else 0


if __name__ == "__main__":
    sys.exit(main())
