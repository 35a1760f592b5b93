"""The pitch QP: each tick, torque corrections on the tail and the hips that drive the estimated pitch and pitch
rate back to target, on top of the joint servos' nominal torques, within the tail's stops, velocity and torque
limits and the hips' torque limits.

Two steps, as in mink's ``build_ik`` / ``solve_ik``:

* :func:`build_problem` turns the pitch model (:mod:`kangaroo_pin.control.pitch_model`: pitch_acc = g0 + g_t
  dtau_t + g_h dtau_h, tail_acc = a0 + k_tt dtau_t + k_th dtau_h), the estimated state and the bounds into the
  QP's matrices and vectors (:class:`PitchQpProblem`), pure arithmetic;
* :meth:`PitchQp.solve_problem` solves them and reads the answer back (:class:`QpResult`). :meth:`PitchQp.solve`
  does both. The solver is ``PitchQpConfig.solver``: ``"exact"`` (the default), the exact active-set solve of
  :mod:`kangaroo_pin.control.qp_kernels` (two variables, three rows: the minimiser is one of a few closed-form
  candidates), or ``"osqp"``, OSQP (set up once, warm-started; ADMM to its 1e-6 tolerances), the reference the
  exact solve is held to (``tests/test_qp_kernels.py``).

Target: pitch_acc* = -kp (pitch - target) - kd pitch_rate. Cost: w_p (pitch_acc - pitch_acc*)^2 + w_t dtau_t^2
+ w_h dtau_h^2. Constraints (rows of A; its sparsity is fixed, its values change every tick):

  1. tail stops over a short horizon T_h [rad]: lo + m <= q_t + qd_t T_h + 1/2 T_h^2 tail_acc <= hi - m
  2. tail velocity [rad/s]: -v_max <= qd_t + T_c tail_acc <= v_max
  3. tail torque: the drive's limits on tau0_t + dtau_t (voltage and current, at the present speed)
  4. hip torque: the drives' limits on tau0_h + dtau_h for both hips, and |dtau_h| <= the correction limit

Constraints 1 and 2 both bound the one tail acceleration y = a0 + k_tt dtau_t + k_th dtau_h, so they form one row
of the QP (normalised to unit coefficients), and the torque boxes fix the range y can reach. The row's interval
is the stop interval intersected with what the drives can reach, then with the velocity interval if that still
intersects (the stop has priority). If the tail is already too close to a stop to be kept off it, no QP is
solved: the answer is the most braking the drives can give (an exact corner of the boxes). So the limits stay
hard, no slack is needed, and the problem is always feasible.

Invalid data (non-finite numbers, a lower bound above an upper one) are never handed to a solver (OSQP 1.x keeps
the previous data and reports "solved" when an update fails validation). Callers must check :attr:`QpResult.solved`;
the controller's fallback for an unsolved tick is no correction (the servos' nominal torques alone).
"""

from __future__ import annotations

import math
import signal
import time
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import osqp
import scipy.sparse as sp

from kangaroo_pin.control.pitch_model import PitchModel, constrained_operator, pitch_model
from kangaroo_pin.control.qp_kernels import (
    BUILT_BRAKING,
    BUILT_INVALID,
    BUILT_SOLVED,
    STATUS_SOLVED,
    build_and_solve,
    solve_exact,
)
from kangaroo_pin.errors import ParameterError, check_range
from kangaroo_pin.estimation.kernels import frozen_record
from kangaroo_pin.kernel_entry import entry_point

CONSTRAINT_NAMES: tuple[str, ...] = ("tail_stop", "tail_velocity", "tail_torque", "hip_torque")
#: The solvers ``PitchQpConfig.solver`` can name (module docstring).
QP_SOLVERS: tuple[str, ...] = ("exact", "osqp")
#: OSQP's infinity: bounds are clipped to +-this (``osqp.constant("OSQP_INFTY")``; a test checks it).
OSQP_INFINITY: float = 1e30
#: OSQP's absolute and relative tolerances (its termination criteria; the exact solve is held to OSQP within them).
OSQP_EPS_ABS: float = 1e-6
OSQP_EPS_REL: float = 1e-6

__all__ = [
    "CONSTRAINT_NAMES",
    "PitchModel",
    "PitchQp",
    "PitchQpConfig",
    "PitchQpProblem",
    "QP_SOLVERS",
    "QpResult",
    "build_problem",
    "constrained_operator",
    "pitch_model",
]


@dataclass(frozen=True)
class PitchQpConfig:
    """Weights, gains and limits of the pitch QP (SI units).

    Attributes:
        kp_per_s2, kd_per_s: the target pitch dynamics' stiffness [1/s^2] and damping [1/s].
        w_pitch: weight of the pitch-acceleration error [1/(rad/s^2)^2].
        w_tail: flight: weight of the tail correction [1/(N m)^2] (small beside w_p g_t^2 ~ 1e2: the tail is the
            pitch actuator); w_tail_stance: the same in stance (the tail follows its return profile).
        w_hip: weight of the hip correction [1/(N m)^2].
        stop_horizon_s: horizon of the tail-stop row [s]; stop_margin_rad: kept off each stop [rad].
        tail_velocity_limit_rad_per_s: the tail rate bound [rad/s].
        hip_correction_limit_nm: |dtau_h| bound in stance [N m].
        solver: ``"exact"`` (the compiled exact active-set solve) or ``"osqp"`` (module docstring).
    """

    kp_per_s2: float = 150.0
    kd_per_s: float = 25.0
    w_pitch: float = 1.0
    w_tail: float = 1e-1
    w_tail_stance: float = 1e2
    w_hip: float = 1e-1
    stop_horizon_s: float = 0.03
    stop_margin_rad: float = math.radians(4.0)
    tail_velocity_limit_rad_per_s: float = 25.0
    hip_correction_limit_nm: float = 6.0
    solver: str = "exact"

    def __post_init__(self) -> None:
        if self.solver not in QP_SOLVERS:
            raise ParameterError(f"qp.solver = {self.solver!r}; valid solvers: {', '.join(QP_SOLVERS)}")
        check_range("kp_per_s2", self.kp_per_s2, 0.0, 1e5)
        check_range("kd_per_s", self.kd_per_s, 0.0, 1e4)
        check_range("stop_horizon_s", self.stop_horizon_s, 0.0, 1.0, "s", low_open=True)
        check_range("stop_margin_rad", self.stop_margin_rad, 0.0, 0.5, "rad")
        check_range(
            "tail_velocity_limit_rad_per_s", self.tail_velocity_limit_rad_per_s, 0.0, 1e3, "rad/s", low_open=True
        )
        check_range("hip_correction_limit_nm", self.hip_correction_limit_nm, 0.0, 100.0, "N m")
        for name in ("w_pitch", "w_tail", "w_tail_stance", "w_hip"):
            check_range(name, getattr(self, name), 0.0, 1e12, low_open=True)


class PitchQpProblem(NamedTuple):
    """The QP of one tick: minimise 1/2 x^T P x + q^T x subject to l <= A x <= u, x = (dtau_t, dtau_h) [N m].
    Immutable (a named tuple: cheap to build every tick).

    A = [[a_t, a_h], [1, 0], [0, 1]]: the tail-acceleration row (``accel_row``, unit norm), the tail torque box,
    the hip torque box.

    Attributes:
        pitch_acc_target_rad_per_s2: what the cost tracks.
        P_upper: P's upper triangle (P00, P01, P11) [1/(N m)^2 units of the cost].
        q: the linear cost (q0, q1).
        accel_row: (a_t, a_h), A's first row.
        lower, upper: l and u, clipped to +-OSQP's infinity, upper never below lower.
        accel_limit: which limit the acceleration row stands for ("tail_stop" or "tail_velocity").
        fixed_nm: corrections fixed by a one-point box (moved into the constants, added back to the solution).
        pinned: (tail, hip) corrections fixed that way (their solution is 0 before ``fixed_nm``).
        pitch_row: (g0, g_t, g_h) after fixing: predicted pitch_acc = g0 + g_t x0 + g_h x1 [rad/s^2].
        braking_x: the stop cannot be kept: the braking corner (x0, x1) before ``fixed_nm``; no QP is solved.
        error: non-empty when the data are invalid (what is wrong); then nothing is solved.
        error_constraints: the constraints the error is about.
    """

    pitch_acc_target_rad_per_s2: float
    P_upper: tuple[float, float, float] = (0.0, 0.0, 0.0)
    q: tuple[float, float] = (0.0, 0.0)
    accel_row: tuple[float, float] = (1.0, 0.0)
    lower: tuple[float, float, float] = (0.0, 0.0, 0.0)
    upper: tuple[float, float, float] = (0.0, 0.0, 0.0)
    accel_limit: str = "tail_stop"
    fixed_nm: tuple[float, float] = (0.0, 0.0)
    pinned: tuple[bool, bool] = (False, False)
    pitch_row: tuple[float, float, float] = (0.0, 0.0, 0.0)
    braking_x: tuple[float, float] | None = None
    error: str = ""
    error_constraints: tuple[str, ...] = ()


@dataclass(frozen=True)
class QpResult:
    """What the QP returned. Never act on ``x`` unless ``solved``.

    Attributes:
        solved: the solver reported an optimal solution and the inputs were valid.
        status: the solver's status text, or why the problem was not handed to it.
        x: (tail torque correction, hip torque correction for each hip) [N m]; NaN when not solved.
        solve_time_s: the solve's time [s] (OSQP's own figure; the exact solve's call, wall time; 0 when not run).
        primal_residual, dual_residual: the solver's residuals (the largest bound violation; ||P x + q + A^T y||_inf
            with the multipliers y; the exact solve's are rounding).
        active: names of the constraints at a bound.
        pitch_acc_target_rad_per_s2 / pitch_acc_predicted_rad_per_s2: what the cost tracked and what the model
            predicts with the correction (NaN when not solved).
        stop_reachable: False when no admissible torque could keep the tail off its stop margin this tick
            (the QP then brakes as hard as the drives allow).
        iterations: OSQP's ADMM iterations (0 for the exact solve).
    """

    solved: bool
    status: str
    x: np.ndarray
    solve_time_s: float
    primal_residual: float
    dual_residual: float
    active: tuple[str, ...]
    pitch_acc_target_rad_per_s2: float
    pitch_acc_predicted_rad_per_s2: float = math.nan
    stop_reachable: bool = True
    iterations: int = 0


def _unsolved(status: str, target: float, active: tuple[str, ...] = ()) -> QpResult:
    return QpResult(False, status, np.full(2, np.nan), 0.0, math.nan, math.nan, active, target)


def _pin_fixed(model: PitchModel, tail_box: tuple[float, float], hip_box: tuple[float, float]):
    """A correction whose box is a point is fixed, not optimised: it moves into the model's constants (OSQP's
    ADMM stalls when a pinned variable also appears, with a large coefficient, in another row).
    Returns ((g0, g_t, g_h, a0, k_tt, k_th), tail box, hip box, (ft, fh), (pin_t, pin_h))."""
    g0, g_t, g_h, a0, k_tt, k_th = model.g0, model.g_t, model.g_h, model.a0, model.k_tt, model.k_th
    tl, th = tail_box
    hl, hh = hip_box
    pin_t, pin_h = (th - tl) <= 1e-12, (hh - hl) <= 1e-12
    if not (pin_t or pin_h):
        return (g0, g_t, g_h, a0, k_tt, k_th), (tl, th), (hl, hh), (0.0, 0.0), (False, False)
    ft, fh = (tl if pin_t else 0.0), (hl if pin_h else 0.0)
    coeffs = (
        g0 + g_t * ft + g_h * fh,
        0.0 if pin_t else g_t,
        0.0 if pin_h else g_h,
        a0 + k_tt * ft + k_th * fh,
        0.0 if pin_t else k_tt,
        0.0 if pin_h else k_th,
    )
    if pin_t:
        tl = th = 0.0
    if pin_h:
        hl = hh = 0.0
    return coeffs, (tl, th), (hl, hh), (ft, fh), (pin_t, pin_h)


def build_problem(
    config: PitchQpConfig,
    model: PitchModel,
    *,
    pitch_rad: float,
    pitch_rate_rad_per_s: float,
    target_rad: float,
    tail_rad: float,
    tail_rate_rad_per_s: float,
    tail_limits_rad: tuple[float, float],
    tail_torque_bounds_nm: tuple[float, float],
    hip_torque_bounds_nm: tuple[float, float],
    control_period_s: float,
    stance: bool = False,
) -> PitchQpProblem:
    """The QP's data for one tick (module docstring); no solver involved.

    Args:
        config: weights, gains, limits.
        model: the pitch model of this tick.
        pitch_rad, pitch_rate_rad_per_s: the estimated pitch [rad] and its rate [rad/s]; target_rad: its target.
        tail_rad, tail_rate_rad_per_s: the tail joint's angle [rad] and rate [rad/s].
        tail_limits_rad: the tail's stops (lower, upper) [rad].
        tail_torque_bounds_nm, hip_torque_bounds_nm: the admissible *corrections* [N m]: the drive limits minus
            the nominal torque (for the hips: the tighter of the two hips, and the correction limit).
        control_period_s: the tick [s] (the velocity row's horizon).
        stance: the stance weights (else flight's).
    """
    c = config
    target = -(c.kp_per_s2 * (pitch_rad - target_rad) + c.kd_per_s * pitch_rate_rad_per_s)
    tl, th = tail_torque_bounds_nm
    hl, hh = hip_torque_bounds_nm
    if tl > th or hl > hh:
        bad = tuple(n for n, b in (("tail_torque", tl > th), ("hip_torque", hl > hh)) if b)
        return PitchQpProblem(
            target, error=f"inconsistent bounds on {', '.join(bad)}: lower above upper", error_constraints=bad
        )
    (g0, g_t, g_h, a0, k_tt, k_th), (tl, th), (hl, hh), fixed, pinned = _pin_fixed(model, (tl, th), (hl, hh))
    wp = c.w_pitch
    p00 = 2.0 * (wp * g_t * g_t + (c.w_tail_stance if stance else c.w_tail))
    p01 = 2.0 * wp * g_t * g_h
    p11 = 2.0 * (wp * g_h * g_h + c.w_hip)
    e0 = 2.0 * wp * (g0 - target)
    q0, q1 = e0 * g_t, e0 * g_h
    data = (p00, p01, p11, q0, q1, a0, k_tt, k_th, tl, th, hl, hh, tail_rad, tail_rate_rad_per_s)
    if not all(map(math.isfinite, data)):
        return PitchQpProblem(target, error="non-finite problem data")
    Th, Tc = c.stop_horizon_s, control_period_s
    h2 = 0.5 * Th * Th
    # the tail accelerations the drives can reach with these boxes
    y_lo = a0 + (0 + min(k_tt * tl, k_tt * th) + min(k_th * hl, k_th * hh))
    y_hi = a0 + (0 + max(k_tt * tl, k_tt * th) + max(k_th * hl, k_th * hh))
    lo, hi = tail_limits_rad[0] + c.stop_margin_rad, tail_limits_rad[1] - c.stop_margin_rad
    drift = tail_rad + tail_rate_rad_per_s * Th
    s_lo, s_hi = (lo - drift) / h2, (hi - drift) / h2  # stop interval for y
    pitch_row = (g0, g_t, g_h)
    if not (s_lo <= y_hi and s_hi >= y_lo):
        # the tail is too close to a stop to be kept off its margin: brake as hard as the drives allow, away
        # from it. That decision is exact (the corner of the boxes that maximises the braking), so it is made
        # here rather than by the solver, which stalls on such one-point feasible sets
        up = s_lo > y_hi
        x0 = (th if k_tt >= 0 else tl) if up else (tl if k_tt >= 0 else th)
        x1 = (hh if k_th >= 0 else hl) if up else (hl if k_th >= 0 else hh)
        return PitchQpProblem(target, fixed_nm=fixed, pinned=pinned, pitch_row=pitch_row, braking_x=(x0, x1))
    s_lo, s_hi = max(s_lo, y_lo), min(s_hi, y_hi)
    vmax = c.tail_velocity_limit_rad_per_s
    v_lo, v_hi = (-vmax - tail_rate_rad_per_s) / Tc, (vmax - tail_rate_rad_per_s) / Tc
    if v_lo <= s_hi and v_hi >= s_lo:  # the velocity limit as well, when it is compatible with the stop row
        binding = "tail_stop" if (s_lo > v_lo or s_hi < v_hi) else "tail_velocity"
        v_lo, v_hi = max(v_lo, s_lo), min(v_hi, s_hi)
    else:
        binding = "tail_stop"
        v_lo, v_hi = s_lo, s_hi
    (r0, r1), (l0, l1, l2), (u0, u1, u2) = _constraint_rows(a0, k_tt, k_th, (v_lo, v_hi), (tl, th), (hl, hh))
    return PitchQpProblem(
        target, (p00, p01, p11), (q0, q1), (r0, r1), (l0, l1, l2), (u0, u1, u2), binding, fixed, pinned, pitch_row
    )


def _constraint_rows(
    a0: float,
    k_tt: float,
    k_th: float,
    accel_rad_per_s2: tuple[float, float],
    tail_box_nm: tuple[float, float],
    hip_box_nm: tuple[float, float],
) -> tuple[tuple[float, float], tuple[float, float, float], tuple[float, float, float]]:
    """The rows of A: the tail-acceleration row normalised to unit coefficients (well conditioned whatever k is;
    dropped when the corrections cannot change the tail's acceleration at all), then the two boxes; bounds clipped
    to OSQP's infinity, each upper bound at least its lower. Returns ((r0, r1), (l0, l1, l2), (u0, u1, u2))."""
    v_lo, v_hi = accel_rad_per_s2
    tl, th = tail_box_nm
    hl, hh = hip_box_nm
    nk = math.hypot(k_tt, k_th)
    if nk > 1e-9:
        r0, r1, r2, r3 = k_tt / nk, k_th / nk, (v_lo - a0) / nk, (v_hi - a0) / nk
    else:
        r0, r1, r2, r3 = 1.0, 0.0, -math.inf, math.inf
    inf = OSQP_INFINITY
    l0, l1, l2 = min(max(r2, -inf), inf), min(max(tl, -inf), inf), min(max(hl, -inf), inf)
    u0, u1, u2 = min(max(r3, -inf), inf), min(max(th, -inf), inf), min(max(hh, -inf), inf)
    return (r0, r1), (l0, l1, l2), (max(u0, l0), max(u1, l1), max(u2, l2))


#: OSQP's status when a SIGINT landed in its solve (``osqp.constant("OSQP_SIGINT")``). OSQP's C code installs its own
#: SIGINT handler for the length of a solve and puts the old one back afterwards: a Ctrl-C that lands there never
#: reaches Python's handler, and a run would go on to its end. :func:`deliver_swallowed_interrupt` sends it again.
OSQP_INTERRUPTED: int = int(osqp.constant("OSQP_SIGINT"))


def deliver_swallowed_interrupt(status_val: int) -> None:
    """Send this process the SIGINT an OSQP solve caught (status :data:`OSQP_INTERRUPTED`) once OSQP's handler is
    gone, so the caller's handler (Python's ``KeyboardInterrupt``, or :mod:`kangaroo_pin.interrupts`) sees it."""
    if status_val == OSQP_INTERRUPTED:
        signal.raise_signal(signal.SIGINT)


#: What the fast path uses of OSQP's compiled solver object (``OSQP()._solver``); :func:`fast_path_available`.
FAST_PATH_ATTRIBUTES: tuple[str, ...] = ("update_data_vec", "update_data_mat", "solve", "info", "solution")


def fast_path_available(solver: osqp.OSQP) -> bool:
    """True when ``solver`` has the compiled object :func:`_osqp_solve_private` drives (OSQP 1.x)."""
    ext = getattr(solver, "_solver", None)
    return ext is not None and all(hasattr(ext, a) for a in FAST_PATH_ATTRIBUTES)


def _osqp_solve_private(
    solver: osqp.OSQP, q: np.ndarray, lo: np.ndarray, up: np.ndarray, Px: np.ndarray, Ax: np.ndarray
) -> tuple[int, str, np.ndarray | None, float, float, float, int]:
    """Update and solve through OSQP's compiled solver object, the one the wrapper's own ``update`` / ``solve``
    call: (status_val, status, x, solve_time [s], prim_res, dual_res, iterations).

    The only place that reaches past OSQP's public API. Measured (``benchmarks/bench_qp_api.py``): the wrapper
    costs ~17 us a tick more (bound clipping done by :func:`build_problem` already, a derivative cache, a
    namespace of the solver's info) and gives bit-identical solutions; ``tests/test_control_pitch_qp.py`` fails
    when OSQP's internals no longer fit this function.
    """
    ext = solver._solver
    ext.update_data_vec(q=q, l=lo, u=up)
    ext.update_data_mat(P_x=Px, P_i=None, A_x=Ax, A_i=None)
    ext.solve()
    info = ext.info
    deliver_swallowed_interrupt(int(info.status_val))
    return info.status_val, info.status, ext.solution.x, info.solve_time, info.prim_res, info.dual_res, info.iter


def _osqp_solve_public(
    solver: osqp.OSQP, q: np.ndarray, lo: np.ndarray, up: np.ndarray, Px: np.ndarray, Ax: np.ndarray
) -> tuple[int, str, np.ndarray | None, float, float, float, int]:
    """The same through OSQP's public API (the reference, and the path when the fast one is not available)."""
    solver.update(q=q, l=lo, u=up, Px=Px, Ax=Ax)
    res = solver.solve(raise_error=False)
    info = res.info
    deliver_swallowed_interrupt(int(info.status_val))
    return info.status_val, info.status, res.x, info.solve_time, info.prim_res, info.dual_res, info.iter


class PitchQp:
    """The pitch QP's solver: the exact solve, or the OSQP problem set up once, whose data :meth:`solve_problem`
    updates and warm-starts from the last solution (``config.solver``). ``solves`` and ``failures`` count the
    calls and the unsolved answers.

    OSQP is driven through :func:`_osqp_solve_private` (its compiled solver object) when that is available, else
    through its public API: the same solver, the same numbers. It is set up for either solver (a user may switch
    ``solver`` for a comparison without building another controller).
    """

    def __init__(self, config: PitchQpConfig | None = None) -> None:
        self.config = config or PitchQpConfig()
        # variables (dtau_t, dtau_h); rows: tail acceleration (a_t, a_h), tail torque, hip torque
        A = sp.csc_matrix(np.array([[1.0, 1.0], [1.0, 0.0], [0.0, 1.0]]))
        P = sp.triu(sp.csc_matrix(np.ones((2, 2))), format="csc")
        self._solver = osqp.OSQP()
        self._solver.setup(
            P,
            np.zeros(2),
            A,
            -np.ones(3),
            np.ones(3),
            verbose=False,
            warm_starting=True,
            polishing=False,
            eps_abs=OSQP_EPS_ABS,
            eps_rel=OSQP_EPS_REL,
            max_iter=10000,
            adaptive_rho_interval=25,
        )
        # preallocated problem data (OSQP copies them in at each update)
        self._q = np.zeros(2)
        self._l = np.zeros(3)
        self._u = np.zeros(3)
        self._Px = np.zeros(3)
        self._Ax = np.array([1.0, 1.0, 1.0, 1.0])
        self._osqp_solve = _osqp_solve_private if fast_path_available(self._solver) else _osqp_solve_public
        self.solves = 0
        self.failures = 0
        self._kernel_config_of: PitchQpConfig | None = None
        self._kernel_config_array = np.zeros(9)
        # the kernel's entry point: its one array is the config's above, the rest floats and a bool
        self._build_and_solve = entry_point(build_and_solve, self._kernel_config_array, *([0.0] * 18), False)

    def solve(
        self,
        model: PitchModel,
        *,
        pitch_rad: float,
        pitch_rate_rad_per_s: float,
        target_rad: float,
        tail_rad: float,
        tail_rate_rad_per_s: float,
        tail_limits_rad: tuple[float, float],
        tail_torque_bounds_nm: tuple[float, float],
        hip_torque_bounds_nm: tuple[float, float],
        control_period_s: float,
        stance: bool = False,
    ) -> QpResult:
        """:func:`build_problem` with this QP's config and the keyword arguments (its arguments), then
        :meth:`solve_problem`. With the exact solver both in one compiled call
        (:func:`kangaroo_pin.control.qp_kernels.build_and_solve`, equal to the two within 1e-12)."""
        state = (pitch_rad, pitch_rate_rad_per_s, target_rad, tail_rad, tail_rate_rad_per_s)
        bounds = (tail_limits_rad, tail_torque_bounds_nm, hip_torque_bounds_nm, control_period_s, stance)
        if self.config.solver != "exact":
            return self.solve_problem(_build(self.config, model, state, bounds))
        (lim_lo, lim_hi), (tl, th), (hl, hh) = tail_limits_rad, tail_torque_bounds_nm, hip_torque_bounds_nm
        t0 = time.perf_counter()
        kind, x0, x1, pred, target, mask, velocity, prim, dual = self._build_and_solve(
            self._kernel_config(), model.g0, model.g_t, model.g_h, model.a0, model.k_tt, model.k_th,
            pitch_rad, pitch_rate_rad_per_s, target_rad, tail_rad, tail_rate_rad_per_s, lim_lo, lim_hi,
            tl, th, hl, hh, control_period_s, stance,
        )  # fmt: skip
        wall = time.perf_counter() - t0
        if kind == BUILT_INVALID:  # the readable path says what is wrong (and counts it)
            return self.solve_problem(_build(self.config, model, state, bounds))
        self.solves += 1
        if kind == BUILT_BRAKING:
            return QpResult(
                True, "braking at the tail stop", np.array([x0, x1]), 0.0, 0.0, 0.0, ("tail_stop",), target, pred,
                False, 0,
            )  # fmt: skip
        if kind != BUILT_SOLVED:
            self.failures += 1
            return QpResult(False, "primal infeasible", np.full(2, np.nan), wall, prim, dual, (), target)
        return frozen_record(  # QpResult(...) without its per-field __init__ (estimation.kernels.frozen_record)
            QpResult,
            {
                "solved": True,
                "status": "solved",
                "x": np.array([x0, x1]),
                "solve_time_s": wall,
                "primal_residual": prim,
                "dual_residual": dual,
                "active": _ACTIVE_NAMES[velocity][mask],
                "pitch_acc_target_rad_per_s2": target,
                "pitch_acc_predicted_rad_per_s2": pred,
                "stop_reachable": True,
                "iterations": 0,
            },
        )

    def _kernel_config(self) -> np.ndarray:
        """The config's numbers in :func:`~kangaroo_pin.control.qp_kernels.build_and_solve`'s order (cached)."""
        c = self.config
        if self._kernel_config_of is not c:
            self._kernel_config_array = np.array(
                [c.kp_per_s2, c.kd_per_s, c.w_pitch, c.w_tail, c.w_tail_stance, c.w_hip, c.stop_horizon_s,
                 c.stop_margin_rad, c.tail_velocity_limit_rad_per_s]
            )  # fmt: skip
            self._kernel_config_of = c
        return self._kernel_config_array

    def solve_problem(self, p: PitchQpProblem) -> QpResult:
        """Solve a built problem: (dtau_t, dtau_h) [N m] with what the solver reported (see :class:`QpResult`)."""
        self.solves += 1
        target = p.pitch_acc_target_rad_per_s2
        if p.error:
            self.failures += 1
            return _unsolved(p.error, target, p.error_constraints)
        g0, g_t, g_h = p.pitch_row
        ft, fh = p.fixed_nm
        if p.braking_x is not None:
            x0, x1 = p.braking_x
            return QpResult(
                True,
                "braking at the tail stop",
                np.array([x0 + ft, x1 + fh]),
                0.0,
                0.0,
                0.0,
                ("tail_stop",),
                target,
                g0 + g_t * x0 + g_h * x1,
                False,
                0,
            )
        solved, status, x0, x1, solve_time, prim_res, dual_res, iters = (
            self._solve_exact(p) if self.config.solver == "exact" else self._solve_osqp(p)
        )
        if not solved:
            self.failures += 1
            return QpResult(
                False, status, np.full(2, np.nan), solve_time, prim_res, dual_res, (), target, iterations=iters
            )
        if p.pinned[0]:
            x0 = 0.0
        if p.pinned[1]:
            x1 = 0.0
        active = _active_constraints(p, x0, x1)
        return QpResult(
            True,
            status,
            np.array([x0 + ft, x1 + fh]),
            solve_time,
            prim_res,
            dual_res,
            active,
            target,
            g0 + g_t * x0 + g_h * x1,
            True,
            iters,
        )

    def _solve_exact(self, p: PitchQpProblem) -> tuple[bool, str, float, float, float, float, float, int]:
        """The exact solve (:func:`kangaroo_pin.control.qp_kernels.solve_exact`): (solved, status, x0, x1,
        solve time [s], primal residual, dual residual, iterations)."""
        (p00, p01, p11), (q0, q1), (r0, r1) = p.P_upper, p.q, p.accel_row
        (l0, l1, l2), (u0, u1, u2) = p.lower, p.upper
        t0 = time.perf_counter()
        st, x0, x1, _, _, _, prim, dual = solve_exact(p00, p01, p11, q0, q1, r0, r1, l0, l1, l2, u0, u1, u2)
        wall = time.perf_counter() - t0
        if st != STATUS_SOLVED:
            return False, "primal infeasible", math.nan, math.nan, wall, math.nan, math.nan, 0
        return True, "solved", x0, x1, wall, prim, dual, 0

    def _solve_osqp(self, p: PitchQpProblem) -> tuple[bool, str, float, float, float, float, float, int]:
        """OSQP's solve, warm-started: (solved, status, x0, x1, solve time [s], residuals, iterations)."""
        ql, qu, qq, Px, Ax = self._l, self._u, self._q, self._Px, self._Ax
        (qq[0], qq[1]), (ql[0], ql[1], ql[2]), (qu[0], qu[1], qu[2]) = p.q, p.lower, p.upper
        r0, r1 = p.accel_row
        Ax[0], Ax[2] = r0, r1  # CSC order of A: column 0 rows (0, 1), column 1 rows (0, 2)
        Px[0], Px[1], Px[2] = p.P_upper  # P's upper triangle in CSC order: (0,0), (0,1), (1,1)
        t0 = time.perf_counter()
        status_val, status, xs, solve_time, prim_res, dual_res, iters = self._osqp_solve(
            self._solver, qq, ql, qu, Px, Ax
        )
        wall = time.perf_counter() - t0
        x0 = x1 = math.nan
        if xs is not None:
            x0, x1 = float(xs[0]), float(xs[1])
        solved = status_val == 1 and math.isfinite(x0) and math.isfinite(x1)
        t = float(solve_time) if not solved else (float(solve_time) or wall)
        return solved, str(status), x0, x1, t, float(prim_res), float(dual_res), int(iters)


def _build(config: PitchQpConfig, model: PitchModel, state: tuple, bounds: tuple) -> PitchQpProblem:
    """:func:`build_problem` on :meth:`PitchQp.solve`'s packed arguments."""
    pitch, pitch_rate, target, tail, tail_rate = state
    limits, tail_box, hip_box, period, stance = bounds
    return build_problem(
        config,
        model,
        pitch_rad=pitch,
        pitch_rate_rad_per_s=pitch_rate,
        target_rad=target,
        tail_rad=tail,
        tail_rate_rad_per_s=tail_rate,
        tail_limits_rad=limits,
        tail_torque_bounds_nm=tail_box,
        hip_torque_bounds_nm=hip_box,
        control_period_s=period,
        stance=stance,
    )


def _active_names(accel_limit: str) -> tuple[tuple[str, ...], ...]:
    """The active constraints' names for each of :func:`~kangaroo_pin.control.qp_kernels.build_and_solve`'s
    active-set bit masks (in :func:`_active_constraints`' order)."""
    names = (accel_limit, "tail_torque", "hip_torque")
    return tuple(tuple(n for k, n in enumerate(names) if mask >> k & 1) for mask in range(8))


#: by "the acceleration row stands for the velocity limit", then by active-set bits
_ACTIVE_NAMES = (_active_names("tail_stop"), _active_names("tail_velocity"))


def _active_constraints(p: PitchQpProblem, x0: float, x1: float) -> tuple[str, ...]:
    """Names of the rows at a bound (relative tolerance 1e-6) for the solution (x0, x1)."""
    (l0, l1, l2), (u0, u1, u2) = p.lower, p.upper
    r0, r1 = p.accel_row
    ax0 = r0 * x0 + r1 * x1
    at0 = abs(ax0 - l0) <= 1e-6 * max(1.0, abs(u0)) or abs(ax0 - u0) <= 1e-6 * max(1.0, abs(u0))
    at1 = abs(x0 - l1) <= 1e-6 * max(1.0, abs(u1)) or abs(x0 - u1) <= 1e-6 * max(1.0, abs(u1))
    at2 = abs(x1 - l2) <= 1e-6 * max(1.0, abs(u2)) or abs(x1 - u2) <= 1e-6 * max(1.0, abs(u2))
    return tuple(n for n, a in ((p.accel_limit, at0), ("tail_torque", at1), ("hip_torque", at2)) if a)
