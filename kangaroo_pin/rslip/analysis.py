"""The stride (return) map of the R-SLIP template: fixed points, their stability, basins of attraction, Fig. 3.

Energy is conserved over a stride and the next touchdown happens at the same landing angle beta, so the next
touchdown speed equals V_amp and the return map at fixed (V_amp, beta) is one-dimensional: alpha -> alpha_next.
A fixed point alpha* has alpha_next(alpha*) = alpha*; its eigenvalue is lambda = d alpha_next / d alpha at alpha*
(central difference), stable iff |lambda| < 1.

Root finding: the map is evaluated on a coarse alpha grid in one compiled call, sign changes of
alpha_next - alpha between neighbouring *successful* strides are bracketed and refined by Brent's method.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from kangaroo_pin.errors import ParameterError, check_range
from kangaroo_pin.params import RSlipParams
from kangaroo_pin.rslip import integrator as _int
from kangaroo_pin.rslip.stride import (
    DEFAULT_MAX_STANCE_TIME_S,
    DEFAULT_PARAMS,
    default_step_s,
    param_vector,
    validate_touchdown,
)

__all__ = [
    "FixedPoint",
    "MapPoint",
    "BasinResult",
    "next_alpha",
    "find_fixed_points",
    "periodic_landing_angle",
    "return_map_eigenvalue",
    "eigenvalue_step_study",
    "basin_of_attraction",
    "fixed_point_map",
    "DEFAULT_ALPHA_GRID_RAD",
]

DEFAULT_ALPHA_GRID_RAD: np.ndarray = np.radians(np.arange(0.25, 90.0, 0.5))
"""Coarse alpha grid for bracketing fixed points (0.5 deg spacing) [rad]."""

DEFAULT_EIGEN_STEP_RAD: float = 1e-5
"""Finite-difference half step for the eigenvalue [rad] (see eigenvalue_step_study: converged to ~1e-7)."""


@dataclass(frozen=True)
class FixedPoint:
    """A fixed point of the return map at (speed, beta).

    Attributes:
        speed_m_per_s, beta_rad: the condition; alpha_rad: the fixed touchdown angle alpha* [rad].
        eigenvalue: d alpha_next / d alpha at alpha* [-]; stable: |eigenvalue| < 1.
        residual_rad: alpha_next(alpha*) - alpha* [rad].
    """

    speed_m_per_s: float
    beta_rad: float
    alpha_rad: float
    eigenvalue: float
    stable: bool
    residual_rad: float


MapPoint = FixedPoint
"""A point of the Fig. 3 map is a fixed point."""


@dataclass(frozen=True)
class BasinResult:
    """Iterating strides from several initial alpha: where each one ends.

    Attributes:
        alpha0_rad: initial touchdown angles [rad]; final_alpha_rad: alpha after the last successful stride.
        strides_survived: successful strides (n_strides if none failed); converged: ended within tol of the target.
        target_alpha_rad: the fixed point tested (NaN if none given).
    """

    alpha0_rad: np.ndarray
    final_alpha_rad: np.ndarray
    strides_survived: np.ndarray
    converged: np.ndarray
    target_alpha_rad: float


class _Map:
    """alpha -> alpha_next at fixed (speed, beta), compiled kernels underneath."""

    def __init__(
        self, speed: float, beta: float, params: RSlipParams, step_s: float | None, max_stance_time_s: float
    ) -> None:
        self.speed = float(speed)
        self.beta = float(beta)
        self.p = param_vector(params, beta)
        self.h = default_step_s(params) if step_s is None else float(step_s)
        self.tmax = float(max_stance_time_s)

    def __call__(self, alpha: float) -> float:
        if not 0.0 < alpha < 0.5 * math.pi:
            return math.nan
        res = _int.next_touchdown_kernel(self.speed, float(alpha), self.beta, self.p, self.h, self.tmax)
        return float(res[1]) if res[0] == 0 else math.nan

    def scan(self, alphas: np.ndarray) -> np.ndarray:
        return _int.alpha_scan(
            self.speed, np.ascontiguousarray(alphas, dtype=float), self.beta, self.p, self.h, self.tmax
        )


def next_alpha(
    speed_m_per_s: float,
    alpha_rad: float,
    beta_rad: float,
    params: RSlipParams | None = None,
    *,
    step_s: float | None = None,
) -> float:
    """alpha_next of one stride [rad] (NaN if the stride fails)."""
    params = params if params is not None else DEFAULT_PARAMS
    validate_touchdown(speed_m_per_s, alpha_rad, beta_rad, params)
    return _Map(speed_m_per_s, beta_rad, params, step_s, DEFAULT_MAX_STANCE_TIME_S)(alpha_rad)


def periodic_landing_angle(
    speed_m_per_s: float,
    alpha_rad: float,
    params: RSlipParams | None = None,
    *,
    beta_min_rad: float = math.radians(30.0),
    beta_max_rad: float = math.radians(80.0),
    scan_step_rad: float = math.radians(0.5),
) -> float:
    """The landing angle beta [rad] that makes ``alpha_rad`` a fixed point of the return map at ``speed_m_per_s``
    (next_alpha(V, alpha, beta) = alpha): the template's periodic gait at that speed and velocity angle. The one
    nearest ``beta_min_rad`` in [beta_min_rad, beta_max_rad] (scanned in ``scan_step_rad``, then bracketed).

    Raises:
        ParameterError: no such landing angle in the range (the speed and angle admit no periodic gait there).
    """
    # here, not at the top: scipy.optimize is about a second of a process's start-up
    from scipy.optimize import brentq

    def gap(beta_rad: float) -> float:
        return next_alpha(speed_m_per_s, alpha_rad, beta_rad, params) - alpha_rad

    betas = np.arange(beta_min_rad, beta_max_rad + 0.5 * scan_step_rad, scan_step_rad)
    gaps = [gap(float(b)) for b in betas]
    for b0, b1, g0, g1 in zip(betas[:-1], betas[1:], gaps[:-1], gaps[1:]):
        if math.isfinite(g0) and math.isfinite(g1) and g0 * g1 <= 0.0:
            return float(b0) if g0 == 0.0 else float(brentq(gap, float(b0), float(b1), xtol=1e-12, rtol=1e-14))
    raise ParameterError(
        f"no landing angle in {math.degrees(beta_min_rad):.1f}..{math.degrees(beta_max_rad):.1f} deg makes alpha "
        f"{math.degrees(alpha_rad):.2f} deg periodic at {speed_m_per_s} m/s; valid: a speed and velocity angle "
        "the template has a fixed point for (kangaroo rslip fixed-points --speed V lists them)"
    )


def return_map_eigenvalue(
    speed_m_per_s: float,
    alpha_rad: float,
    beta_rad: float,
    params: RSlipParams | None = None,
    *,
    step_rad: float = DEFAULT_EIGEN_STEP_RAD,
    step_s: float | None = None,
) -> float:
    """d alpha_next / d alpha at alpha by central difference with half step step_rad [-] (NaN if a stride fails)."""
    params = params if params is not None else DEFAULT_PARAMS
    f = _Map(speed_m_per_s, beta_rad, params, step_s, DEFAULT_MAX_STANCE_TIME_S)
    return (f(alpha_rad + step_rad) - f(alpha_rad - step_rad)) / (2.0 * step_rad)


def eigenvalue_step_study(
    speed_m_per_s: float,
    alpha_rad: float,
    beta_rad: float,
    params: RSlipParams | None = None,
    steps_rad: Sequence[float] = (1e-2, 3e-3, 1e-3, 3e-4, 1e-4, 3e-5, 1e-5, 3e-6, 1e-6, 1e-7),
) -> list[tuple[float, float]]:
    """(step, eigenvalue) for a range of finite-difference steps: shows where the eigenvalue has converged."""
    return [
        (float(s), return_map_eigenvalue(speed_m_per_s, alpha_rad, beta_rad, params, step_rad=s)) for s in steps_rad
    ]


def _fixed_points(f: _Map, params: RSlipParams, alpha_grid: np.ndarray, xtol: float) -> list[FixedPoint]:
    # here, not at the top: scipy.optimize is about a second of a process's start-up, and only this search needs it
    from scipy.optimize import brentq

    a_next = f.scan(alpha_grid)
    d = a_next - alpha_grid
    out: list[FixedPoint] = []
    for i in range(alpha_grid.size - 1):
        d0, d1 = d[i], d[i + 1]
        if not (math.isfinite(d0) and math.isfinite(d1)) or d0 * d1 > 0.0:
            continue
        if d0 == 0.0 and i > 0 and d[i - 1] * d0 == 0.0:
            continue  # counted already
        lo, hi = float(alpha_grid[i]), float(alpha_grid[i + 1])
        try:
            root = (
                lo
                if d0 == 0.0
                else hi
                if d1 == 0.0
                else brentq(lambda a: f(a) - a, lo, hi, xtol=xtol, rtol=1e-15, maxiter=200)
            )
        except ValueError:  # a failure (NaN) inside the bracket
            continue
        resid = f(root) - root
        if not (math.isfinite(resid) and abs(resid) < 1e-8):
            continue  # a jump, not a root
        h = DEFAULT_EIGEN_STEP_RAD
        lam = (f(root + h) - f(root - h)) / (2.0 * h)
        out.append(
            FixedPoint(
                speed_m_per_s=f.speed,
                beta_rad=f.beta,
                alpha_rad=root,
                eigenvalue=lam,
                stable=bool(abs(lam) < 1.0),
                residual_rad=resid,
            )
        )
    return out


def find_fixed_points(
    speed_m_per_s: float,
    beta_rad: float,
    params: RSlipParams | None = None,
    *,
    alpha_grid_rad: np.ndarray | None = None,
    xtol_rad: float = 1e-13,
    step_s: float | None = None,
) -> list[FixedPoint]:
    """All fixed points alpha* of the return map at (V_amp, beta) on alpha in (0, pi/2), with their stability.

    Args:
        speed_m_per_s: touchdown speed [m/s]; beta_rad: landing angle [rad].
        alpha_grid_rad: coarse grid for bracketing (default 0.5 deg spacing); roots closer than one spacing apart
            may be missed.
        xtol_rad: Brent tolerance on alpha* [rad].
    """
    params = params if params is not None else DEFAULT_PARAMS
    validate_touchdown(speed_m_per_s, 0.25 * math.pi, beta_rad, params)
    grid = DEFAULT_ALPHA_GRID_RAD if alpha_grid_rad is None else np.sort(np.asarray(alpha_grid_rad, dtype=float))
    f = _Map(speed_m_per_s, beta_rad, params, step_s, DEFAULT_MAX_STANCE_TIME_S)
    return _fixed_points(f, params, grid, xtol_rad)


def basin_of_attraction(
    speed_m_per_s: float,
    beta_rad: float,
    alpha0_rad: Iterable[float],
    params: RSlipParams | None = None,
    *,
    n_strides: int = 50,
    target_alpha_rad: float = math.nan,
    tol_rad: float = 1e-6,
) -> BasinResult:
    """Iterate up to n_strides strides from each initial alpha and report where they end.

    A start is in the basin of the target fixed point if every stride succeeds and the last alpha is within
    tol_rad of it (energy is conserved, so the speed stays V_amp).
    """
    params = params if params is not None else DEFAULT_PARAMS
    check_range("n_strides", n_strides, 1, 100000)
    f = _Map(speed_m_per_s, beta_rad, params, None, DEFAULT_MAX_STANCE_TIME_S)
    a0 = np.asarray(list(alpha0_rad), dtype=float)
    final = np.full(a0.shape, math.nan)
    survived = np.zeros(a0.shape, dtype=int)
    for i, a in enumerate(a0):
        validate_touchdown(speed_m_per_s, a, beta_rad, params)
        cur = float(a)
        for _ in range(int(n_strides)):
            nxt = f(cur)
            if not math.isfinite(nxt):
                break
            cur = nxt
            survived[i] += 1
        final[i] = cur
    converged = (survived == n_strides) & (np.abs(final - target_alpha_rad) < tol_rad)
    return BasinResult(
        alpha0_rad=a0,
        final_alpha_rad=final,
        strides_survived=survived,
        converged=converged,
        target_alpha_rad=float(target_alpha_rad),
    )


def fixed_point_map(
    speeds_m_per_s: Sequence[float],
    betas_rad: Sequence[float] | np.ndarray | None = None,
    params: RSlipParams | None = None,
    *,
    progress: Callable[[list[tuple[float, float]]], Iterable] | None = None,
) -> list[FixedPoint]:
    """Fig. 3: fixed points over (alpha, beta) for each touchdown speed.

    Args:
        speeds_m_per_s: touchdown speeds [m/s].
        betas_rad: landing angles (default 101 values from 10 to 85 deg) [rad].
        progress: wraps the iterable of (speed, beta) jobs, e.g. a progress bar.
    """
    params = params if params is not None else DEFAULT_PARAMS
    betas = np.radians(np.linspace(10.0, 85.0, 101)) if betas_rad is None else np.asarray(betas_rad, dtype=float)
    jobs = [(float(v), float(b)) for v in speeds_m_per_s for b in betas]
    it: Iterable = progress(jobs) if progress is not None else jobs
    out: list[FixedPoint] = []
    for v, b in it:
        out.extend(find_fixed_points(v, b, params))
    return out
