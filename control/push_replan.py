"""The in-flight re-plan of the landing after a push: the touchdown condition re-predicted, the landing angle
re-chosen by the gait law, the leg's swing shifted to it.

At lift-off the gait law (:mod:`kangaroo_pin.control.gait`) chooses the coming touchdown's landing angle from the
predicted touchdown: the commanded speed V and the velocity angle alpha from the EKF's vertical state, plus the
forward-speed loop's term. That is a plan for a touchdown velocity (horizontal V cos(alpha), vertical
V sin(alpha), downwards). A push in flight moves the velocity after it was made: the gait law meets the change
only at the next lift-off, a stride late, and a forward push lands the robot faster and flatter than the leg was
chosen for (docs/control.md, "In-flight re-plan after a push").

In flight the robot's horizontal velocity is constant unless pushed, and a push shows on the accelerometer as a
reading no joint of the robot can make (:mod:`kangaroo_pin.control.flight_velocity`): their integral gives the
step (dv_x, dv_z); the EKF gives the vertical velocity the robot will touch down with (a push's vertical part
included). When the step exceeds ``departure_m_per_s``, the same law is evaluated on the touchdown predicted now,
(V cos(alpha) + dv_x, v_z):

    alpha' = atan2(v_z, V cos(alpha) + dv_x),   V' = |(V cos(alpha) + dv_x, v_z)|,
    beta'  = beta_c + clamp((alpha_c - f0 - lambda (alpha' - alpha_c) - sigma (V' - V)) / rho) + speed term - k_p dv_x,

the gait law's deadbeat on the template's stride map linearised at the commanded condition, here with the
touchdown speed as an argument too (sigma = d alpha_next / dV, -0.55 rad per m/s at the paper's condition: a
touchdown 0.1 m/s faster at the same angles lifts off 3 deg flatter, so the deadbeat landing angle falls by 17 deg
per m/s, as the template's periodic landing angles do: 58.3 deg at 1.5 m/s, 53.3 at 1.8), the speed term being the
forward-speed loop's at lift-off and ``k_p dv_x`` its proportional part's response to the changed forward speed
(its integral is left to the next lift-off). At lift-off the law takes the commanded speed as the touchdown speed;
the re-plan changes it by the step it saw. The database entry for (V', alpha', beta') is
played at the touchdown and the leg's flight reference is shifted to its landing hip angle by a minimum-jerk ramp
(:class:`SwingShift`) that ends where the flight profile reaches its landing angle, leaving the touchdown rate
unchanged. The shift is limited so that the ramp's peak acceleration times the hip's inertia stays within
``max_swing_torque_nm`` of the drives' torque, and no re-plan starts with less than ``min_flight_left_s`` of the
predicted flight left (the leg could not follow it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

from kangaroo_pin.control.gait import GaitStabilizer
from kangaroo_pin.errors import check_range
from kangaroo_pin.params import RSlipParams
from kangaroo_pin.rslip import next_alpha

#: The peak of the minimum-jerk ramp's second derivative, 10 / sqrt(3), per unit shift and unit duration squared.
RAMP_PEAK_ACCELERATION = 10.0 / math.sqrt(3.0)


@dataclass(frozen=True)
class PushReplanConfig:
    """The in-flight re-plan (module docstring).

    Attributes:
        enabled: re-plan the landing in flight when the predicted touchdown velocity departs from the plan.
        departure_m_per_s: the velocity step seen in flight (its norm) that starts a re-plan [m/s].
        impulse_level_m_per_s2: a reading is a push's when its world-frame specific force is at least this
            [m/s^2] (the joints' reaction on the body reaches about 7 m/s^2; a 0.5 N s push gives 46).
        min_flight_left_s: no re-plan with less of the predicted flight left [s].
        max_swing_torque_nm: the swing shift's peak acceleration times the hip's inertia stays within this [N m]
            (the hip drives give about 6 N m).
    """

    enabled: bool = True
    departure_m_per_s: float = 0.05
    impulse_level_m_per_s2: float = 15.0
    min_flight_left_s: float = 0.03
    max_swing_torque_nm: float = 2.0

    def __post_init__(self) -> None:
        check_range("departure_m_per_s", self.departure_m_per_s, 0.005, 2.0, "m/s")
        check_range("impulse_level_m_per_s2", self.impulse_level_m_per_s2, 1.0, 49.0, "m/s^2")
        check_range("min_flight_left_s", self.min_flight_left_s, 0.004, 0.5, "s")
        check_range("max_swing_torque_nm", self.max_swing_torque_nm, 0.0, 20.0, "N m", low_open=True)


@dataclass(frozen=True)
class FlightPlan:
    """The touchdown a landing angle was chosen for, and what the choice added to the angle law.

    Attributes:
        touchdown_vx_m_per_s: the planned horizontal touchdown velocity, forward positive [m/s].
        touchdown_vz_m_per_s: the planned vertical touchdown speed, downwards positive [m/s].
        speed_term_rad: the forward-speed loop's term in the landing angle [rad].
    """

    touchdown_vx_m_per_s: float
    touchdown_vz_m_per_s: float
    speed_term_rad: float

    @classmethod
    def from_condition(cls, speed_m_per_s: float, alpha_rad: float, speed_term_rad: float) -> FlightPlan:
        """The plan for a touchdown at ``speed_m_per_s`` [m/s] and velocity angle ``alpha_rad`` [rad]."""
        return cls(speed_m_per_s * math.cos(alpha_rad), speed_m_per_s * math.sin(alpha_rad), speed_term_rad)


@dataclass(frozen=True)
class ReplannedTouchdown:
    """The re-predicted touchdown condition [m/s, rad, rad] and the plan that now stands (for a later push)."""

    speed_m_per_s: float
    alpha_rad: float
    beta_rad: float
    plan: FlightPlan


def speed_sensitivity(stabilizer: GaitStabilizer, rslip_params: RSlipParams, step_m_per_s: float = 1e-3) -> float:
    """sigma = d alpha_next / dV of the template's stride map at the stabilizer's commanded condition [rad per m/s],
    by central differences of ``step_m_per_s`` (two template strides: ~0.5 s, so built only with the re-plan on)."""
    st = stabilizer
    hi = next_alpha(st.speed_m_per_s + step_m_per_s, st.alpha_c_rad, st.beta_c_rad, rslip_params)
    lo = next_alpha(st.speed_m_per_s - step_m_per_s, st.alpha_c_rad, st.beta_c_rad, rslip_params)
    return (hi - lo) / (2.0 * step_m_per_s)


def deadbeat_landing_angle(stabilizer: GaitStabilizer, sigma: float, speed_m_per_s: float, alpha_rad: float) -> float:
    """The gait law's deadbeat landing angle [rad] for a touchdown at ``speed_m_per_s`` [m/s] and ``alpha_rad``
    [rad] on the template's map linearised in the angle and the speed (``sigma`` [rad per m/s]), within
    +-max_beta_change_rad of beta_c; at the commanded speed :meth:`GaitStabilizer.landing_angle`."""
    st = stabilizer
    m = st.config.max_beta_change_rad
    if abs(st.rho) < 1e-9:
        return st.beta_c_rad
    miss = st.f0_rad + st.lam * (alpha_rad - st.alpha_c_rad) + sigma * (speed_m_per_s - st.speed_m_per_s)
    d = (st.alpha_c_rad - miss) / st.rho
    return st.beta_c_rad + min(max(d, -m), m)


def replanned_touchdown(
    stabilizer: GaitStabilizer, sigma: float, plan: FlightPlan, dvx_m_per_s: float, touchdown_vz_m_per_s: float
) -> ReplannedTouchdown:
    """The gait law on the touchdown predicted now (module docstring): the plan's horizontal velocity plus the
    flight's step ``dvx_m_per_s``, the vertical touchdown speed ``touchdown_vz_m_per_s`` (downwards positive) [m/s];
    ``sigma``: :func:`speed_sensitivity` [rad per m/s]."""
    vx = plan.touchdown_vx_m_per_s + dvx_m_per_s
    vz = touchdown_vz_m_per_s
    lo, hi = stabilizer.config.alpha_range_rad
    alpha = min(max(math.atan2(vz, vx), lo), hi)
    speed_term = plan.speed_term_rad - stabilizer.config.speed_feedback_rad_per_m_per_s * dvx_m_per_s
    speed = math.hypot(vx, vz)
    beta = deadbeat_landing_angle(stabilizer, sigma, speed, alpha) + speed_term
    return ReplannedTouchdown(speed, alpha, beta, FlightPlan(vx, vz, speed_term))


def limited_shift_rad(shift_rad: float, duration_s: float, inertia_kg_m2: float, max_torque_nm: float) -> float:
    """``shift_rad`` [rad] limited so that a minimum-jerk ramp over ``duration_s`` [s] needs at most
    ``max_torque_nm`` [N m] on a joint of inertia ``inertia_kg_m2`` [kg m^2] on top of the profile's own."""
    if duration_s <= 0.0 or inertia_kg_m2 <= 0.0:
        return 0.0
    limit = max_torque_nm * duration_s**2 / (inertia_kg_m2 * RAMP_PEAK_ACCELERATION)
    return min(max(shift_rad, -limit), limit)


class JointProfile(Protocol):
    """A joint reference: (angle, rate, acceleration) [rad, rad/s, rad/s^2] at a time [s] from its origin."""

    def state(self, t: float) -> tuple[float, float, float]: ...


@dataclass(frozen=True)
class SwingShift:
    """``base`` plus a minimum-jerk ramp of ``shift_rad`` [rad] from ``start_s`` over ``duration_s`` [s] (times on
    ``base``'s clock): the ramp starts and ends at rest, so the reference stays continuous in angle, rate and
    acceleration and ``base``'s rate at the ramp's end is kept; after the end the whole shift is held."""

    base: JointProfile
    shift_rad: float
    start_s: float
    duration_s: float

    def __post_init__(self) -> None:
        check_range("duration_s", self.duration_s, 0.0, 10.0, "s", low_open=True)

    @property
    def end_s(self) -> float:
        """When the ramp has reached the whole shift [s, on ``base``'s clock]."""
        return self.start_s + self.duration_s

    def state(self, t: float) -> tuple[float, float, float]:
        """(angle, rate, acceleration) at ``t`` [s, on ``base``'s clock] [rad, rad/s, rad/s^2]."""
        q, qd, qdd = self.base.state(t)
        T = self.duration_s
        u = (t - self.start_s) / T
        if u <= 0.0:
            return q, qd, qdd
        if u >= 1.0:
            return q + self.shift_rad, qd, qdd
        d = self.shift_rad
        s = u**3 * (10.0 - 15.0 * u + 6.0 * u * u)
        sd = 30.0 * u * u * (1.0 - u) ** 2 / T
        sdd = 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u) / T**2
        return q + d * s, qd + d * sd, qdd + d * sdd
