"""Behaviour fingerprint: every headline case on a few seeds and strides, the summaries' figures, for refactors.

    python benchmarks/behaviour_fingerprint.py [--seeds 5] [--strides 30] [--workers 2] [--out FILE]
        [--against FILE | --statistical FILE]

A change that must not change behaviour runs this before and after. Two criteria (docs/speed.md, "Equivalence"):

* bit for bit (``--against``): the figures of each run (strides, failure cause and time, pitch RMS and maximum,
  estimate error, forward speed, QP solves and failures) must agree exactly; one line per differing run, exit 1
  when any differs. For restructures that keep every floating-point operation;
* statistical (``--statistical``): for changes that move rounding (a compiled kernel equal to its reference within
  a stated tolerance per call). The closed loop is chaotic: such a change moves stride timings after 10-30
  strides, so runs are compared as samples, case by case: completions and failure causes, and the medians of pitch
  RMS and forward speed against their seed-to-seed spread (:func:`statistical_comparison`). Exit 1 when a case is
  flagged.

Wall-clock figures are left out. Writes benchmarks/results/behaviour_fingerprint.json (or ``--out``) when run
without a comparison, and with one also the comparison's JSON beside it (``--out``, if given).
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
from collections import Counter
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


#: a median differs beyond the seed-to-seed spread when it is more than this many standard errors from the other
SPREAD_SIGMAS = 3.0
#: a completion count differs beyond the spread when it moved by more than this many binomial standard deviations
COMPLETION_SIGMAS = 2.0
#: the figures compared by their medians
MEDIAN_FIGURES = ("pitch_rms_deg", "forward_speed_m_per_s")


def _median_and_se(values: list[float]) -> tuple[float, float]:
    """The median of ``values`` and its standard error from their seed-to-seed spread (1.2533 s / sqrt(n), s the
    sample standard deviation: the large-sample figure for a normal population; 0 for fewer than 2 values)."""
    finite = [v for v in values if isinstance(v, float) and math.isfinite(v)]
    if not finite:
        return math.nan, math.nan
    if len(finite) < 2:
        return finite[0], 0.0
    return statistics.median(finite), 1.2533 * statistics.stdev(finite) / math.sqrt(len(finite))


def _causes(runs: list[dict[str, Any]]) -> dict[str, int]:
    return dict(Counter(str(r["failure_cause"]) for r in runs if not r["completed"]))


def statistical_comparison(before: list[dict[str, Any]], after: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per case: runs, completions and failure causes before and after, and each of :data:`MEDIAN_FIGURES`'
    median before and after with the standard error of their difference; ``flags`` says what changed beyond the
    spread.

    Completions are flagged when the completion rates differ by more than :data:`COMPLETION_SIGMAS` binomial
    standard deviations of a difference of two counts at the pooled rate, and at all when every run before
    completed, or every run failed (a spread of zero: one lost completion of ten is flagged); a median when it
    moved by more than :data:`SPREAD_SIGMAS`
    standard errors of the difference of two medians (each 1.2533 s / sqrt(n) from its own runs' spread s), or
    at all when both sides' spreads are zero."""
    out = []
    cases = list(dict.fromkeys(r["case"] for r in before))
    for case in cases:
        a = [r for r in before if r["case"] == case]
        b = [r for r in after if r["case"] == case]
        row: dict[str, Any] = {"case": case, "runs": [len(a), len(b)], "flags": []}
        ca, cb = sum(bool(r["completed"]) for r in a), sum(bool(r["completed"]) for r in b)
        row["completed"] = [ca, cb]
        row["failure_causes"] = [_causes(x) for x in (a, b)]
        row["qp_failures"] = [sum(int(r["qp_failures"]) for r in x) for x in (a, b)]
        n = max(len(a), len(b), 1)
        p = (ca + cb) / max(len(a) + len(b), 1)
        sd = math.sqrt(2.0 * n * p * (1.0 - p))
        ra, rb = ca / max(len(a), 1), cb / max(len(b), 1)
        if (ra != rb and ra in (0.0, 1.0)) or abs(ra - rb) * n > COMPLETION_SIGMAS * sd:
            row["flags"].append(f"completed {ca}/{len(a)} -> {cb}/{len(b)}")
        for fig in MEDIAN_FIGURES:
            (ma, sa), (mb, sb) = _median_and_se([r[fig] for r in a]), _median_and_se([r[fig] for r in b])
            se = math.hypot(sa, sb)
            row[fig] = {"median": [ma, mb], "se_of_difference": se}
            if math.isfinite(ma) != math.isfinite(mb) or abs(mb - ma) > SPREAD_SIGMAS * se:
                row["flags"].append(f"median {fig} {ma:.4g} -> {mb:.4g} (se {se:.2g})")
        out.append(row)
    return out


def statistical_report(rows: list[dict[str, Any]]) -> str:
    """The comparison as a table, one line per case."""
    lines = [f"{'case':34s} {'completed':>11s} {'pitch RMS [deg] median':>30s} {'speed [m/s] median':>28s}  flags"]
    for r in rows:
        pr, sp = r["pitch_rms_deg"], r["forward_speed_m_per_s"]
        lines.append(
            f"{r['case']:34s} {r['completed'][0]:>4d} -> {r['completed'][1]:<4d} "
            f"{pr['median'][0]:9.4f} -> {pr['median'][1]:<8.4f} (se {pr['se_of_difference']:.3f}) "
            f"{sp['median'][0]:7.4f} -> {sp['median'][1]:<7.4f} (se {sp['se_of_difference']:.3f})  "
            + ("; ".join(r["flags"]) if r["flags"] else "-")
        )
    flagged = sum(bool(r["flags"]) for r in rows)
    lines.append(f"{len(rows) - flagged}/{len(rows)} cases within the seed-to-seed spread")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5, help="seeds 0..N-1 per case (default 5)")
    ap.add_argument("--strides", type=int, default=30, help="strides asked per run (default 30)")
    ap.add_argument("--workers", type=int, default=2)
    how = ap.add_mutually_exclusive_group()
    how.add_argument("--against", type=Path, default=None, help="an earlier fingerprint JSON: compare bit for bit")
    how.add_argument("--statistical", type=Path, default=None, help="an earlier fingerprint: compare statistically")
    ap.add_argument("--out", type=Path, default=None, help="write the fingerprint (or the comparison) here instead")
    ap.add_argument("--from-file", type=Path, default=None, help="compare this fingerprint JSON instead of running")
    args = ap.parse_args(argv)
    if args.seeds < 1 or args.strides < 1 or args.workers < 1:
        ap.error("--seeds, --strides and --workers must be positive")
    earlier = None
    earlier_path = args.against or args.statistical
    if earlier_path is not None:
        earlier = _read_runs(ap, earlier_path)
    if args.from_file is not None:
        if earlier is None:
            ap.error("--from-file needs --against or --statistical")
        return _compare(args, earlier, _read_runs(ap, args.from_file))
    jobs = [(case, seed, args.strides) for case in CASES for seed in range(args.seeds)]
    with ProcessPoolExecutor(args.workers) as ex:
        runs = list(tqdm(ex.map(one, jobs), total=len(jobs), desc="fingerprint runs", file=sys.stderr))
    result = {"seeds": args.seeds, "strides": args.strides, "figures": list(FIGURES), "runs": runs}
    if earlier is None:
        if args.out is not None:
            args.out.write_text(json.dumps(result, indent=2))
        else:
            write_results("behaviour_fingerprint", result)
        return 0
    return _compare(args, earlier, runs)


def _read_runs(ap: argparse.ArgumentParser, path: Path) -> list[dict[str, Any]]:
    try:
        return json.loads(path.read_text())["runs"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        ap.error(f"{path}: not a fingerprint file written by this script ({exc})")


def _compare(args: argparse.Namespace, earlier: list[dict[str, Any]], runs: list[dict[str, Any]]) -> int:
    if args.statistical is not None:
        rows = statistical_comparison(earlier, runs)
        print(statistical_report(rows))
        if args.out is not None:
            sigmas = {"spread_sigmas": SPREAD_SIGMAS, "completion_sigmas": COMPLETION_SIGMAS}
            args.out.write_text(json.dumps({"cases": rows, **sigmas, "runs": runs}, indent=2))
        return 1 if any(r["flags"] for r in rows) else 0
    diff = differences(earlier, runs)
    print(f"{len(earlier) - len(diff)}/{len(earlier)} runs identical in every figure")
    for line in diff:
        print(line)
    return 1 if diff else 0


if __name__ == "__main__":
    sys.exit(main())
