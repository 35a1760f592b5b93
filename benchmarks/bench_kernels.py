"""Per-call cost of the speed kernels against their readable references, measured interleaved in one run.

    python benchmarks/bench_kernels.py

Each pair runs on the same inputs, recorded from a closed-loop run (seed 0, 3 s): the belief model's pitch model
(``BeliefModel.pitch_model`` vs ``pitch_model_reference``, stance and flight ticks apart), the EKF's measurement
update (``PitchEkf._joseph`` vs ``_joseph_reference``), the sensor suite's tick (``SensorSuite.sample`` with and
without its fast path), the pitch QP (the exact solve fused with the build, ``PitchQp.solve``; the exact solve on a
built problem; OSQP on a built problem) and the plant's step (physics and sensors) with its kernels' entry points
and with numba's dispatchers (``kangaroo_pin.kernel_entry``). Figures: the best of ``rounds`` interleaved rounds
of each pair, microseconds per call (contention only adds time). Writes benchmarks/results/kernels.json with the
1-minute load average.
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

from kangaroo_pin import kernel_entry  # noqa: E402
from kangaroo_pin.control.controller import Controller, ControllerConfig  # noqa: E402
from kangaroo_pin.control.pitch_qp import PitchQp, PitchQpConfig, build_problem  # noqa: E402
from kangaroo_pin.estimation import PitchEkf  # noqa: E402
from kangaroo_pin.sim.backend_sim import SimBackend, SimConfig, default_sensor_config  # noqa: E402
from kangaroo_pin.sim.sensors import SensorSuite  # noqa: E402


def _record(seconds: float = 3.0) -> tuple[Controller, list[tuple], list[tuple], list, list[tuple], list]:
    """(controller, pitch-model calls, Joseph calls, sensor truths, QP calls, commands) of a closed-loop run."""
    backend = SimBackend(SimConfig(keep_truth_log=False))
    ctl = Controller(ControllerConfig(mode="closed-loop"))
    belief, ekf = ctl.belief, ctl.ekf
    models: list[tuple] = []
    josephs: list[tuple] = []
    qps: list[tuple] = []
    commands = []
    truths = []
    pm, jo, solve = belief.pitch_model, ekf._joseph, ctl.qp.solve

    def rec_qp(model, **kwargs):
        qps.append((model, kwargs))
        return solve(model, **kwargs)

    def rec_model(q, v, torques, stance, spring):
        models.append((q.copy(), v.copy(), torques, stance, spring))
        return pm(q, v, torques, stance, spring)

    def rec_joseph(x, P, H, y, r):
        josephs.append((x, P, H, y, r))
        return jo(x, P, H, y, r)

    belief.pitch_model = rec_model  # type: ignore[method-assign]
    ekf._joseph = rec_joseph  # type: ignore[method-assign]
    ctl.qp.solve = rec_qp  # type: ignore[method-assign]
    s = backend.reset(0)
    for _ in range(int(seconds / backend.control_period_s)):
        commands.append(ctl.step(s))
        s = backend.step(commands[-1])
        truths.append(backend.sensor_truth)
    del belief.pitch_model, ekf._joseph, ctl.qp.solve
    return ctl, models, josephs, truths, qps, commands


def run_qp(solver: str, fused: bool, calls: list[tuple]) -> Callable[[], int]:
    """The QP calls with ``solver``: through PitchQp.solve (fused: one compiled call for the exact solver), or
    build_problem then solve_problem."""

    def go() -> int:
        qp = PitchQp(PitchQpConfig(solver=solver))
        for model, kwargs in calls:
            if fused:
                qp.solve(model, **kwargs)
            else:
                qp.solve_problem(build_problem(qp.config, model, **kwargs))
        return len(calls)

    return go


def run_plant(entries: bool, commands: list) -> Callable[[], int]:
    """The plant's steps (physics and sensors) on the recorded commands, its kernels through their entry points or
    numba's dispatchers (kangaroo_pin.kernel_entry)."""

    kernel_entry.ENABLED = entries
    backend = SimBackend(SimConfig(keep_truth_log=False))
    kernel_entry.ENABLED = True

    def go() -> int:
        backend.reset(0)
        for cmd in commands:
            backend.step(cmd)
        return len(commands)

    return go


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
    ctl, models, josephs, truths, qps, commands = _record()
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
            "qp_exact_fused": run_qp("exact", True, qps),
            "qp_exact": run_qp("exact", False, qps),
            "qp_osqp": run_qp("osqp", False, qps),
            "plant_step": run_plant(True, commands),
            "plant_step_dispatch": run_plant(False, commands),
        },
        rounds,
    )
    ratios = {
        "pitch_model_stance": us["pitch_model_stance"] / us["pitch_model_reference_stance"],
        "pitch_model_flight": us["pitch_model_flight"] / us["pitch_model_reference_flight"],
        "joseph": us["joseph"] / us["joseph_reference"],
        "sensor_tick": us["sensor_tick"] / us["sensor_tick_reference"],
        "qp_exact_fused_over_osqp": us["qp_exact_fused"] / us["qp_osqp"],
        "qp_exact_over_osqp": us["qp_exact"] / us["qp_osqp"],
        "plant_step_entry_points": us["plant_step"] / us["plant_step_dispatch"],
    }
    result = {
        "us_per_call": us,
        "ratio_kernel_over_reference": ratios,
        "calls": {
            "stance": len(stance),
            "flight": len(flight),
            "joseph": len(josephs),
            "sensor_ticks": len(truths),
            "qp": len(qps),
            "plant_steps": len(commands),
        },
        "rounds": rounds,
        "load_avg_1min": [load_before, os.getloadavg()[0]],
        "note": "thread CPU time, best of the interleaved rounds, on a closed-loop run's recorded inputs",
    }
    return write_results("kernels", result)


if __name__ == "__main__":
    parse_cli(__doc__)
    main()
