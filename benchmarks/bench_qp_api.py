"""Benchmark the pitch QP's OSQP call: the public API (``OSQP.update`` + ``OSQP.solve``) against the compiled
solver object underneath it (``OSQP()._solver``: ``update_data_vec`` / ``update_data_mat`` / ``solve``).

The problems are the ones a closed-loop run really builds (recorded from the controller on seed 0, with OSQP as the
QP's solver), replayed in the same order through two PitchQp instances that differ only in the OSQP path,
alternating rounds so that both see the same machine load. Reports the per-tick cost of ``PitchQp.solve_problem``
on each path, the public one as a ratio to the private one, and whether both give bit-identical solutions.

Writes benchmarks/results/qp_api.json and prints it.
"""

from __future__ import annotations

import dataclasses
import os
import sys
import time
from pathlib import Path

import numpy as np

from kangaroo_pin.control import pitch_qp
from kangaroo_pin.control.controller import Controller, ControllerConfig
from kangaroo_pin.control.pitch_qp import PitchQp, PitchQpConfig, PitchQpProblem
from kangaroo_pin.sim.backend_sim import SimBackend, SimConfig

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import parse_cli, write_results  # noqa: E402

#: the QP set up with OSQP (the exact solve is the default: PitchQpConfig.solver)
OSQP_CONFIG = PitchQpConfig(solver="osqp")


def recorded_problems(seconds: float = 3.0, seed: int = 0) -> list[PitchQpProblem]:
    """The QP problems of a closed-loop run driven by OSQP, in tick order."""
    cfg = ControllerConfig(mode="closed-loop")
    ctl = Controller(dataclasses.replace(cfg, qp=OSQP_CONFIG))
    problems: list[PitchQpProblem] = []
    solve_problem = ctl.qp.solve_problem

    def recording(p: PitchQpProblem):
        problems.append(p)
        return solve_problem(p)

    ctl.qp.solve_problem = recording  # type: ignore[method-assign]
    backend = SimBackend(SimConfig(keep_truth_log=False))
    s = backend.reset(seed)
    ctl.reset(s.t_s)
    for _ in range(int(seconds / backend.control_period_s)):
        s = backend.step(ctl.step(s))
    return problems


def replay(qp: PitchQp, problems: list[PitchQpProblem]) -> tuple[float, list[np.ndarray]]:
    """Mean seconds per solve_problem call, and the solutions."""
    xs = []
    t0 = time.perf_counter()
    for p in problems:
        xs.append(qp.solve_problem(p).x)
    return (time.perf_counter() - t0) / len(problems), xs


def main(rounds: int = 7) -> dict:
    problems = recorded_problems()
    n_osqp = sum(1 for p in problems if not p.error and p.braking_x is None)
    per_path: dict[str, list[float]] = {"private": [], "public": []}
    identical = True
    for _ in range(rounds):
        solutions = {}
        for name, fn in (("private", pitch_qp._osqp_solve_private), ("public", pitch_qp._osqp_solve_public)):
            qp = PitchQp(OSQP_CONFIG)
            qp._osqp_solve = fn
            dt, solutions[name] = replay(qp, problems)
            per_path[name].append(dt)
        identical &= all(
            np.array_equal(a, b, equal_nan=True) for a, b in zip(solutions["private"], solutions["public"])
        )
    private_us = float(np.median(per_path["private"])) * 1e6
    public_us = float(np.median(per_path["public"])) * 1e6
    result = {
        "machine": {"cpus": os.cpu_count(), "load_avg_1min": os.getloadavg()[0]},
        "osqp_version": __import__("osqp").__version__,
        "problems": len(problems),
        "problems_solved_by_osqp": n_osqp,
        "rounds": rounds,
        "private_us_per_tick": private_us,
        "public_us_per_tick": public_us,
        "public_minus_private_us": public_us - private_us,
        "public_over_private": public_us / private_us,
        "solutions_bit_identical": bool(identical),
        "note": "PitchQp.solve_problem per tick (median over rounds), the same recorded problems on both "
        "paths; the public path is used when it costs less than ~10 us a tick more",
    }
    return write_results("qp_api", result)


if __name__ == "__main__":
    parse_cli(__doc__)
    main()
