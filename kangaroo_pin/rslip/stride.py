"""One stride of the R-SLIP template: touchdown -> stance -> lift-off -> ballistic flight -> next touchdown.

Conventions (docs/rslip.md has the sketch). x forward, z up; the rim centre is at x = 0 at touchdown.

* Touchdown velocity: speed ``speed_m_per_s`` (V_amp) at angle ``alpha_rad`` below the forward horizontal,
  velocity (V cos alpha, -V sin alpha); alpha in (0, pi/2).
* Landing angle ``beta_rad``: angle between the horizontal and the segment rim centre -> mass; at touchdown the
  mass is behind (-x) and above the rim centre. Then theta0 = pi/2 - beta + zeta/2, phi = phi0 and the hip height
  is z_TD = r (1 + sin beta). The ground contact (below the centre) lies on the rim's arc iff
  max(0, zeta - pi/2) < beta < pi/2: that is the valid range.
* Lift-off: the spring returns to rest (phi = phi0, crossing back; t = 0 itself is excluded). The lift-off angle is
  measured like beta but from the *forward* horizontal: the angle of the segment rim centre -> mass above the
  +x axis, so a fore-aft symmetric stance has liftoff angle = beta.
* Flight time runs from lift-off to the next touchdown, when the hip comes down through z_TD (same beta). Energy is
  conserved, so the next touchdown speed equals V_amp; the next alpha is the angle of the velocity there.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np

from kangaroo_pin.errors import ParameterError, StrideFailure, check_range
from kangaroo_pin.params import RSlipParams
from kangaroo_pin.robot.conventions import rslip_theta0_rad
from kangaroo_pin.rslip import integrator as _int

__all__ = [
    "FailureCause",
    "StrideResult",
    "stride",
    "touchdown_state",
    "default_step_s",
    "param_vector",
    "beta_range_rad",
    "DEFAULT_PARAMS",
]

DEFAULT_PARAMS: RSlipParams = RSlipParams()
"""Table I with the virtual leg of both legs in parallel (2 x 16.2 N·m/rad)."""

DEFAULT_STEPS_PER_TAU: float = 8.0
"""RK8 steps per stance time scale tau = min(sqrt(m r^2 / K), sqrt(r / g)) (h = 5.1 ms for Table I)."""

DEFAULT_HISTORY_POINTS: int = 100
"""Intervals of the uniform stance history grid unless the caller asks otherwise."""

DEFAULT_MAX_STANCE_TIME_S: float = 1.0
"""A stance longer than this counts as never leaving the ground [s] (the default stance lasts ~0.14 s)."""


class FailureCause(enum.Enum):
    """Why a stride failed (NONE: it did not)."""

    NONE = "none"
    MASS_HITS_GROUND = "mass_hits_ground"  # the hip (point mass) reaches z = 0 during stance
    MOTION_REVERSED = "motion_reversed"  # the mass moves backwards (xdot < 0) during stance or at lift-off
    NO_LIFTOFF = "no_liftoff"  # the spring does not return to rest within max_stance_time_s
    NEXT_TOUCHDOWN_NOT_REACHED = "next_touchdown_not_reached"  # the flight apex stays below z_TD
    GROUND_PULL = "ground_pull"  # the vertical ground force would turn negative: the rim would pull the ground
    LEG_SINGULAR = "leg_singular"  # |det J| / (r l_bar) = |cos theta + sin phi| < 1e-2: leg at a dead point
    INTEGRATION_INACCURATE = "integration_inaccurate"  # energy drift > 1e-7 over the stance (near-singular leg)


_STATUS_TO_CAUSE = {
    _int.OK: FailureCause.NONE,
    _int.HIT_GROUND: FailureCause.MASS_HITS_GROUND,
    _int.REVERSED: FailureCause.MOTION_REVERSED,
    _int.NO_LIFTOFF: FailureCause.NO_LIFTOFF,
    _int.PULLING: FailureCause.GROUND_PULL,
    _int.SINGULAR: FailureCause.LEG_SINGULAR,
    6: FailureCause.NEXT_TOUCHDOWN_NOT_REACHED,
    _int.INACCURATE: FailureCause.INTEGRATION_INACCURATE,
}


@dataclass(frozen=True)
class StrideResult:
    """Figures and time histories of one stride. SI units; NaN where the stride failed before that point.

    Attributes:
        speed_m_per_s, alpha_rad, beta_rad: the touchdown condition.
        cause: FailureCause.NONE if the stride reached the next touchdown.
        stance_time_s: touchdown -> lift-off [s].
        flight_time_s: lift-off -> next touchdown [s].
        liftoff_angle_rad: rim centre -> mass above the forward horizontal at lift-off [rad].
        apex_height_m: highest hip height in flight [m].
        period_s: stance + flight [s].
        stride_length_m: forward distance between successive touchdowns of the mass [m].
        mean_forward_speed_m_per_s: stride_length / period [m/s].
        next_speed_m_per_s, next_alpha_rad: the next touchdown condition.
        liftoff_velocity_m_per_s: (xdot, zdot) of the mass at lift-off [m/s].
        min_ground_force_n, max_ground_force_n: extremes of the vertical ground force over the stance [N].
        rim_roll_rad: clockwise rotation of the rim over the stance (x of the rim centre / r) [rad].
        arc_margin_rad: (pi/2 - beta) - rim_roll: the arc left beyond the contact at lift-off; negative means the
            rolling contact of Eq. (1) has passed the arc's free tip (Eq. (1) models a full circle; reported only).
        t_s, theta_rad, phi_rad, theta_dot_rad_per_s, phi_dot_rad_per_s, com_x_m, com_z_m: stance histories on a
            uniform grid from touchdown to lift-off (None if not requested).
        flight_t_s, flight_com_x_m, flight_com_z_m: the ballistic flight, time from lift-off (None if not requested).
    """

    speed_m_per_s: float
    alpha_rad: float
    beta_rad: float
    cause: FailureCause
    stance_time_s: float
    flight_time_s: float
    liftoff_angle_rad: float
    apex_height_m: float
    period_s: float
    stride_length_m: float
    mean_forward_speed_m_per_s: float
    next_speed_m_per_s: float
    next_alpha_rad: float
    liftoff_velocity_m_per_s: tuple[float, float]
    min_ground_force_n: float
    max_ground_force_n: float
    rim_roll_rad: float
    arc_margin_rad: float
    t_s: np.ndarray | None = None
    theta_rad: np.ndarray | None = None
    phi_rad: np.ndarray | None = None
    theta_dot_rad_per_s: np.ndarray | None = None
    phi_dot_rad_per_s: np.ndarray | None = None
    com_x_m: np.ndarray | None = None
    com_z_m: np.ndarray | None = None
    flight_t_s: np.ndarray | None = None
    flight_com_x_m: np.ndarray | None = None
    flight_com_z_m: np.ndarray | None = None

    @property
    def ok(self) -> bool:
        """True if the stride reached the next touchdown."""
        return self.cause is FailureCause.NONE

    def figures(self) -> dict[str, object]:
        """The scalar figures with unit-suffixed keys, angles in degrees (for the CLI / JSON)."""
        deg = math.degrees
        return {
            "ok": self.ok,
            "failure_cause": None if self.cause is FailureCause.NONE else self.cause.value,  # null: no failure
            "speed_m_per_s": self.speed_m_per_s,
            "alpha_deg": deg(self.alpha_rad),
            "beta_deg": deg(self.beta_rad),
            "stance_time_s": self.stance_time_s,
            "flight_time_s": self.flight_time_s,
            "period_s": self.period_s,
            "liftoff_angle_deg": deg(self.liftoff_angle_rad),
            "apex_height_m": self.apex_height_m,
            "stride_length_m": self.stride_length_m,
            "mean_forward_speed_m_per_s": self.mean_forward_speed_m_per_s,
            "next_speed_m_per_s": self.next_speed_m_per_s,
            "next_alpha_deg": deg(self.next_alpha_rad),
            "liftoff_velocity_x_m_per_s": self.liftoff_velocity_m_per_s[0],
            "liftoff_velocity_z_m_per_s": self.liftoff_velocity_m_per_s[1],
            "min_ground_force_n": self.min_ground_force_n,
            "max_ground_force_n": self.max_ground_force_n,
            "rim_roll_deg": deg(self.rim_roll_rad),
            "arc_margin_deg": deg(self.arc_margin_rad),
        }


def beta_range_rad(params: RSlipParams) -> tuple[float, float]:
    """Open interval of landing angles at which the rim's arc is the part touching the ground [rad]."""
    return max(0.0, params.zeta_rad - 0.5 * math.pi), 0.5 * math.pi


def validate_touchdown(speed_m_per_s: float, alpha_rad: float, beta_rad: float, params: RSlipParams) -> None:
    """Raise ParameterError (naming the valid range) for an impossible touchdown condition."""
    check_range("speed_m_per_s (V_amp)", speed_m_per_s, 0.0, 100.0, "m/s", low_open=True)
    try:
        check_range(
            "alpha_rad (touchdown velocity angle below the horizontal)",
            alpha_rad,
            0.0,
            0.5 * math.pi,
            "rad",
            low_open=True,
            high_open=True,
        )
    except ParameterError as exc:
        raise ParameterError(f"{exc} (= (0, 90) deg; got {math.degrees(float(alpha_rad)):.4g} deg)") from None
    lo, hi = beta_range_rad(params)
    try:
        check_range("beta_rad (landing angle)", beta_rad, lo, hi, "rad", low_open=True, high_open=True)
    except ParameterError as exc:
        raise ParameterError(
            f"{exc} (= ({math.degrees(lo):.4g}, {math.degrees(hi):.4g}) deg; got "
            f"{math.degrees(float(beta_rad)):.4g} deg): outside it the ground contact below the rim centre is not "
            f"on the rim's arc (zeta = {math.degrees(params.zeta_rad):.4g} deg), so the arc cannot touch down"
        ) from None


def param_vector(params: RSlipParams, beta_rad: float) -> np.ndarray:
    """The compiled kernels' parameter vector (m, r, l_bar, K, g, phi0, theta0)."""
    theta0 = rslip_theta0_rad(beta_rad, params.zeta_rad)
    return np.array(
        [
            params.mass_kg,
            params.rim_radius_m,
            params.l_bar_m,
            params.stiffness_nm_per_rad,
            params.gravity_m_per_s2,
            params.phi0_rad,
            theta0,
        ]
    )


def default_step_s(params: RSlipParams) -> float:
    """The integration step used unless the caller gives one [s]."""
    tau = min(
        math.sqrt(params.mass_kg * params.rim_radius_m**2 / params.stiffness_nm_per_rad),
        math.sqrt(params.rim_radius_m / params.gravity_m_per_s2),
    )
    return tau / DEFAULT_STEPS_PER_TAU


def touchdown_state(
    speed_m_per_s: float, alpha_rad: float, beta_rad: float, params: RSlipParams | None = None
) -> np.ndarray:
    """(theta, phi, theta_dot, phi_dot) at touchdown [rad, rad/s]; the spring is at rest."""
    params = params if params is not None else DEFAULT_PARAMS
    validate_touchdown(speed_m_per_s, alpha_rad, beta_rad, params)
    theta0 = rslip_theta0_rad(beta_rad, params.zeta_rad)
    thd, phd = _int.touchdown_rates(
        speed_m_per_s, alpha_rad, theta0, params.phi0_rad, params.rim_radius_m, params.l_bar_m
    )
    return np.array([theta0, params.phi0_rad, thd, phd])


def stride(
    speed_m_per_s: float,
    alpha_rad: float,
    beta_rad: float,
    params: RSlipParams | None = None,
    *,
    history: bool = True,
    history_points: int | None = None,
    step_s: float | None = None,
    max_stance_time_s: float = DEFAULT_MAX_STANCE_TIME_S,
    raise_on_failure: bool = False,
) -> StrideResult:
    """Simulate one stride from the touchdown condition (V_amp, alpha, beta).

    Args:
        speed_m_per_s: touchdown speed V_amp [m/s], > 0.
        alpha_rad: touchdown velocity angle below the forward horizontal [rad], in (0, pi/2).
        beta_rad: landing angle [rad], in beta_range_rad(params).
        params: the template (Table I defaults, virtual leg 2 x 16.2 N·m/rad).
        history: also return the stance histories (uniform grid) and the flight COM.
        history_points: number of intervals of the uniform stance history grid (default 100).
        step_s: integration step [s] (default: default_step_s(params)).
        max_stance_time_s: stance longer than this is reported as NO_LIFTOFF [s].
        raise_on_failure: raise StrideFailure (with ``.cause`` and ``.result``) instead of returning a failed result.
    """
    params = params if params is not None else DEFAULT_PARAMS
    validate_touchdown(speed_m_per_s, alpha_rad, beta_rad, params)
    check_range("max_stance_time_s", max_stance_time_s, 0.0, 1e3, "s", low_open=True)
    h = default_step_s(params) if step_s is None else check_range("step_s", step_s, 0.0, 0.1, "s", low_open=True)
    p = param_vector(params, beta_rad)
    res = _int.next_touchdown_kernel(
        float(speed_m_per_s), float(alpha_rad), float(beta_rad), p, h, float(max_stance_time_s)
    )
    cause = _STATUS_TO_CAUSE[int(res[0])]
    t_st = float(res[3])
    lo = _liftoff_figures(res, cause, params, p, beta_rad)
    x_lo, z_lo, vx, vz, roll, liftoff_angle, apex, arc_margin, t_f, period, length, mean_speed, v_next, a_next = lo
    hist: dict[str, np.ndarray | None] = {}
    if history and math.isfinite(t_st) and t_st > 0.0:
        flight = (t_f, x_lo, z_lo, vx, vz) if cause is FailureCause.NONE else None
        hist = _histories(speed_m_per_s, alpha_rad, beta_rad, params, p, t_st, history_points, flight)
    result = StrideResult(
        speed_m_per_s=float(speed_m_per_s),
        alpha_rad=float(alpha_rad),
        beta_rad=float(beta_rad),
        cause=cause,
        stance_time_s=t_st,
        flight_time_s=t_f,
        liftoff_angle_rad=liftoff_angle,
        apex_height_m=apex,
        period_s=period,
        stride_length_m=length,
        mean_forward_speed_m_per_s=mean_speed,
        next_speed_m_per_s=v_next,
        next_alpha_rad=a_next,
        liftoff_velocity_m_per_s=(vx, vz),
        min_ground_force_n=float(res[9]),
        max_ground_force_n=float(res[10]),
        rim_roll_rad=roll,
        arc_margin_rad=arc_margin,
        **hist,
    )
    if raise_on_failure and not result.ok:
        exc = StrideFailure(
            f"stride from V_amp = {speed_m_per_s} m/s, alpha = {math.degrees(alpha_rad):.4f} deg, beta = "
            f"{math.degrees(beta_rad):.4f} deg failed: {cause.value} (after {t_st:.4g} s of stance)"
        )
        exc.cause = cause  # type: ignore[attr-defined]
        exc.result = result  # type: ignore[attr-defined]
        raise exc
    return result


def _histories(
    speed_m_per_s: float,
    alpha_rad: float,
    beta_rad: float,
    params: RSlipParams,
    p: np.ndarray,
    t_st: float,
    history_points: int | None,
    flight: tuple[float, float, float, float, float] | None,
) -> dict[str, np.ndarray | None]:
    """The stance histories on a uniform grid of the stance time ``t_st`` [s] (angles, rates, COM by Eq. (1)) and,
    given ``flight`` = (flight time [s], lift-off x, z [m], vx, vz [m/s]), the ballistic flight COM."""
    hist: dict[str, np.ndarray | None] = {}
    r = params.rim_radius_m
    theta0 = p[6]
    n = history_points if history_points is not None else DEFAULT_HISTORY_POINTS
    check_range("history_points", n, 1, 10**7)
    y0 = touchdown_state(speed_m_per_s, alpha_rad, beta_rad, params)
    states = _int.stance_history(y0, p, t_st, int(n))
    th, ph = states[:, 0], states[:, 1]
    hist["t_s"] = np.linspace(0.0, t_st, int(n) + 1)
    hist["theta_rad"] = th
    hist["phi_rad"] = ph
    hist["theta_dot_rad_per_s"] = states[:, 2]
    hist["phi_dot_rad_per_s"] = states[:, 3]
    l_bar, phi0 = params.l_bar_m, params.phi0_rad
    hist["com_x_m"] = r * (ph - phi0 - th + theta0) - r * np.cos(ph - th) + l_bar * np.cos(th)
    hist["com_z_m"] = r + r * np.sin(ph - th) + l_bar * np.sin(th)
    if flight is not None:
        t_f, x_lo, z_lo, vx, vz = flight
        tf = np.linspace(0.0, t_f, 101)
        hist["flight_t_s"] = tf
        hist["flight_com_x_m"] = x_lo + vx * tf
        hist["flight_com_z_m"] = z_lo + vz * tf - 0.5 * params.gravity_m_per_s2 * tf * tf
    return hist


def _liftoff_figures(
    res: np.ndarray, cause: FailureCause, params: RSlipParams, p: np.ndarray, beta_rad: float
) -> tuple[float, ...]:
    """From the kernel's result: lift-off (x, z [m], vx, vz [m/s], rim roll [rad], lift-off angle [rad], apex [m],
    arc margin [rad]) where the leg lifted off, then flight time, period [s], stride length [m], mean speed, next
    speed [m/s] and next alpha [rad] where the stride completed; NaN where they do not apply."""
    r = params.rim_radius_m
    t_st = float(res[3])
    theta0 = p[6]
    theta_lo, phi_lo = float(res[11]), float(res[12])
    lifted = cause in (FailureCause.NONE, FailureCause.NEXT_TOUCHDOWN_NOT_REACHED) or (
        cause is FailureCause.MOTION_REVERSED and math.isfinite(res[5])
    )
    nan = math.nan
    if lifted:
        x_lo, z_lo, vx, vz = (float(v) for v in res[5:9])
        roll = (phi_lo - params.phi0_rad) - (theta_lo - theta0)
        liftoff_angle = math.atan2(z_lo - r, x_lo - r * roll)
        apex = z_lo + (vz * vz / (2.0 * params.gravity_m_per_s2) if vz > 0.0 else 0.0)
        arc_margin = (0.5 * math.pi - beta_rad) - roll
    else:
        x_lo = z_lo = vx = vz = roll = liftoff_angle = apex = arc_margin = nan
    if cause is FailureCause.NONE:
        t_f = float(res[4])
        period = t_st + t_f
        x_td = -r * math.cos(beta_rad)
        length = x_lo + vx * t_f - x_td
        mean_speed = length / period
        v_next, a_next = float(res[2]), float(res[1])
    else:
        t_f = period = length = mean_speed = v_next = a_next = nan
    return x_lo, z_lo, vx, vz, roll, liftoff_angle, apex, arc_margin, t_f, period, length, mean_speed, v_next, a_next
