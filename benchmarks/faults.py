"""The sensor-fault benchmark (issue 13): the whole fault catalogue, on synthetic data and in closed loop.

For every fault of :func:`kangaroo_pin.fault_study.fault_catalogue` (one-tick spikes of the gyro, accelerometer
and IR, moderate and extreme; stuck IMU and IR for 0.2 s and 1 s; IMU dropouts of 0.2 s and 1 s; timestamp jumps
forward and back; a duplicated sample; a gyro bias step during a dropout of both IR sensors), over ``--seeds``
seeds each:

* synthetic hopping data through the EKF: the largest pitch error after the fault starts, the largest later than
  0.5 s after it ends, the time back within 1 deg, whether ``update`` raised, the refusals by reason; and the same
  runs without a fault: false refusals (good readings refused), accuracy;
* a filter started 15-25 deg off with a confident 0.5 deg std: when it re-initialises from the IR pair and when
  it is back within 1 deg;
* closed loop on the plant (``--strides`` strides, the fault 3 s in): how many runs complete, stop safely or fall,
  and the estimate's error (a fault that takes the IMU away starts the safe stop: ``stopped_safely``; the stop on
  request is benchmarks/safe_stop.py).

Targets: no fault leaves the estimate more than 2 deg off later than 0.5 s after it ends; nothing raises; no
false refusals; no sensor fault makes the robot fall. Headline seeds start at 10,000 (nobody tuned on them).
Writes benchmarks/results/faults.json and prints it; ``--quick`` is a 2-seed smoke run that writes
benchmarks/results/faults_quick.json instead.

    python benchmarks/faults.py [--seeds 10] [--first-seed 10000] [--strides 30] [--quick]
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
from _results import write_results
from tqdm import tqdm

from kangaroo_pin.fault_study import (
    LATE_WINDOW_S,
    closed_loop_fault_run,
    fault_catalogue,
    lost_filter_recovery,
    synthetic_fault_run,
)
from kangaroo_pin.sim.synthetic_hop import HoppingConfig

SYNTHETIC_T0_S = 2.5  # into a 1 s stand + 4 s hopping run
CLOSED_LOOP_T0_S = 3.0  # about the ninth stride


def _synthetic(seeds: list[int], bar: tqdm) -> dict:
    hop = HoppingConfig(stand_s=1.0, run_s=4.0)
    free = []
    for s in seeds:
        free.append(synthetic_fault_run(None, s, hopping=hop))
        bar.update(1)
    out: dict = {
        "fault_free": {
            "runs": len(free),
            "false_refusals": int(sum(r.false_refusals for r in free)),
            "refusals": _sum_counts([r.refusals for r in free]),
            "max_error_deg": float(max(r.max_error_deg for r in free)),
            "raised": sum(bool(r.raised) for r in free),
        },
        "cases": {},
    }
    for case in fault_catalogue(SYNTHETIC_T0_S):
        rs = []
        for s in seeds:
            rs.append(synthetic_fault_run(case, s, hopping=hop))
            bar.update(1)
        rec = [r.recovery_s for r in rs]
        out["cases"][case.name] = {
            "max_error_deg": float(max(r.max_error_deg for r in rs)),
            "late_error_deg_worst": float(max(r.late_error_deg for r in rs)),
            "late_error_deg_median": float(np.median([r.late_error_deg for r in rs])),
            "recovery_s_median": float(np.median(rec)),
            "recovery_s_worst": float(max(rec)),
            "raised": sum(bool(r.raised) for r in rs),
            "lost_ticks": int(sum(r.lost_ticks for r in rs)),
            "refusals": _sum_counts([r.refusals for r in rs]),
            "meets_target": bool(all(r.late_error_deg <= 2.0 and not r.raised for r in rs)),
        }
    return out


WRONG_PITCH_DEG = (15.0, -15.0, 25.0, -25.0)


def _recovery(seeds: list[int], bar: tqdm) -> dict:
    """A filter started confidently wrong (0.5 deg std): when it re-initialises from the IR pair and is back."""
    out = {}
    for w in WRONG_PITCH_DEG:
        rs = []
        for s in seeds:
            rs.append(lost_filter_recovery(math.radians(w), s))
            bar.update(1)
        back = [r.back_within_1deg_s for r in rs]
        out[f"{w:+.0f}deg"] = {
            "reinit_s_worst": float(max(r.reinit_s for r in rs)),
            "back_within_1deg_s_median": float(np.median(back)),
            "back_within_1deg_s_worst": float(max(back)),
            "error_after_deg_worst": float(max(r.error_after_deg for r in rs)),
        }
    return out


def _closed_loop(seeds: list[int], strides: int, bar: tqdm) -> dict:
    out: dict = {}
    for case in [None, *fault_catalogue(CLOSED_LOOP_T0_S)]:
        rs = []
        for s in seeds:
            rs.append(closed_loop_fault_run(case, s, strides=strides))
            bar.update(1)
        outcomes = {k: sum(r.outcome == k for r in rs) for k in ("completed", "stopped_safely", "fell")}
        late = [r.late_error_deg for r in rs if math.isfinite(r.late_error_deg)]
        out[case.name if case else "none"] = {
            **outcomes,
            "falls": [
                {"seed": r.seed, "stride": r.strides_completed, "cause": r.failure_cause}
                for r in rs
                if r.outcome == "fell"
            ],
            "max_error_deg_worst": float(max(r.max_error_deg for r in rs)),
            "late_error_deg_worst": float(max(late)) if late else math.nan,
        }
    return out


def _sum_counts(dicts: list[dict[str, int]]) -> dict[str, int]:
    total: dict[str, int] = {}
    for d in dicts:
        for k, v in d.items():
            total[k] = total.get(k, 0) + v
    return dict(sorted(total.items()))


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--seeds", type=int, default=10, help="seeds per fault (default 10)")
    ap.add_argument("--first-seed", type=int, default=10_000, help="first seed (default 10000: untuned)")
    ap.add_argument("--strides", type=int, default=30, help="closed-loop strides per run (default 30)")
    ap.add_argument("--quick", action="store_true", help="2 seeds, 12 strides; writes faults_quick.json")
    ap.add_argument("--skip-closed-loop", action="store_true", help="the synthetic part only")
    args = ap.parse_args()
    if args.seeds < 1 or args.strides < 1:
        ap.error(f"--seeds and --strides must be >= 1 (got {args.seeds}, {args.strides})")
    n_seeds, strides = (2, 12) if args.quick else (args.seeds, args.strides)
    seeds = list(range(args.first_seed, args.first_seed + n_seeds))
    n_cases = len(fault_catalogue(0.0))
    total = n_seeds * ((n_cases + 1) * (1 if args.skip_closed_loop else 2) + len(WRONG_PITCH_DEG))
    t0 = time.perf_counter()
    with tqdm(total=total, desc="fault runs", unit="run") as bar:
        synthetic = _synthetic(seeds, bar)
        recovery = _recovery(seeds, bar)
        closed = None if args.skip_closed_loop else _closed_loop(seeds, strides, bar)
    result = {
        "seeds": seeds,
        "late_window_s": LATE_WINDOW_S,
        "synthetic": synthetic,
        "recovery_from_a_wrong_start": recovery,
        "closed_loop": {"strides": strides, "fault_at_s": CLOSED_LOOP_T0_S, "cases": closed},
        "targets": {
            "late_error_deg": 2.0,
            "synthetic_cases_meeting_target": sum(c["meets_target"] for c in synthetic["cases"].values()),
            "synthetic_cases": len(synthetic["cases"]),
            "closed_loop_cases_without_a_fall": (
                sum(c["fell"] == 0 for c in closed.values()) if closed is not None else None
            ),
            "closed_loop_cases": len(closed) if closed is not None else None,
        },
        "wall_time_s": time.perf_counter() - t0,
    }
    write_results("faults_quick" if args.quick else "faults", result)


if __name__ == "__main__":
    main()
