"""Per-call cost of the speed kernels against their readable references, measured interleaved in one run.

    python benchmarks/bench_kernels.py

Each pair runs on the same inputs, recorded from a closed-loop run (seed 0, 3 s): the belief model's pitch model
(``BeliefModel.pitch_model`` vs ``pitch_model_reference``, stance and flight ticks apart), the EKF's measurement
update (``PitchEkf._joseph`` vs ``_joseph_reference``) and the sensor suite's tick (``SensorSuite.sample`` with and
without its fast path). Figures: the best of ``rounds`` interleaved rounds of each pair, microseconds per call
(contention only adds time). Writes benchmarks/results/kernels.json with the 1-minute load average.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import parse_cli, write_results  # noqa: E402

from kangaroo_pin.control.controller import Controller, ControllerConfig  # noqa: E402
from kangaroo_pin.estimation import PitchEkf  # noqa: E402
from kangaroo_pin.sim.backend_sim import SimBackend, SimConfig, default_sensor_config  # noqa: E402
from kangaroo_pin.sim.sensors import SensorSuite  # noqa: E402


def _record(seconds: float = 3.0) -> tuple[Controller, list[tuple], list[tuple], list]:
    """(controller, pitch-model calls, Joseph calls, sensor truths) of a closed-loop run."""
    backend = SimBackend(SimConfig(keep_truth_log=False))
    ctl = Controller(ControllerConfig(mode="closed-loop"))
    belief, ekf = ctl.belief, ctl.ekf
    models: list[tuple] = []
    josephs: list[tuple] = []
    truths = []
    pm, jo = belief.pitch_model, ekf._joseph

    def rec_model(q, v, torques, stance, spring):
        models.append((q.copy(), v.copy(), torques, stance, spring))
        return pm(q, v, torques, stance, spring)

    def rec_joseph(x, P, H, y, r):
        josephs.append((x, P, H, y, r))
        return jo(x, P, H, y, r)

    belief.pitch_model = rec_model  # type: ignore[method-assign]
    ekf._joseph = rec_joseph  # type: ignore[method-assign]
    s = backend.reset(0)
    for _ in range(int(seconds / backend.control_period_s)):
        s = backend.step(ctl.step(s))
        truths.append(backend.sensor_truth)
    del belief.pitch_model, ekf._joseph
    return ctl, models, josephs, truths


def _best_interleaved(pairs: dict[str, Callable[[], int]], rounds: int) -> dict[str, float]:
    """Best microseconds per call of each callable (it runs its calls and returns how many) over ``rounds``."""
    best = dict.fromkeys(pairs, np.inf)
    for _ in range(rounds):
        for name, fn in pairs.items():
            c0 = time.thread_time()
            n = fn()
            best[name] = min(best[name], (time.thread_time() - c0) / n * 1e6)
    return best


def main(rounds: int = 7) -> dict:
    load_before = os.getloadavg()[0]
    ctl, models, josephs, truths = _record()
    belief, ekf = ctl.belief, ctl.ekf
    stance = [c for c in models if c[3]]
    flight = [c for c in models if not c[3]]

    def run_models(fn: Callable, calls: list[tuple]) -> Callable[[], int]:
        def go() -> int:
            for q, v, tq, st, sp in calls:
                fn(q, v.copy(), tq, st, sp)
            return len(calls)

        return go

    def run_joseph(fn: Callable) -> Callable[[], int]:
        def go() -> int:
            for x, P, H, y, r in josephs:
                fn(x, P, H, y, r)
            return len(josephs)

        return go

    def run_sensors(fast: bool) -> Callable[[], int]:
        def go() -> int:
            suite = SensorSuite(default_sensor_config(), np.random.default_rng(5))
            suite.use_fast_path = fast
            for tr in truths:
                suite.sample(tr)
            return len(truths)

        return go

    us = _best_interleaved(
        {
            "pitch_model_stance": run_models(belief.pitch_model, stance),
            "pitch_model_reference_stance": run_models(belief.pitch_model_reference, stance),
            "pitch_model_flight": run_models(belief.pitch_model, flight),
            "pitch_model_reference_flight": run_models(belief.pitch_model_reference, flight),
            "joseph": run_joseph(ekf._joseph),
            "joseph_reference": run_joseph(lambda *a: PitchEkf._joseph_reference(ekf, *a)),
            "sensor_tick": run_sensors(True),
            "sensor_tick_reference": run_sensors(False),
        },
        rounds,
    )
    ratios = {
        "pitch_model_stance": us["pitch_model_stance"] / us["pitch_model_reference_stance"],
        "pitch_model_flight": us["pitch_model_flight"] / us["pitch_model_reference_flight"],
        "joseph": us["joseph"] / us["joseph_reference"],
        "sensor_tick": us["sensor_tick"] / us["sensor_tick_reference"],
    }
    result = {
        "us_per_call": us,
        "ratio_kernel_over_reference": ratios,
        "calls": {"stance": len(stance), "flight": len(flight), "joseph": len(josephs), "sensor_ticks": len(truths)},
        "rounds": rounds,
        "load_avg_1min": [load_before, os.getloadavg()[0]],
        "note": "thread CPU time, best of the interleaved rounds, on a closed-loop run's recorded inputs",
    }
    return write_results("kernels", result)


if __name__ == "__main__":
    parse_cli(__doc__)
    main()
