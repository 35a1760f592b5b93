"""A logged experiment's memory does not grow with its length: a run three times as long peaks at the same traced
memory and leaves the same behind, so nothing is kept per tick (the log's rows go to the file at each flush). Both
runs are longer than the log's flush window (:data:`~kangaroo_pin.experiment.log.FLUSH_EVERY_RECORDS`, five records
a tick), so both have reached the window's full pending rows. Measured with tracemalloc (Python allocations, numpy's
included); no timing."""

from __future__ import annotations

import gc
import tracemalloc
from pathlib import Path

from kangaroo_pin.experiment import ExperimentConfig, run_experiment
from kangaroo_pin.experiment.log import FLUSH_EVERY_RECORDS

PER_TICK_BYTES = 100  # a record of a few floats kept per tick would exceed this
TICK_S = 0.002
RECORDS_PER_TICK = 5  # command, estimate, qp, sensors, truth
FLUSH_WINDOW_S = FLUSH_EVERY_RECORDS / RECORDS_PER_TICK * TICK_S  # simulated time between flushes (1 s)
SHORT_TICKS = round(1.2 * FLUSH_WINDOW_S / TICK_S)


def _traced(tmp_path: Path, seconds: float) -> tuple[int, int]:
    """(retained after the run, peak during it) [bytes] of a logged closed-loop run of ``seconds`` [s]."""
    gc.collect()
    tracemalloc.start()
    try:
        r = run_experiment(
            ExperimentConfig(strides=100, seed=0, max_time_s=seconds), tmp_path / f"run_{seconds}", progress=False
        )
        assert r.sim_time_s == seconds  # the robot kept hopping: both runs log every tick
        del r
        gc.collect()
        retained, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    return retained, peak


def test_logged_run_memory_is_flat_with_run_length(tmp_path: Path) -> None:
    run_experiment(ExperimentConfig(strides=2, seed=0, max_time_s=0.3), tmp_path / "warm", progress=False)
    short_retained, short_peak = _traced(tmp_path, round(SHORT_TICKS * TICK_S, 6))
    long_retained, long_peak = _traced(tmp_path, round(3 * SHORT_TICKS * TICK_S, 6))
    extra_ticks = 2 * SHORT_TICKS
    assert long_peak - short_peak < PER_TICK_BYTES * extra_ticks
    assert long_retained - short_retained < PER_TICK_BYTES * extra_ticks
