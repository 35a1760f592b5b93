"""Benchmark the 500 Hz controller: microseconds per tick (EKF + playback + QP + servo) against the robot's 2 ms
budget (target <= 200 us here), and the real-time factor of a whole closed-loop experiment (target >= 10x).

Writes benchmarks/results/controller.json and prints it. The per-tick figures are measured on ticks of real
closed-loop runs against the plant (each tick timed alone); the experiment figure includes the plant and, in a
second measurement, the HDF5 run log.
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from kangaroo_pin.estimation import PitchEkf

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import parse_cli, write_results  # noqa: E402


def tick_timings(seconds: float = 3.0, seeds: int = 3) -> dict:
    from kangaroo_pin.control.controller import Controller, ControllerConfig
    from kangaroo_pin.sim.backend_sim import SimBackend, SimConfig

    per_tick, qp_us, ekf_us = [], [], []
    for seed in range(seeds):
        backend = SimBackend(SimConfig(keep_truth_log=False))
        ctl = Controller(ControllerConfig(mode="closed-loop"))
        ekf_update = ctl.ekf.update

        s = backend.reset(seed)
        for _ in range(int(seconds / backend.control_period_s)):
            t0 = time.perf_counter()
            cmd = ctl.step(s)
            per_tick.append(time.perf_counter() - t0)
            if ctl.last.qp is not None and ctl.last.qp.solved:
                qp_us.append(ctl.last.qp.solve_time_s * 1e6)
            try:
                s = backend.step(cmd)
            except Exception:
                break
            if abs(backend.truth.q[2]) > 0.8:
                break
        # the EKF alone on the same kind of data
        t0 = time.perf_counter()
        ekf = PitchEkf(ctl.config.ekf, ctl.robot)
        backend.reset(seed + 100)
        samples = [backend.step(cmd) for _ in range(200)]
        t0 = time.perf_counter()
        for smp in samples:
            ekf.update(smp)
        ekf_us.append((time.perf_counter() - t0) / len(samples) * 1e6)
        del ekf_update
    a = np.array(per_tick) * 1e6
    return {
        "ticks_timed": int(a.size),
        "tick_us_mean": float(a.mean()),
        "tick_us_median": float(np.median(a)),
        "tick_us_p99": float(np.percentile(a, 99)),
        "tick_us_max": float(a.max()),
        "osqp_solve_us_mean": float(np.mean(qp_us)) if qp_us else None,
        "ekf_update_us_mean": float(np.mean(ekf_us)),
        "budget_us": 2000.0,
        "target_us": 200.0,
    }


def experiment_rtf() -> dict:
    from kangaroo_pin.experiment import ExperimentConfig, run_experiment

    out = {}
    for logged in (False, True):
        with tempfile.TemporaryDirectory() as d:
            cfg = ExperimentConfig(strides=30, seed=0, max_time_s=3.0)
            r = run_experiment(cfg, Path(d) / "run" if logged else None, progress=False)
            out["logged" if logged else "unlogged"] = {
                "sim_time_s": r.sim_time_s,
                "wall_time_s": r.wall_time_s,
                "real_time_factor": r.sim_time_s / r.wall_time_s,
            }
    out["target_real_time_factor"] = 10.0
    return out


def reference_workload_us(n: int = 5000) -> float:
    """A fixed Pinocchio workload timed in the same run (one ABA + one computeMinverse on the robot) [us]: the
    machine's speed varies by tens of percent between runs here, so the tick is also reported as a ratio to it."""
    import pinocchio as pin

    from kangaroo_pin import load_robot

    robot = load_robot()
    m, d = robot.model, robot.create_data()
    q = robot.nominal_configuration(z=0.2)
    v = np.full(m.nv, 0.1)
    tau = np.zeros(m.nv)
    for _ in range(200):
        pin.aba(m, d, q, v, tau)
    t0 = time.perf_counter()
    for _ in range(n):
        pin.aba(m, d, q, v, tau)
        pin.computeMinverse(m, d, q)
    return (time.perf_counter() - t0) / n * 1e6


def main() -> dict:
    ref_before = reference_workload_us()
    tick = tick_timings()
    ref_after = reference_workload_us()
    ref = 0.5 * (ref_before + ref_after)
    tick["reference_workload_us"] = ref
    tick["tick_over_reference"] = tick["tick_us_mean"] / ref
    result = {
        "machine": {"cpus": os.cpu_count(), "load_avg_1min": os.getloadavg()[0]},
        "controller_tick": tick,
        "closed_loop_experiment": experiment_rtf(),
        "note": "absolute times vary by tens of percent between runs on this machine; tick_over_reference "
        "(the tick against one ABA + one computeMinverse timed in the same run) is the stable figure",
    }
    return write_results("controller", result)


if __name__ == "__main__":
    parse_cli(__doc__)
    main()
