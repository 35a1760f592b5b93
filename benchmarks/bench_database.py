"""Benchmark the gait database: conditions built per second, the default build's wall time, microseconds per lookup.

Writes benchmarks/results/database.json and prints it. Target (issue 4): the default database (>= 2,000
conditions) builds in under 2 minutes on this 2-core machine.
"""

from __future__ import annotations

import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import RESULTS, parse_cli, write_results  # noqa: E402

from kangaroo_pin.control.database import (
    Grid,
    build_database,
    default_database_path,
    load_default_database,
    save_database,
)
from kangaroo_pin.robot.conventions import PAPER_TOUCHDOWN  # noqa: E402


def time_lookups(db, mode: str, n: int = 2000) -> float:
    rng = np.random.default_rng(0)
    conds = [
        (1.4 + 0.2 * rng.random(), math.radians(40 + 6 * rng.random()), math.radians(54 + 6 * rng.random()))
        for _ in range(n)
    ]
    if mode == "exact":
        conds = [(PAPER_TOUCHDOWN.speed_m_per_s, PAPER_TOUCHDOWN.alpha_rad, PAPER_TOUCHDOWN.beta_rad)] * n
    db.lookup(*conds[0], mode)  # warm
    t0 = time.perf_counter()
    for c in conds:
        db.lookup(*c, mode)
    return (time.perf_counter() - t0) / n * 1e6


def main() -> dict:
    grid = Grid.default()
    t0 = time.perf_counter()
    db = build_database(grid, workers=2)
    build_2 = time.perf_counter() - t0
    sub = Grid.from_ranges((1.0, 2.5, 0.3), (20.0, 70.0, 10.0), (40.0, 80.0, 8.0))
    build_database(sub, workers=1)  # warm the kernels in this process
    t0 = time.perf_counter()
    build_database(sub, workers=1)
    build_1 = time.perf_counter() - t0
    tmp = RESULTS / "_bench_db.npz"
    save_database(db, tmp)
    identical = tmp.read_bytes() == default_database_path().read_bytes()
    tmp.unlink()
    shipped = load_default_database()
    ok = shipped.feasible
    res_leg = np.degrees(shipped.arrays["leg_fit_residual_rad"][ok])
    res_tail = np.degrees(shipped.arrays["tail_fit_residual_rad"][ok])
    result = {
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version(), "load_avg_1min": os.getloadavg()[0]},
        "default_grid_conditions": grid.size,
        "default_build_time_s_2_workers": build_2,
        "default_build_conditions_per_s_2_workers": grid.size / build_2,
        "target_build_time_s": 120.0,
        "single_worker_conditions_per_s": sub.size / build_1,
        "rebuild_identical_to_shipped_file": identical,
        "status_counts": shipped.status_counts(),
        "lookup_us": {m: time_lookups(shipped, m) for m in ("exact", "nearest", "interpolate")},
        "leg_fit_residual_deg_percentiles_50_95_99_max": np.percentile(res_leg, [50, 95, 99, 100]).tolist(),
        "tail_fit_residual_deg_percentiles_50_95_99_max": np.percentile(res_tail, [50, 95, 99, 100]).tolist(),
    }
    return write_results("database", result)


if __name__ == "__main__":
    parse_cli(__doc__)
    main()
