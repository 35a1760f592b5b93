"""Identify the robot's own stride map in closed loop, to compare with the R-SLIP template's.

At each touchdown (from the simulation's truth) record the velocity angle alpha_k, the speed V_k and the landing
angle beta_k the controller played; fit alpha_{k+1} = c + lambda alpha_k + rho beta_k (+ kappa V_k) and
V_{k+1} likewise, by least squares over several seeds. The stabiliser chooses beta from alpha, which confounds
the fit: ``--dither-deg`` adds a uniform random offset to each landing angle so beta's own effect shows. The
template's linearisation at the commanded condition (what the gait stabiliser uses) is printed beside it.
Writes benchmarks/results/stride_map.json.

    python benchmarks/stride_map_sysid.py [--seeds 8] [--seconds 12] [--dither-deg 4]
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from kangaroo_pin.robot.conventions import PAPER_TOUCHDOWN

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import write_results  # noqa: E402


class _Dithered:
    """The controller's stabiliser with a random offset added to every landing angle it chooses."""

    def __init__(self, stabilizer, rng: np.random.Generator, dither_rad: float) -> None:
        self._st, self._rng, self._d = stabilizer, rng, dither_rad

    def __getattr__(self, name):
        return getattr(self._st, name)

    def landing_angle(self, alpha_rad):
        return self._st.landing_angle(alpha_rad) + self._rng.uniform(-self._d, self._d)


def collect(seeds: int, seconds: float, dither_rad: float = 0.0) -> list[tuple[float, float, float, float, float]]:
    from kangaroo_pin.control.controller import Controller, ControllerConfig
    from kangaroo_pin.sim.backend_sim import SimBackend, SimConfig

    rng = np.random.default_rng(5)
    rows = []
    for seed in range(seeds):
        backend = SimBackend(SimConfig(keep_truth_log=False))
        ctl = Controller(ControllerConfig(mode="closed-loop"))
        if dither_rad > 0:
            ctl.stabilizer = _Dithered(ctl.stabilizer, rng, dither_rad)
        s = backend.reset(seed)
        prev, last = False, None
        for _ in range(int(seconds / backend.control_period_s)):
            s = backend.step(ctl.step(s))
            tr = backend.truth
            contact = bool(np.any(tr.contact_active[:2]))
            if contact and not prev:
                a = math.atan2(-tr.v[1], tr.v[0])
                here = (a, ctl._next_entry.beta_rad, math.hypot(tr.v[0], tr.v[1]))
                if last is not None:
                    rows.append((last[0], last[1], a, last[2], here[2]))
                last = here
            prev = contact
            if abs(tr.q[2]) > 0.8 or np.any(tr.contact_active[2:]) or tr.v[0] < -0.2:
                break
    return rows


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--seconds", type=float, default=12.0)
    ap.add_argument("--dither-deg", type=float, default=4.0, help="random landing-angle offset, uniform +- [deg]")
    args = ap.parse_args(argv)
    rows = collect(args.seeds, args.seconds, math.radians(args.dither_deg))
    y = np.array([r[2] for r in rows])
    X1 = np.array([[1.0, r[0], r[1]] for r in rows])
    X2 = np.array([[1.0, r[0], r[1], r[3]] for r in rows])
    c1, *_ = np.linalg.lstsq(X1, y, rcond=None)
    c2, *_ = np.linalg.lstsq(X2, y, rcond=None)
    yv = np.array([r[4] for r in rows])
    cv, *_ = np.linalg.lstsq(X2, yv, rcond=None)
    rms = lambda X, c: math.degrees(float(np.sqrt(np.mean((X @ c - y) ** 2))))  # noqa: E731
    from kangaroo_pin.control.gait import GaitStabilizer
    from kangaroo_pin.params import RobotParams

    st = GaitStabilizer.from_rslip(
        PAPER_TOUCHDOWN.speed_m_per_s, PAPER_TOUCHDOWN.alpha_rad, PAPER_TOUCHDOWN.beta_rad, RobotParams().rslip()
    )
    result = {
        "strides": len(rows),
        "fit_alpha_beta": {"c": c1[0], "lambda": c1[1], "rho": c1[2], "rms_residual_deg": rms(X1, c1)},
        "fit_alpha_beta_speed": {
            "c": c2[0],
            "lambda": c2[1],
            "rho": c2[2],
            "kappa_rad_per_m_per_s": c2[3],
            "rms_residual_deg": rms(X2, c2),
        },
        "fit_speed_next": {
            "c": cv[0],
            "d_alpha": cv[1],
            "d_beta": cv[2],
            "d_speed": cv[3],
            "rms_residual_m_per_s": float(np.sqrt(np.mean((X2 @ cv - yv) ** 2))),
        },
        "dither_deg": args.dither_deg,
        "seeds": args.seeds,
        "seconds": args.seconds,
        "template_at_commanded_condition": {"lambda": st.lam, "rho": st.rho},
        "note": (
            f"with the touchdown speed as a regressor the robot's lambda is {c2[1]:.2f} (template "
            f"{st.lam:.2f}) and its rho {c2[2]:.2f} ({c2[2] / st.rho:.0%} of the template's {st.rho:.2f}); "
            f"a touchdown 0.1 m/s faster raises the next touchdown angle by {math.degrees(0.1 * c2[3]):.1f} "
            "deg"
        ),
    }
    return write_results("stride_map", result)


if __name__ == "__main__":
    main()
