"""Benchmark of the R-SLIP template: one stride and the Fig. 3 map, against scipy solve_ivp (DOP853, rtol 1e-9).

Both sides integrate the same model (the baseline calls the same compiled right-hand side, which favours it) and
use the same closed-form flight; accuracy is the stance time against a tight reference (DOP853, rtol 1e-13).
The map baseline runs the same fixed-point algorithm (alpha scan + Brent + central-difference eigenvalue) with the
scipy stride on a subset of landing angles and is extrapolated to the full 4 x 101 map (said so in the output).

Writes benchmarks/results/rslip.json and prints it.  Run:  python benchmarks/bench_rslip.py
"""

from __future__ import annotations

import json
import math
import os
import platform
import time
from pathlib import Path

import numpy as np
from _results import parse_cli
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from kangaroo_pin.params import RSlipParams
from kangaroo_pin.robot.conventions import PAPER_TOUCHDOWN
from kangaroo_pin.rslip import (
    eigenvalue_step_study,
    find_fixed_points,
    fixed_point_map,
    stride,
    touchdown_state,
)
from kangaroo_pin.rslip.analysis import DEFAULT_ALPHA_GRID_RAD
from kangaroo_pin.rslip.dynamics import accelerations, com_position, com_velocity
from kangaroo_pin.rslip.stride import default_step_s

OUT = Path(__file__).resolve().parent / "results" / "rslip.json"
SPEEDS = [1.5, 1.8, 2.0, 2.5]
BETAS = np.radians(np.linspace(10.0, 85.0, 101))
P = RSlipParams()


def scipy_stride(v, alpha, beta, rtol=1e-9, atol=1e-12, params=P):
    """Baseline: stance by solve_ivp DOP853 with a terminal event, then the same closed-form flight.

    Returns (stance_time, alpha_next) or (nan, nan) on failure.
    """
    m, r, l_bar, k, g, phi0 = (
        params.mass_kg,
        params.rim_radius_m,
        params.l_bar_m,
        params.stiffness_nm_per_rad,
        params.gravity_m_per_s2,
        params.phi0_rad,
    )
    y0 = touchdown_state(v, alpha, beta, params)
    theta0 = y0[0]

    def rhs(t, y):
        a, b = accelerations(y[0], y[1], y[2], y[3], m, r, l_bar, k, g, phi0)
        return [y[2], y[3], a, b]

    def liftoff(t, y):
        return y[1] - phi0

    liftoff.terminal = True
    liftoff.direction = 1.0

    def ground(t, y):
        return com_position(y[0], y[1], r, l_bar, phi0, theta0)[1]

    ground.terminal = True
    sol = solve_ivp(rhs, (0.0, 1.0), y0, method="DOP853", rtol=rtol, atol=atol, events=(liftoff, ground))
    if sol.status != 1 or len(sol.t_events[0]) == 0:
        return math.nan, math.nan
    t_lo = float(sol.t_events[0][0])
    th, ph, thd, phd = sol.y_events[0][0]
    _, z = com_position(th, ph, r, l_bar, phi0, theta0)
    vx, vz = com_velocity(th, ph, thd, phd, r, l_bar)
    disc = vz * vz + 2 * g * (z - r * (1 + math.sin(beta)))
    if vx <= 0 or disc < 0 or (vz <= 0 and disc < vz * vz):
        return t_lo, math.nan
    return t_lo, math.atan2(math.sqrt(disc), vx)


def scipy_fixed_points(v, beta):
    """The same algorithm as find_fixed_points, with the scipy stride."""

    def f(a):
        return scipy_stride(v, a, beta)[1]

    grid = DEFAULT_ALPHA_GRID_RAD
    d = np.array([f(a) for a in grid]) - grid
    out = []
    for i in range(grid.size - 1):
        if np.isfinite(d[i]) and np.isfinite(d[i + 1]) and d[i] * d[i + 1] < 0:
            try:
                root = brentq(lambda a: f(a) - a, grid[i], grid[i + 1], xtol=1e-13)
            except ValueError:
                continue
            h = 1e-5
            out.append((root, (f(root + h) - f(root - h)) / (2 * h)))
    return out


def best_time(fn, repeat, number):
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - t0) / number)
    return best


def main() -> dict:
    v, alpha, beta = PAPER_TOUCHDOWN.speed_m_per_s, PAPER_TOUCHDOWN.alpha_rad, PAPER_TOUCHDOWN.beta_rad
    t0 = time.perf_counter()
    stride(v, alpha, beta)  # first call: loads (or compiles) the numba cache
    first_call_s = time.perf_counter() - t0

    # accuracy: tight reference
    t_ref = scipy_stride(v, alpha, beta, rtol=1e-13, atol=1e-15)[0]
    ours = stride(v, alpha, beta, history=False)
    base_t = scipy_stride(v, alpha, beta)[0]
    err_ours = abs(ours.stance_time_s - t_ref) / t_ref
    err_base = abs(base_t - t_ref) / t_ref

    t_ours = best_time(lambda: stride(v, alpha, beta, history=False), 5, 200)
    t_ours_hist = best_time(lambda: stride(v, alpha, beta, history=True), 5, 100)
    t_base = best_time(lambda: scipy_stride(v, alpha, beta), 3, 10)

    # Fig. 3 map, 4 speeds x 101 landing angles (fixed points + eigenvalues)
    t0 = time.perf_counter()
    pts = fixed_point_map(SPEEDS, BETAS)
    t_map = time.perf_counter() - t0
    # baseline on a subset, extrapolated
    subset = [(1.5, math.radians(58.0)), (2.0, math.radians(30.0)), (2.5, math.radians(45.0))]
    t0 = time.perf_counter()
    base_fps = [scipy_fixed_points(sv, sb) for sv, sb in subset]
    t_base_subset = time.perf_counter() - t0
    t_base_map_est = t_base_subset / len(subset) * len(SPEEDS) * len(BETAS)
    ours_fps = [find_fixed_points(sv, sb) for sv, sb in subset]
    agree = max((abs(a[0] - b.alpha_rad) for x, y in zip(base_fps, ours_fps) for a, b in zip(x, y)), default=0.0)

    # default condition and its fixed point
    res = stride(v, alpha, beta)
    fp = find_fixed_points(v, beta)
    fp0 = fp[0]
    study = eigenvalue_step_study(v, fp0.alpha_rad, beta)
    beta_star = brentq(
        lambda b: stride(v, alpha, b, history=False).next_alpha_rad - alpha,
        math.radians(56.0),
        math.radians(60.0),
        xtol=1e-13,
    )
    lam_44 = (
        stride(v, alpha + 1e-5, beta_star, history=False).next_alpha_rad
        - stride(v, alpha - 1e-5, beta_star, history=False).next_alpha_rad
    ) / 2e-5

    # stiffness evidence: one leg (16.2) vs both legs in parallel (32.4)
    one_leg = RSlipParams(stiffness_nm_per_rad=16.2)
    one = stride(v, alpha, beta, one_leg)
    one_fps = sum(len(find_fixed_points(v, b, one_leg)) for b in BETAS)
    two_fps = sum(1 for p in pts if p.speed_m_per_s == v)

    results = {
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version(), "platform": platform.platform()},
        "stride": {
            "condition": {"speed_m_per_s": v, "alpha_deg": 44.0, "beta_deg": 58.0},
            "ours_s": t_ours,
            "ours_with_history_s": t_ours_hist,
            "scipy_dop853_rtol1e-9_s": t_base,
            "speedup": t_base / t_ours,
            "speedup_with_history": t_base / t_ours_hist,
            "stance_time_reference_s": t_ref,
            "stance_time_rel_error_ours": err_ours,
            "stance_time_rel_error_scipy": err_base,
            "first_call_s": first_call_s,
            "method": f"numba fixed-step 8th-order Dormand-Prince RK, h = tau/8 = {default_step_s(P):.3g} s "
            "(energy-checked, steps refined only near a singular leg), Hermite + Newton event location on the last "
            "step",
        },
        "fig3_map": {
            "speeds_m_per_s": SPEEDS,
            "n_betas": len(BETAS),
            "ours_s": t_map,
            "n_fixed_points": len(pts),
            "n_stable": sum(p.stable for p in pts),
            "scipy_subset_jobs": len(subset),
            "scipy_subset_s": t_base_subset,
            "scipy_full_map_extrapolated_s": t_base_map_est,
            "speedup_extrapolated": t_base_map_est / t_map,
            "max_alpha_star_difference_ours_vs_scipy_rad": agree,
        },
        "default_condition": {
            "stance_time_s": res.stance_time_s,
            "flight_time_s": res.flight_time_s,
            "period_s": res.period_s,
            "liftoff_angle_deg": math.degrees(res.liftoff_angle_rad),
            "apex_height_m": res.apex_height_m,
            "mean_forward_speed_m_per_s": res.mean_forward_speed_m_per_s,
            "next_alpha_deg": math.degrees(res.next_alpha_rad),
            "rim_roll_deg": math.degrees(res.rim_roll_rad),
            "arc_margin_deg": math.degrees(res.arc_margin_rad),
            "max_ground_force_n": res.max_ground_force_n,
            "fixed_point_alpha_star_deg_at_beta_58": math.degrees(fp0.alpha_rad),
            "fixed_point_eigenvalue": fp0.eigenvalue,
            "fixed_point_stable": fp0.stable,
            "fixed_point_residual_rad": fp0.residual_rad,
            "eigenvalue_step_study": [[s, lam] for s, lam in study],
            "beta_star_deg_for_alpha_44": math.degrees(beta_star),
            "eigenvalue_at_alpha_44_beta_star": lam_44,
        },
        "stiffness_evidence": {
            "one_leg_16.2_cause_at_default": one.cause.value,
            "one_leg_16.2_fixed_points_at_1.5_m_per_s_over_101_betas": one_fps,
            "both_legs_32.4_fixed_points_at_1.5_m_per_s_over_101_betas": two_fps,
        },
    }
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(results, indent=2) + "\n")
    print(json.dumps(results, indent=2))
    return results


if __name__ == "__main__":
    parse_cli(__doc__)
    main()
