"""The run log's cost per tick against its flush cadence: a synthetic log with the runner's five per-tick channels
(their field counts and shapes: truth, estimate, command, qp, sensors) written for 5000 ticks through
``RunLogWriter`` with a flush every 125 ticks (625 records, the cadence before), every 500 ticks (2500 records,
``experiment.log.FLUSH_EVERY_RECORDS``) and none before the close (the floor: the records' checks and one write).
Alternated over ``--rounds`` rounds; the medians in wall microseconds per tick.

Writes benchmarks/results/log_flush.json and prints it.  Run:  python benchmarks/bench_log_flush.py [--rounds 3]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np
from _results import write_results

from kangaroo_pin.runlog import RunLogWriter

CADENCES = {"every_125_ticks": 625, "every_500_ticks": 2500, "at_close_only": 10**9}


def log_us_per_tick(flush_every: int, ticks: int = 5000) -> float:
    """Wall microseconds per tick of writing the synthetic five-channel log (uncompressed; the close included)."""
    q, pts, contacts, volts = np.zeros(8), np.zeros((10, 3)), np.zeros(10, dtype=bool), np.zeros(3)
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        with RunLogWriter(
            Path(d) / "run.h5", {}, flush_every=flush_every, flush_interval_s=1e9, compression_level=None
        ) as w:
            for i in range(ticks):
                t = i * 0.002
                w.append("sensors", {"t_s": t, **{f"f{j}": 0.5 for j in range(20)}})
                w.append(
                    "truth",
                    {"t_s": t, "q": q, "v": q, "pitch_rad": 0.1, "com_m": volts, "contact_active": contacts,
                     "contact_points_m": pts, "in_stance": True, "energy_j": 1.0},
                )  # fmt: skip
                w.append("estimate", {"t_s": t, **{f"f{j}": 0.5 for j in range(9)}, "health": 0})
                w.append("command", {"t_s": t, "volts": volts, "a": 0.1, "b": 0.2, "c": 0.3, "d": 0.4, "stance": True})
                w.append("qp", {"t_s": t, **{f"f{j}": 0.5 for j in range(5)}, "active": "x,y", "status": "solved"})
        return (time.perf_counter() - t0) / ticks * 1e6


def main() -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    load_before = os.getloadavg()[0]
    runs: dict[str, list[float]] = {k: [] for k in CADENCES}
    for _ in range(args.rounds):
        for name, every in CADENCES.items():
            runs[name].append(log_us_per_tick(every))
    result = {
        "load_avg_1min_before": load_before,
        "rounds": args.rounds,
        "median_us_per_tick": {k: float(np.median(v)) for k, v in runs.items()},
        "runs_us_per_tick": runs,
        "load_avg_1min_after": os.getloadavg()[0],
        "note": "wall microseconds per tick of a synthetic log with the runner's five per-tick channels; a flush "
        "writes every field's pending rows (HDF5 extend and write) and fsyncs the file",
    }
    return write_results("log_flush", result)


if __name__ == "__main__":
    main()
