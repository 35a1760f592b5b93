"""Per-call cost of the plant's speed paths against their readable references, measured interleaved in one run.

    python benchmarks/bench_plant_kernels.py [--rounds 7]

Pairs (each on the same inputs):

* ``rk4_step``: one contact-free RK4 step (flight, drives powered), the fused work-table kernels
  (``Plant._step_rk4``) against the per-quantity kernels (``Plant._step_rk4_reference``);
* ``contact_step``: one step of a touchdown and stance (contact geometry, ABA, M^-1, impulses), the placements
  from the strided view of data.oMi and the torques through the work table, against the views' packing and the
  seven-argument torque kernel;
* ``sensor_truth``: the IMU and IR truth through persistent views of pin.Data (``SimBackend._imu_and_ir``)
  against the copies of ``_imu_and_ir_reference``;
* ``backend_tick``: ``SimBackend.step`` (the four physics steps and the sensors) over a closed-loop run's recorded
  commands (seed 0, 3 s), with the merged clear steps (``PlantConfig.merge_clear_steps``) and without.

Figures: the best of ``rounds`` interleaved rounds of each pair, microseconds per call (contention only adds
time), and the ratio fast / reference. Writes benchmarks/results/plant_kernels.json with the 1-minute load average.
"""

from __future__ import annotations

import argparse
import math
import os
import time
from collections.abc import Callable

import numpy as np
from _results import write_results

from kangaroo_pin.control.controller import Controller, ControllerConfig
from kangaroo_pin.model import load_robot
from kangaroo_pin.robot.conventions import PAPER_TOUCHDOWN
from kangaroo_pin.sim.backend_sim import SimBackend, SimConfig
from kangaroo_pin.sim.initial import touchdown_state
from kangaroo_pin.sim.plant import Plant, PlantConfig


def _rk4(robot, fused: bool) -> Callable[[], int]:
    plant = Plant(robot, PlantConfig())
    q = robot.nominal_configuration(z=50.0, hip=-0.3)
    v = np.zeros(robot.nv)
    v[robot.v_index("hip_left")] = 3.0
    plant.set_voltages(np.array([4.0, -3.0, 2.0]))
    step = plant._step_rk4 if fused else plant._step_rk4_reference

    def run() -> int:
        plant.set_state(q, v)
        for _ in range(1000):
            step()
        return 1000

    return run


def _contact(robot, fast: bool) -> Callable[[], int]:
    plant = Plant(robot, PlantConfig(merge_clear_steps=False))
    if not fast:
        plant._oMi_table = None

        def torques(q: np.ndarray, v: np.ndarray) -> np.ndarray:
            plant._k_torques(q, v, plant.volts, plant._drives, plant._idx, plant._tau, plant._drive_out)
            return plant._tau

        plant._torques = torques  # type: ignore[method-assign]
    c = PAPER_TOUCHDOWN
    q0, v0 = touchdown_state(robot, c.speed_m_per_s, c.alpha_rad, c.beta_rad)

    def run() -> int:
        plant.set_state(q0, v0)
        for _ in range(200):
            plant.step()
        return 200

    return run


def _commands(seconds: float = 3.0) -> list:
    backend = SimBackend(SimConfig(keep_truth_log=False))
    ctl = Controller(ControllerConfig(mode="closed-loop"))
    s = backend.reset(0)
    out = []
    for _ in range(int(seconds / backend.control_period_s)):
        cmd = ctl.step(s)
        out.append(cmd)
        s = backend.step(cmd)
    return out


def _backend(merge: bool, commands: list, fast_truth: bool = True) -> Callable[[], int]:
    backend = SimBackend(SimConfig(keep_truth_log=False, plant=PlantConfig(merge_clear_steps=merge)))
    if not fast_truth:
        backend._imu_and_ir = backend._imu_and_ir_reference  # type: ignore[method-assign]

    def run() -> int:
        backend.reset(0)
        for cmd in commands:
            backend.step(cmd)
        return len(commands)

    return run


def _truth(fast: bool) -> Callable[[], int]:
    backend = SimBackend(SimConfig(keep_truth_log=False))
    backend.reset(0)
    f = backend._imu_and_ir if fast else backend._imu_and_ir_reference

    def run() -> int:
        for _ in range(500):
            f()
        return 500

    return run


def _best_interleaved(pairs: dict[str, Callable[[], int]], rounds: int) -> dict[str, float]:
    best = dict.fromkeys(pairs, math.inf)
    for _ in range(rounds):
        for name, fn in pairs.items():
            t0 = time.perf_counter()
            n = fn()
            best[name] = min(best[name], (time.perf_counter() - t0) / n * 1e6)
    return best


def main() -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=7)
    args = ap.parse_args()
    load_before = os.getloadavg()[0]
    robot = load_robot()
    commands = _commands()
    pairs = {
        "rk4_step": (_rk4(robot, True), _rk4(robot, False)),
        "contact_step": (_contact(robot, True), _contact(robot, False)),
        "sensor_truth": (_truth(True), _truth(False)),
        "backend_tick": (_backend(True, commands), _backend(False, commands, fast_truth=False)),
        "backend_tick_merged_only": (_backend(True, commands, fast_truth=False), _backend(False, commands, False)),
    }
    flat = {f"{k}_{which}": fn for k, (fast, ref) in pairs.items() for which, fn in (("fast", fast), ("ref", ref))}
    best = _best_interleaved(flat, args.rounds)
    result = {
        "load_avg_1min_before": load_before,
        "rounds": args.rounds,
        "us_per_call": {k: {"fast": best[f"{k}_fast"], "reference": best[f"{k}_ref"]} for k in pairs},
        "ratio_fast_over_reference": {k: best[f"{k}_fast"] / best[f"{k}_ref"] for k in pairs},
        "load_avg_1min_after": os.getloadavg()[0],
        "note": "best of interleaved rounds [us per call]; backend_tick: SimBackend.step per 2 ms tick over a "
        "closed-loop run's commands, with the merged clear steps and the sensor views against neither; "
        "backend_tick_merged_only: the merged steps alone",
    }
    return write_results("plant_kernels", result)


if __name__ == "__main__":
    main()
