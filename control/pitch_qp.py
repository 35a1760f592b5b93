"""The pitch QP: each tick, torque corrections on the tail and the hips that drive the estimated pitch and pitch
rate back to target, on top of the joint servos' nominal torques, within the tail's stops, velocity and torque
limits and the hips' torque limits.

Model (rebuilt every tick from Pinocchio on the controller's own model, :func:`pitch_model`): with the nominal
torques tau0 from the servos and corrections dtau on the tail and on both hips,

    qdd = K (tau0 + S dtau - b(q, v))

* flight: K = M^-1. This is the centroidal dynamics of a free-falling robot: gravity has no moment about the
  COM, so A_G qdd + dA_G v has zero angular part for any torques; the tail and hips can only trade angular
  momentum with the body (``tests/test_control_pitch_qp.py`` checks the conservation).
* stance: the arcs roll on the ground, a constraint J qdd = 0 on the contact points (the rim's lowest point of
  each arc): K = M^-1 - M^-1 J^T (J M^-1 J^T + eps I)^-1 J M^-1, the ground force acting through the constraint.

The pitch acceleration and the tail acceleration are then affine in dtau = (dtau_t, dtau_h):
pitch_acc = g0 + g_t dtau_t + g_h dtau_h, tail_acc = a0 + k_tt dtau_t + k_th dtau_h.

Target: pitch_acc* = -kp (pitch - target) - kd pitch_rate. Cost: w_p (pitch_acc - pitch_acc*)^2 + w_t dtau_t^2
+ w_h dtau_h^2. Constraints (rows of A; its sparsity is fixed, its values change every tick):

  1. tail stops over a short horizon T_h [rad]: lo + m <= q_t + qd_t T_h + 1/2 T_h^2 tail_acc <= hi - m
  2. tail velocity [rad/s]: -v_max <= qd_t + T_c tail_acc <= v_max
  3. tail torque: the drive's limits on tau0_t + dtau_t (voltage and current, at the present speed)
  4. hip torque: the drives' limits on tau0_h + dtau_h for both hips, and |dtau_h| <= the correction limit

Constraints 1 and 2 both bound the one tail acceleration y = a0 + k_tt dtau_t + k_th dtau_h, so they form one row
of the QP (normalised to unit coefficients), and the torque boxes fix the range y can reach. The row's interval is the stop interval intersected
with what the drives can reach (if the tail is already too close to a stop to be kept off it, the row asks for
the most braking the drives can give, less 0.1 %), then with the velocity interval if that still intersects (the
stop has priority). So the limits stay hard, no slack is needed, and the problem is always feasible.

OSQP is set up once and warm-started. Bounds are checked before each update: OSQP 1.x keeps the previous data
and reports "solved" when an update fails validation. Callers must check :attr:`QpResult.solved`; the controller's
fallback for an unsolved tick is no correction (the servos' nominal torques alone).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import scipy.sparse as sp

from kangaroo_pin.errors import check_range

CONSTRAINT_NAMES: tuple[str, ...] = ("tail_stop", "tail_velocity", "tail_torque", "hip_torque")


@dataclass(frozen=True)
class PitchQpConfig:
    """Weights, gains and limits of the pitch QP (SI units)."""

    kp_per_s2: float = 150.0  # pitch stiffness of the target dynamics [1/s^2]
    kd_per_s: float = 25.0  # pitch damping [1/s]
    flight_gain_scale: float = 1.0  # flight uses (kp, kd) x this (the tail's range is small)
    w_pitch: float = 1.0
    w_tail: float = 1e-1  # flight: the tail is the pitch actuator [1/(N m)^2] (small beside w_p g_t^2 ~ 1e2)
    w_tail_stance: float = 1e2  # stance: the tail follows its return profile, the hips correct the pitch
    w_hip: float = 1e-1
    stop_horizon_s: float = 0.03
    stop_margin_rad: float = math.radians(4.0)
    tail_velocity_limit_rad_per_s: float = 25.0
    hip_correction_limit_nm: float = 6.0

    def __post_init__(self) -> None:
        check_range("kp_per_s2", self.kp_per_s2, 0.0, 1e5)
        check_range("kd_per_s", self.kd_per_s, 0.0, 1e4)
        check_range("stop_horizon_s", self.stop_horizon_s, 0.0, 1.0, low_open=True)
        check_range("hip_correction_limit_nm", self.hip_correction_limit_nm, 0.0, 100.0)
        for name in ("w_pitch", "w_tail", "w_tail_stance", "w_hip"):
            check_range(name, getattr(self, name), 0.0, 1e12, low_open=True)


@dataclass(frozen=True, slots=True)
class PitchModel:
    """pitch_acc = g0 + g_t dtau_t + g_h dtau_h; tail_acc = a0 + k_tt dtau_t + k_th dtau_h [rad/s^2, per N m]."""

    g0: float
    g_t: float
    g_h: float
    a0: float
    k_tt: float
    k_th: float


@dataclass(frozen=True, slots=True)
class QpResult:
    """What the QP returned. Never act on ``x`` unless ``solved``.

    Attributes:
        solved: OSQP reported an optimal solution and the inputs were valid.
        status: OSQP's status text, or why the problem was not handed to it.
        x: (tail torque correction, hip torque correction for each hip) [N m]; NaN when not solved.
        solve_time_s: OSQP's solve time [s] (0 when not run).
        primal_residual, dual_residual: OSQP's residuals.
        active: names of the constraints at a bound.
        pitch_acc_target_rad_per_s2 / pitch_acc_predicted_rad_per_s2: what the cost tracked and what the model
            predicts with the correction (NaN when not solved).
        stop_reachable: False when no admissible torque could keep the tail off its stop margin this tick
            (the QP then brakes as hard as the drives allow).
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


class PitchQp:
    """The OSQP problem, set up once; :meth:`solve` updates its data and warm-starts from the last solution.

    Per tick the data go straight to OSQP's compiled solver object (``osqp.OSQP()._solver``, the object the Python
    wrapper's own ``update``/``solve`` call): the wrapper adds about 40 us a tick of pure-Python work (a
    deprecation warning, the bound clipping done here already, a derivative cache, a namespace of the solver's
    info) and nothing to the numbers. If an OSQP release no longer has that object, the wrapper is used.
    """

    def __init__(self, config: PitchQpConfig | None = None) -> None:
        import osqp

        self.config = config or PitchQpConfig()
        # variables (dtau_t, dtau_h); rows: tail acceleration (k_tt, k_th) x scale, tail torque, hip torque
        A = np.array([[1.0, 1.0], [1.0, 0.0], [0.0, 1.0]])
        self._A = sp.csc_matrix(A)
        P = sp.triu(sp.csc_matrix(np.ones((2, 2))), format="csc")
        self._solver = osqp.OSQP()
        self._solver.setup(P, np.zeros(2), self._A, -np.ones(3), np.ones(3), verbose=False, warm_starting=True,
                           polishing=False, eps_abs=1e-6, eps_rel=1e-6, max_iter=10000, adaptive_rho_interval=25)
        ext = getattr(self._solver, "_solver", None)
        self._ext = ext if all(hasattr(ext, a) for a in ("update_data_vec", "update_data_mat", "solve", "info",
                                                           "solution")) else None
        self._infty = float(self._solver.constant("OSQP_INFTY"))
        # preallocated problem data (OSQP copies them in at each update)
        self._q = np.zeros(2)
        self._l = np.zeros(3)
        self._u = np.zeros(3)
        self._Px = np.zeros(3)
        self._Ax = np.array([1.0, 1.0, 1.0, 1.0])
        self.solves = 0
        self.failures = 0

    def _run_osqp(self):
        """Hand the preallocated data to OSQP and solve: (status_val, status, x or None, solve_time [s], prim_res,
        dual_res, iterations, wall time [s])."""
        ext = self._ext
        if ext is None:  # the public wrapper (same data, same solver)
            self._solver.update(Px=self._Px, q=self._q, Ax=self._Ax, l=self._l, u=self._u)
            t0 = time.perf_counter()
            res = self._solver.solve(raise_error=False)
            wall = time.perf_counter() - t0
            info = res.info
            return (info.status_val, info.status, res.x, info.solve_time, info.prim_res, info.dual_res, info.iter,
                    wall)
        ext.update_data_vec(q=self._q, l=self._l, u=self._u)
        ext.update_data_mat(P_x=self._Px, P_i=None, A_x=self._Ax, A_i=None)
        t0 = time.perf_counter()
        ext.solve()
        wall = time.perf_counter() - t0
        info = ext.info
        return (info.status_val, info.status, ext.solution.x, info.solve_time, info.prim_res, info.dual_res,
                info.iter, wall)

    def solve(self, model: PitchModel, *, pitch_rad: float, pitch_rate_rad_per_s: float, target_rad: float,
              tail_rad: float, tail_rate_rad_per_s: float, tail_limits_rad: tuple[float, float],
              tail_torque_bounds_nm: tuple[float, float], hip_torque_bounds_nm: tuple[float, float],
              control_period_s: float, stance: bool = False) -> QpResult:
        """Solve for (dtau_t, dtau_h).

        ``tail_torque_bounds_nm`` and ``hip_torque_bounds_nm`` are the admissible *corrections*: the drive limits
        minus the nominal torque (for the hips: the tighter of the two hips, and the correction limit).
        """
        c = self.config
        self.solves += 1
        k = 1.0 if stance else c.flight_gain_scale
        target = -k * (c.kp_per_s2 * (pitch_rad - target_rad) + c.kd_per_s * pitch_rate_rad_per_s)
        tl, th = tail_torque_bounds_nm
        hl, hh = hip_torque_bounds_nm
        if tl > th or hl > hh:
            self.failures += 1
            bad = tuple(n for n, b in (("tail_torque", tl > th), ("hip_torque", hl > hh)) if b)
            return _unsolved(f"inconsistent bounds on {', '.join(bad)}: lower above upper", target, bad)
        g0, g_t, g_h, a0, k_tt, k_th = model.g0, model.g_t, model.g_h, model.a0, model.k_tt, model.k_th
        # a correction whose box is a point is fixed, not optimised: it moves into the constants (OSQP's ADMM
        # stalls when a pinned variable also appears, with a large coefficient, in another row)
        pin_t, pin_h = (th - tl) <= 1e-12, (hh - hl) <= 1e-12
        if pin_t or pin_h:
            ft, fh = (tl if pin_t else 0.0), (hl if pin_h else 0.0)
            g0, g_t, g_h, a0, k_tt, k_th = (g0 + g_t * ft + g_h * fh, 0.0 if pin_t else g_t, 0.0 if pin_h else g_h,
                                            a0 + k_tt * ft + k_th * fh, 0.0 if pin_t else k_tt,
                                            0.0 if pin_h else k_th)
            if pin_t:
                tl = th = 0.0
            if pin_h:
                hl = hh = 0.0
        else:
            ft = fh = 0.0
        gt, gh, wp = g_t, g_h, c.w_pitch
        p00 = 2.0 * (wp * gt * gt + (c.w_tail_stance if stance else c.w_tail))
        p01 = 2.0 * wp * gt * gh
        p11 = 2.0 * (wp * gh * gh + c.w_hip)
        e0 = 2.0 * wp * (g0 - target)
        q0, q1 = e0 * gt, e0 * gh
        isf = math.isfinite
        if not (isf(p00) and isf(p01) and isf(p11) and isf(q0) and isf(q1) and isf(a0) and isf(k_tt) and isf(k_th)
                and isf(tl) and isf(th) and isf(hl) and isf(hh) and isf(tail_rad) and isf(tail_rate_rad_per_s)):
            self.failures += 1
            return _unsolved("non-finite problem data", target)
        Th, Tc = c.stop_horizon_s, control_period_s
        h2 = 0.5 * Th * Th
        # the tail accelerations the drives can reach with these boxes
        y_lo = a0 + (0 + min(k_tt * tl, k_tt * th) + min(k_th * hl, k_th * hh))
        y_hi = a0 + (0 + max(k_tt * tl, k_tt * th) + max(k_th * hl, k_th * hh))
        lo, hi = tail_limits_rad[0] + c.stop_margin_rad, tail_limits_rad[1] - c.stop_margin_rad
        drift = tail_rad + tail_rate_rad_per_s * Th
        s_lo, s_hi = (lo - drift) / h2, (hi - drift) / h2  # stop interval for y
        reachable = s_lo <= y_hi and s_hi >= y_lo
        if not reachable:
            # the tail is too close to a stop to be kept off its margin: brake as hard as the drives allow, away
            # from it. That decision is exact (the corner of the boxes that maximises the braking), so it is made
            # here rather than by the solver, which stalls on such one-point feasible sets
            up = s_lo > y_hi
            x0 = (th if k_tt >= 0 else tl) if up else (tl if k_tt >= 0 else th)
            x1 = (hh if k_th >= 0 else hl) if up else (hl if k_th >= 0 else hh)
            pred = g0 + g_t * x0 + g_h * x1
            return QpResult(True, "braking at the tail stop", np.array([x0 + ft, x1 + fh]), 0.0, 0.0, 0.0,
                            ("tail_stop",), target, pred, False, 0)
        s_lo, s_hi = max(s_lo, y_lo), min(s_hi, y_hi)
        vmax = c.tail_velocity_limit_rad_per_s
        v_lo, v_hi = (-vmax - tail_rate_rad_per_s) / Tc, (vmax - tail_rate_rad_per_s) / Tc
        if v_lo <= s_hi and v_hi >= s_lo:  # the velocity limit as well, when it is compatible with the stop row
            binding = "tail_stop" if (s_lo > v_lo or s_hi < v_hi) else "tail_velocity"
            v_lo, v_hi = max(v_lo, s_lo), min(v_hi, s_hi)
        else:
            binding = "tail_stop"
            v_lo, v_hi = s_lo, s_hi
        # the acceleration row normalised to unit coefficients (well conditioned whatever k is); dropped when the
        # corrections cannot change the tail's acceleration at all
        nk = math.hypot(k_tt, k_th)
        if nk > 1e-9:
            r0, r1, r2, r3 = k_tt / nk, k_th / nk, (v_lo - a0) / nk, (v_hi - a0) / nk
        else:
            r0, r1, r2, r3 = 1.0, 0.0, -math.inf, math.inf
        # bounds clipped to +-1e30 (OSQP's infinity), upper never below lower
        l0, l1, l2 = min(max(r2, -1e30), 1e30), min(max(tl, -1e30), 1e30), min(max(hl, -1e30), 1e30)
        u0, u1, u2 = min(max(r3, -1e30), 1e30), min(max(th, -1e30), 1e30), min(max(hh, -1e30), 1e30)
        inf = self._infty
        ql, qu, qq, Px, Ax = self._l, self._u, self._q, self._Px, self._Ax
        qq[0], qq[1] = q0, q1
        ql[0], ql[1], ql[2] = max(l0, -inf), max(l1, -inf), max(l2, -inf)
        qu[0], qu[1], qu[2] = min(max(u0, l0), inf), min(max(u1, l1), inf), min(max(u2, l2), inf)
        # CSC order of A: column 0 rows (0, 1), column 1 rows (0, 2)
        Ax[0], Ax[2] = r0, r1
        # P's upper triangle in CSC order: (0,0), (0,1), (1,1)
        Px[0], Px[1], Px[2] = p00, p01, p11
        status_val, status, xs, solve_time, prim_res, dual_res, iters, wall = self._run_osqp()
        if xs is not None:
            x0, x1 = float(xs[0]), float(xs[1])
        solved = status_val == 1 and xs is not None and math.isfinite(x0) and math.isfinite(x1)
        if not solved:
            self.failures += 1
            return QpResult(False, str(status), np.full(2, np.nan), float(solve_time), float(prim_res),
                            float(dual_res), (), target, iterations=int(iters))
        if pin_t:
            x0 = 0.0
        if pin_h:
            x1 = 0.0
        ax0 = r0 * x0 + r1 * x1
        at0 = abs(ax0 - l0) <= 1e-6 * max(1.0, abs(u0)) or abs(ax0 - u0) <= 1e-6 * max(1.0, abs(u0))
        at1 = abs(x0 - l1) <= 1e-6 * max(1.0, abs(u1)) or abs(x0 - u1) <= 1e-6 * max(1.0, abs(u1))
        at2 = abs(x1 - l2) <= 1e-6 * max(1.0, abs(u2)) or abs(x1 - u2) <= 1e-6 * max(1.0, abs(u2))
        active = tuple(n for n, a in ((binding, at0), ("tail_torque", at1), ("hip_torque", at2)) if a)
        pred = g0 + g_t * x0 + g_h * x1
        return QpResult(True, str(status), np.array([x0 + ft, x1 + fh]), float(solve_time) or wall, float(prim_res),
                        float(dual_res), active, target, pred, reachable, int(iters))


# ---------------------------------------------------------------- the pitch model from Pinocchio
_LOWER_MASK: dict[int, np.ndarray] = {}
_EPS_EYE: dict[tuple[int, float], np.ndarray] = {}


def _lower_mask(n: int) -> np.ndarray:
    """(n, n) bool, True strictly below the diagonal (cached)."""
    m = _LOWER_MASK.get(n)
    if m is None:
        m = _LOWER_MASK[n] = np.tril(np.ones((n, n), dtype=bool), -1)
    return m


def constrained_operator(Minv: np.ndarray, J: np.ndarray | None, eps: float = 1e-8) -> np.ndarray:
    """K with qdd = K (tau - b): M^-1 in flight, the contact-constrained operator in stance."""
    return _constrained(Minv, J, eps)[0]


def _constrained(Minv: np.ndarray, J: np.ndarray | None, eps: float = 1e-8):
    """(K, M^-1 J^T, J M^-1 J^T + eps I) (the last two None in flight), so that callers reuse the products."""
    if J is None or len(J) == 0:
        return Minv, None, None
    MJ = Minv @ J.T
    key = (J.shape[0], eps)
    reg = _EPS_EYE.get(key)
    if reg is None:
        reg = _EPS_EYE[key] = eps * np.eye(J.shape[0])
    G = J @ MJ
    G += reg
    return Minv - MJ @ np.linalg.solve(G, MJ.T), MJ, G


def pitch_model(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray, tau_nominal: np.ndarray, *, ip: int,
                it: int, ih: tuple[int, int], contact_jacobian: np.ndarray | None = None,
                contact_drift: np.ndarray | None = None) -> PitchModel:
    """The affine pitch / tail acceleration model for torque corrections (see the module docstring).

    ``contact_drift`` is J-dot v of the contact rows (the contact points' acceleration at qdd = 0: the rolling
    arc's centripetal terms, ~r w^2 ~ 10 m/s^2 in a stance); the constraint is J qdd + J-dot v = 0.
    """
    Minv = np.array(pin.computeMinverse(model, data, q))
    np.copyto(Minv, Minv.T, where=_lower_mask(model.nv))  # Pinocchio fills the upper triangle
    b = pin.nonLinearEffects(model, data, q, v)
    K, MJ, G = _constrained(Minv, contact_jacobian)
    a = K @ (tau_nominal - b)
    if MJ is not None and contact_drift is not None:
        a -= MJ @ np.linalg.solve(G, contact_drift)  # the constraint's own M^-1 J^T and J M^-1 J^T + eps I
    kp, kt = K[ip].tolist(), K[it].tolist()  # the pitch and tail rows, as floats
    return PitchModel(float(a[ip]), kp[it], kp[ih[0]] + kp[ih[1]], float(a[it]), kt[it], kt[ih[0]] + kt[ih[1]])
