"""Benchmark the 500 Hz controller and whole experiments against the speed targets, as ratios to a reference
workload timed in the same run.

Targets (issue 18): controller tick <= 100 us mean and <= 300 us p99; a closed-loop experiment >= 15x real time
without a log and >= 10x with the default log; a second process starts its first stride within 1 s.

* tick: every tick of closed-loop runs against the plant timed alone, in wall time and in the thread's CPU time
  (the machine's 2 cores are shared, so wall time includes waiting for a core: CPU time is the steadier figure);
* reference workload: one Pinocchio ABA + one computeMinverse on the robot, timed before and after, same clocks;
  the tick is reported as a multiple of it, and as the microseconds that multiple means on the reference machine
  speed of the issue's baseline measurement (``REFERENCE_BASELINE_US``);
* experiment: a 3 s closed-loop experiment without and with the HDF5 log (wall and process CPU time);
* start-up: fresh processes (after one that fills numba's cache) import the runner and run to the first stride.

Writes benchmarks/results/controller.json and prints it; the 1-minute load average is recorded before and after.
"""

from __future__ import annotations

import json
import os
import pickle
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from kangaroo_pin.estimation import PitchEkf

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import parse_cli, write_results  # noqa: E402

TICK_TARGET_MEAN_US = 100.0
TICK_TARGET_P99_US = 300.0
RTF_TARGET_UNLOGGED = 15.0
RTF_TARGET_LOGGED = 10.0
FIRST_STRIDE_TARGET_S = 1.0
#: the reference workload [us] in the run that measured the issue's baseline (247 us mean tick, 48.7x it)
REFERENCE_BASELINE_US = 5.07


def _stats(us: np.ndarray) -> dict:
    return {
        "mean": float(us.mean()),
        "median": float(np.median(us)),
        "p99": float(np.percentile(us, 99)),
        "max": float(us.max()),
    }


def tick_timings(seconds: float = 3.0, seeds: int = 3) -> dict:
    """Wall and CPU microseconds per controller tick on closed-loop runs, and the EKF's update alone."""
    from kangaroo_pin.control.controller import Controller, ControllerConfig
    from kangaroo_pin.sim.backend_sim import SimBackend, SimConfig

    wall, cpu, qp_us, ekf_us = [], [], [], []
    for seed in range(seeds):
        backend = SimBackend(SimConfig(keep_truth_log=False))
        ctl = Controller(ControllerConfig(mode="closed-loop"))
        s = backend.reset(seed)
        for _ in range(int(seconds / backend.control_period_s)):
            c0, t0 = time.thread_time(), time.perf_counter()
            cmd = ctl.step(s)
            t1, c1 = time.perf_counter(), time.thread_time()
            wall.append(t1 - t0)
            cpu.append(c1 - c0)
            if ctl.last is not None and ctl.last.qp is not None and ctl.last.qp.solved:
                qp_us.append(ctl.last.qp.solve_time_s * 1e6)
            try:
                s = backend.step(cmd)
            except Exception:
                break
            if abs(backend.truth.q[2]) > 0.8:
                break
        ekf = PitchEkf(ctl.config.ekf, ctl.robot)  # the EKF alone on the same kind of data
        backend.reset(seed + 100)
        samples = [backend.step(cmd) for _ in range(200)]
        t0 = time.perf_counter()
        for smp in samples:
            ekf.update(smp)
        ekf_us.append((time.perf_counter() - t0) / len(samples) * 1e6)
    w, c = np.array(wall) * 1e6, np.array(cpu) * 1e6
    ws, cs = _stats(w), _stats(c)
    return {
        "ticks_timed": int(w.size),
        "tick_us_mean": ws["mean"],
        "tick_us_median": ws["median"],
        "tick_us_p99": ws["p99"],
        "tick_us_max": ws["max"],
        "tick_cpu_us": cs,
        "qp_solve_us_mean": float(np.mean(qp_us)) if qp_us else None,  # the exact solve (or OSQP: qp.solver)
        "ekf_update_us_mean": float(np.mean(ekf_us)),
        "budget_us": 2000.0,
    }


def paired_tick_cpu_us(seeds: tuple[int, ...] = (0, 1), repeats: int = 5, ticks: int = 1500) -> tuple[list, float]:
    """Thread CPU microseconds of each tick of closed-loop runs (``ticks`` per seed), the minimum over ``repeats``
    identical replays: contention only ever adds time, so the per-tick minimum is the steadiest figure this shared
    machine gives. Also a checksum of the commands (sum of every voltage [V]): two trees whose checksums agree ran
    the same ticks, so their per-tick figures pair up."""
    from kangaroo_pin.control.controller import Controller, ControllerConfig
    from kangaroo_pin.sim.backend_sim import SimBackend, SimConfig

    best: list[float] = []
    checksum = 0.0
    for seed in seeds:
        cur = np.full(ticks, np.inf)
        for r in range(repeats):
            backend = SimBackend(SimConfig(keep_truth_log=False))
            ctl = Controller(ControllerConfig(mode="closed-loop"))
            s = backend.reset(seed)
            for i in range(ticks):
                c0 = time.thread_time_ns()
                cmd = ctl.step(s)
                cur[i] = min(cur[i], (time.thread_time_ns() - c0) / 1e3)
                if r == 0:
                    checksum += cmd.hip_left_v + cmd.hip_right_v + cmd.tail_v
                s = backend.step(cmd)
        best.extend(cur.tolist())
    return best, checksum


def record_samples(path: Path, seeds: tuple[int, ...] = (0, 1), ticks: int = 1500) -> None:
    """Pickle to ``path`` the sensor samples a controller received on closed-loop runs (``ticks`` per seed), for
    :func:`replayed_tick_cpu_us`: the same inputs for any tree."""
    from kangaroo_pin.control.controller import Controller, ControllerConfig
    from kangaroo_pin.sim.backend_sim import SimBackend, SimConfig

    runs = []
    for seed in seeds:
        backend = SimBackend(SimConfig(keep_truth_log=False))
        ctl = Controller(ControllerConfig(mode="closed-loop"))
        s = backend.reset(seed)
        samples = [s]
        for _ in range(ticks - 1):
            s = backend.step(ctl.step(s))
            samples.append(s)
        runs.append(samples)
    path.write_bytes(pickle.dumps(runs))


def replayed_tick_cpu_us(path: Path, repeats: int = 5) -> list[float]:
    """Thread CPU microseconds of each tick of a closed-loop controller fed the recorded samples at ``path``
    (:func:`record_samples`), the minimum over ``repeats`` replays. Every tree gets the same inputs, so its ticks
    pair up with another tree's one by one even when a change moves rounding (a closed loop's own runs part after
    some strides); contention only adds time, so the per-tick minimum is the steadiest figure."""
    from kangaroo_pin.control.controller import Controller, ControllerConfig

    best: list[float] = []
    for samples in pickle.loads(path.read_bytes()):
        cur = np.full(len(samples), np.inf)
        for _ in range(repeats):
            ctl = Controller(ControllerConfig(mode="closed-loop"))
            for i, s in enumerate(samples):
                c0 = time.thread_time_ns()
                ctl.step(s)
                cur[i] = min(cur[i], (time.thread_time_ns() - c0) / 1e3)
        best.extend(cur.tolist())
    return best


def experiment_rtf() -> dict:
    """Real-time factor of a 3 s closed-loop experiment without and with the log (wall and process CPU time)."""
    from kangaroo_pin.experiment import ExperimentConfig, run_experiment

    out = {}
    for logged in (False, True):
        with tempfile.TemporaryDirectory() as d:
            cfg = ExperimentConfig(strides=30, seed=0, max_time_s=3.0)
            c0 = time.process_time()
            r = run_experiment(cfg, Path(d) / "run" if logged else None, progress=False)
            cpu = time.process_time() - c0
            out["logged" if logged else "unlogged"] = {
                "sim_time_s": r.sim_time_s,
                "wall_time_s": r.wall_time_s,
                "real_time_factor": r.sim_time_s / r.wall_time_s,
                "cpu_time_s": cpu,
                "real_time_factor_cpu": r.sim_time_s / cpu,
            }
    out["target_real_time_factor"] = {"unlogged": RTF_TARGET_UNLOGGED, "logged": RTF_TARGET_LOGGED}
    return out


def reference_workload_us(n: int = 5000, clock=time.perf_counter) -> float:
    """A fixed Pinocchio workload timed in the same run (one ABA + one computeMinverse on the robot) [us] on
    ``clock`` (``time.perf_counter``: wall; ``time.thread_time``: CPU)."""
    import pinocchio as pin

    from kangaroo_pin import load_robot

    robot = load_robot()
    m, d = robot.model, robot.create_data()
    q = robot.nominal_configuration(z=0.2)
    v = np.full(m.nv, 0.1)
    tau = np.zeros(m.nv)
    for _ in range(200):
        pin.aba(m, d, q, v, tau)
    t0 = clock()
    for _ in range(n):
        pin.aba(m, d, q, v, tau)
        pin.computeMinverse(m, d, q)
    return (clock() - t0) / n * 1e6


_FIRST_STRIDE = """
import json, time
t0 = time.perf_counter()
from kangaroo_pin.experiment import ExperimentConfig, run_experiment
t1 = time.perf_counter()
r = run_experiment(ExperimentConfig(strides=1, seed=0, max_time_s=2.0), None, progress=False)
t2 = time.perf_counter()
print("FIRST-STRIDE " + json.dumps({"import_s": t1 - t0, "first_stride_s": t2 - t1, "sim_time_s": r.sim_time_s}))
"""


def first_stride(rounds: int = 3) -> dict:
    """A fresh process's import time and time from the import to the end of its first stride [s], after one
    process that fills numba's cache (the median over ``rounds``), and whether the first said it compiled."""

    def one() -> tuple[dict, str]:
        p = subprocess.run(
            [sys.executable, "-c", _FIRST_STRIDE], capture_output=True, text=True, check=True, timeout=600
        )
        line = next(x for x in p.stdout.splitlines() if x.startswith("FIRST-STRIDE "))
        return json.loads(line[len("FIRST-STRIDE ") :]), p.stderr

    one()  # fills the cache if it is empty (this process compiles, and says so)
    runs = [one()[0] for _ in range(rounds)]
    return {
        "rounds": rounds,
        "import_s": float(np.median([r["import_s"] for r in runs])),
        "first_stride_s": float(np.median([r["first_stride_s"] for r in runs])),
        "first_stride_sim_time_s": runs[0]["sim_time_s"],
        "target_first_stride_s": FIRST_STRIDE_TARGET_S,
        "note": "first_stride_s: from the end of the import to the end of the first stride (building the controller "
        "and the plant, loading the numba kernels from the cache, and simulating the stride)",
    }


def main() -> dict:
    load_before = os.getloadavg()[0]
    ref_w = [reference_workload_us()]
    ref_c = [reference_workload_us(clock=time.thread_time)]
    tick = tick_timings()
    ref_w.append(reference_workload_us())
    ref_c.append(reference_workload_us(clock=time.thread_time))
    rw, rc = float(np.mean(ref_w)), float(np.mean(ref_c))
    cpu = tick["tick_cpu_us"]
    tick |= {
        "reference_workload_us": rw,
        "reference_workload_cpu_us": rc,
        "tick_over_reference": tick["tick_us_mean"] / rw,
        "tick_p99_over_reference": tick["tick_us_p99"] / rw,
        "tick_cpu_over_reference_cpu": cpu["mean"] / rc,
        "tick_cpu_p99_over_reference_cpu": cpu["p99"] / rc,
        "tick_us_mean_at_baseline_machine_speed": cpu["mean"] / rc * REFERENCE_BASELINE_US,
        "tick_us_p99_at_baseline_machine_speed": cpu["p99"] / rc * REFERENCE_BASELINE_US,
        "target_us": {"mean": TICK_TARGET_MEAN_US, "p99": TICK_TARGET_P99_US},
    }
    result = {
        "machine": {"cpus": os.cpu_count(), "load_avg_1min_before": load_before},
        "controller_tick": tick,
        "closed_loop_experiment": experiment_rtf(),
        "start_up": first_stride(),
        "note": "the machine's 2 cores are shared: absolute wall times vary by a factor of 2-3 between runs. The "
        "steady figures are the ratios to the reference workload (one ABA + one computeMinverse) timed in the same "
        "run on the same clock, CPU time first; *_at_baseline_machine_speed scales the CPU ratio by the reference's "
        f"{REFERENCE_BASELINE_US} us of the baseline run (247 us mean tick, 48.7x the reference)",
    }
    result["machine"]["load_avg_1min_after"] = os.getloadavg()[0]
    return write_results("controller", result)


if __name__ == "__main__":
    parse_cli(__doc__)
    main()
