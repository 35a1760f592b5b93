"""Benchmark the plant: physics steps per second, real-time factor and microseconds per step, with a profile.

Scenarios (one core, the default 0.5 ms step):

* ``flight``: the robot high in the air, legs and tail swinging (every step is the contact-free RK4 path);
* ``stance``: the robot rolling on both arcs (every step is a contact step);
* ``stride``: the paper's touchdown condition (1.5 m/s, 44 deg, 58 deg) 50 ms before touchdown, drives at 0 V,
  for 1 s of simulated time (flight, stance, and whatever follows: the realistic mix);
* ``backend``: the same through SimBackend (plant + sensor truth + SensorSuite, 500 Hz ticks), with and without
  the per-tick truth log.

The profile is (a) the per-call cost of each Pinocchio call and compiled kernel the step makes, timed in isolation,
and (b) cProfile's per-function self time over the stride scenario. Also records the physics step study.
Target (issue 5): the plant alone at least 20x faster than real time at the chosen step.

Writes benchmarks/results/sim.json and prints it.
"""

from __future__ import annotations

import cProfile
import io
import json
import math
import os
import platform
import pstats
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
from _results import parse_cli

from kangaroo_pin.model import load_robot
from kangaroo_pin.robot.conventions import PAPER_TOUCHDOWN
from kangaroo_pin.robot.samples import MotorCommand
from kangaroo_pin.sim import contact_kernels as _c
from kangaroo_pin.sim import rk4_kernels as _rk
from kangaroo_pin.sim.backend_sim import SimBackend, SimConfig
from kangaroo_pin.sim.initial import touchdown_state
from kangaroo_pin.sim.plant import Plant, PlantConfig
from kangaroo_pin.sim.study import step_study

OUT = Path(__file__).resolve().parent / "results" / "sim.json"
V, ALPHA, BETA = PAPER_TOUCHDOWN.speed_m_per_s, PAPER_TOUCHDOWN.alpha_rad, PAPER_TOUCHDOWN.beta_rad


def _best_of(fn, repeats: int = 9) -> float:
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def _scenario(robot, name: str, sim_time_s: float = 1.0) -> dict:
    plant = Plant(robot, PlantConfig())

    def start():
        if name == "flight":
            q = robot.nominal_configuration(z=50.0, hip=-0.3)
            v = np.zeros(robot.nv)
            v[robot.v_index("hip_left")] = v[robot.v_index("hip_right")] = 3.0
            v[robot.v_index("tail")] = 0.5
            q[robot.q_index("spring_left")] = 0.05
            plant.set_state(q, v)
        elif name == "stance":
            q, v = touchdown_state(robot, V, ALPHA, BETA)
            plant.set_state(q, v)
        else:
            q, v = touchdown_state(robot, V, ALPHA, BETA, time_before_s=0.05)
            plant.set_state(q, v)
        plant.steps = plant.smooth_steps = 0

    n = int(round(sim_time_s / plant.dt))
    if name == "stance":
        n = int(round(0.1 / plant.dt))  # the rolling part of one stance

    def run():
        start()
        for _ in range(n):
            plant.step()

    run()  # warm-up (numba cache load)
    wall = _best_of(run)
    sim = n * plant.dt
    return {
        "scenario": name,
        "steps": n,
        "sim_time_s": sim,
        "wall_time_s": wall,
        "steps_per_s": n / wall,
        "us_per_step": wall / n * 1e6,
        "real_time_factor": sim / wall,
        "contact_step_fraction": 1.0 - plant.smooth_steps / max(plant.steps, 1),
    }


def _backend(robot, sim_time_s: float = 1.0, keep_truth_log: bool = True) -> dict:
    backend = SimBackend(SimConfig(keep_truth_log=keep_truth_log), robot=robot)
    ticks = int(round(sim_time_s / backend.control_period_s))

    def run():
        backend.reset(seed=0)
        for _ in range(ticks):
            backend.step(MotorCommand())

    run()
    wall = _best_of(run, 2)
    name = "backend (truth log)" if keep_truth_log else "backend (no truth log)"
    return {
        "scenario": name,
        "ticks": ticks,
        "sim_time_s": sim_time_s,
        "wall_time_s": wall,
        "real_time_factor": sim_time_s / wall,
        "us_per_tick": wall / ticks * 1e6,
    }


def _per_call_costs(robot) -> dict:
    """Microseconds per call of each piece of a step, timed in isolation at a stance state."""
    plant = Plant(robot, PlantConfig())
    q, v = touchdown_state(robot, V, ALPHA, BETA)
    plant.set_state(q, v)
    for _ in range(40):
        plant.step()
    m, d = plant.model, plant.data
    qq, vv = plant.q.copy(), plant.v.copy()
    nact = plant._geometry_and_classify(qq, vv)
    tau = plant._torques(qq, vv).copy()
    a = pin.aba(m, d, qq, vv, tau)
    pin.computeMinverse(m, d, qq)
    qn, vn = np.zeros(m.nq), np.zeros(m.nv)
    imp, info = np.zeros_like(plant.contact_impulses), np.zeros(2)

    def t(fn, n=20000):
        fn()
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        return (time.perf_counter() - t0) / n * 1e6

    return {
        "pin.computeJointJacobians": t(lambda: pin.computeJointJacobians(m, d, qq)),
        "pin.aba": t(lambda: pin.aba(m, d, qq, vv, tau)),
        "pin.computeMinverse": t(lambda: pin.computeMinverse(m, d, qq)),
        "kernel pack_placements": t(lambda: _c.pack_placements(*plant._oMi_views, plant._H)),
        "kernel step_geometry (candidates, rows, active set)": t(
            lambda: _c.step_geometry(
                plant._H,
                plant._Jview,
                qq,
                vv,
                plant._cand_int,
                plant._cand_local,
                plant._mask,
                plant._P,
                plant._terrain,
                plant._geom,
                plant._rows,
                plant._act,
                plant._flags,
            )
        ),
        "kernel generalized_torques (drives + springs)": t(lambda: plant._torques(qq, vv)),
        f"kernel contact_step (Delassus + PGS, {nact} contacts)": t(
            lambda: _c.contact_step(
                plant._Minv_view,
                qq,
                vv,
                a,
                plant._geom,
                plant._rows,
                plant._act,
                nact,
                plant._flags,
                plant._P,
                qn,
                vn,
                imp,
                info,
            )
        ),
        "kernel rk_stage": t(lambda: _rk.rk_stage(qq, vv, vv, a, 1e-4, qn, vn)),
    }


def _cprofile(robot) -> list[dict]:
    plant = Plant(robot, PlantConfig())
    q, v = touchdown_state(robot, V, ALPHA, BETA, time_before_s=0.05)
    plant.set_state(q, v)
    for _ in range(10):
        plant.step()
    plant.set_state(q, v)
    prof = cProfile.Profile()
    n = 2000
    prof.enable()
    for _ in range(n):
        plant.step()
    prof.disable()
    stats = pstats.Stats(prof, stream=io.StringIO())
    rows = []
    for (file, _line, func), (_cc, nc, tt, ct, _) in stats.stats.items():
        rows.append(
            {
                "function": f"{Path(file).name}:{func}",
                "calls_per_step": nc / n,
                "self_us_per_step": tt / n * 1e6,
                "cumulative_us_per_step": ct / n * 1e6,
            }
        )
    rows.sort(key=lambda r: -r["self_us_per_step"])
    return rows[:12]


def main() -> int:
    robot = load_robot()
    t0 = time.perf_counter()
    scenarios = [_scenario(robot, s) for s in ("flight", "stance", "stride")]
    backends = [_backend(robot), _backend(robot, keep_truth_log=False)]
    costs = _per_call_costs(robot)
    prof = _cprofile(robot)
    study = step_study(robot)
    stride = next(s for s in scenarios if s["scenario"] == "stride")
    result = {
        "benchmark": "plant (kangaroo_pin.sim) on one core",
        "machine": {
            "platform": platform.platform(),
            "python": platform.python_version(),
            "pinocchio": pin.__version__,
            "cpus": os.cpu_count(),
            "load_average_1min": os.getloadavg()[0],
        },
        "physics_step_ms": PlantConfig().dt_s * 1e3,
        "target_real_time_factor": 20.0,
        "stride_real_time_factor": stride["real_time_factor"],
        "meets_target": bool(stride["real_time_factor"] >= 20.0),
        "scenarios": scenarios + backends,
        "per_call_us": costs,
        "cprofile_stride_top": prof,
        "note_cprofile": "cProfile's own overhead inflates these; Pinocchio's calls count as self time of the caller",
        "step_study": study,
        "bench_wall_time_s": time.perf_counter() - t0,
    }
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    parse_cli(__doc__)
    raise SystemExit(main())
