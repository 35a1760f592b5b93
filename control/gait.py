"""Stride-to-stride gait stabilisation: choose each touchdown's landing angle from the predicted touchdown state.

The R-SLIP's stride map at the paper's condition is unstable (alpha at the next touchdown moves away from the
fixed point by a factor lambda ~ 1.28 per stride, see docs/rslip.md): played back open loop, the touchdown
velocity angle drifts stride after stride (44 -> 54 -> 68 -> 87 deg in the simulation) and the robot ends up
hopping in place or backwards. The landing angle beta is the input that moves the next touchdown angle
(rho = d alpha_next / d beta ~ -1.9), as the paper's "neighbourhood settings of the I.C.s" allow. Linearised
about the commanded condition (alpha_c, beta_c),

    alpha_next ~ f0 + lambda (alpha - alpha_c) + rho (beta - beta_c),   f0 = alpha_next(alpha_c, beta_c),

so the landing angle that makes the next touchdown angle the commanded one (deadbeat) is

    beta = beta_c + (alpha_c - f0 - lambda (alpha - alpha_c)) / rho.

At each lift-off the coming touchdown state is predicted from the robot's own sensors: the EKF's height and
vertical velocity give the ballistic vertical velocity at the touchdown height, and the commanded speed converts
it to the touchdown angle. lambda, rho and f0 come from :mod:`kangaroo_pin.rslip` at start-up. The
deadbeat correction is limited to +-max_beta_change_rad.

The angle law alone does not hold the forward speed: the robot is not the template (impacts take energy out,
the stance servo puts some in, and both change with the robot's mass and stiffness), so the speed settles where
they balance (0.66 m/s against the template's 1.05 in the first closed-loop runs; 1.19 m/s with 10 % more body
mass). A forward-speed loop on the same input closes that (Raibert's foot placement in landing-angle form): with
e = target - the lift-off COM speed estimated by :mod:`kangaroo_pin.control.forward_speed`,

    beta += k_p e + I,   I += k_i e per stride,   |I| <= speed_integral_limit_rad;

a steeper leg (larger beta) lets the robot roll further forward over it (measured: +-3 deg of beta moves the
settled speed by about +-0.2 m/s). The target is the commanded touchdown's horizontal speed V cos(alpha).
The database entry for the predicted (V, alpha) and the chosen beta is then played.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from kangaroo_pin.errors import check_range
from kangaroo_pin.params import RSlipParams
from kangaroo_pin.rslip import next_alpha


def touchdown_vertical_speed(
    height_m: float, vertical_velocity_m_per_s: float, touchdown_height_m: float, gravity_m_per_s2: float
) -> float | None:
    """The ballistic vertical speed [m/s, downwards positive] at ``touchdown_height_m`` [m] from the estimated height
    [m] and vertical velocity [m/s, up positive]; None if the estimate is not finite or never reaches it."""
    if not (math.isfinite(height_m) and math.isfinite(vertical_velocity_m_per_s)):
        return None
    vz2 = vertical_velocity_m_per_s**2 + 2.0 * gravity_m_per_s2 * (height_m - touchdown_height_m)
    if vz2 <= 0:
        return None
    return math.sqrt(vz2)


def time_to_touchdown_s(
    height_m: float, vertical_velocity_m_per_s: float, touchdown_height_m: float, gravity_m_per_s2: float
) -> float | None:
    """The ballistic time [s] until the height falls to ``touchdown_height_m`` [m] from the estimated height [m]
    and vertical velocity [m/s, up positive]; None if the estimate is not finite or never reaches it."""
    vz = touchdown_vertical_speed(height_m, vertical_velocity_m_per_s, touchdown_height_m, gravity_m_per_s2)
    if vz is None:
        return None
    return (vertical_velocity_m_per_s + vz) / gravity_m_per_s2


@dataclass(frozen=True)
class GaitStabilizerConfig:
    """The closed loop's stride-to-stride gait law (module docstring).

    Attributes:
        enabled: choose each touchdown's landing angle (False: the commanded condition every stride).
        max_beta_change_rad: limit of the angle law's |beta - beta_c| [rad].
        alpha_range_rad: the predicted touchdown angle is clamped to this range [rad].
        speed_feedback_rad_per_m_per_s, speed_integral_rad_per_m_per_s: the forward-speed loop's proportional
            gain and per-stride integral gain [rad per m/s]; speed_integral_limit_rad: its integral's limit [rad].
            Its target is the commanded touchdown's horizontal speed V cos(alpha).
    """

    enabled: bool = True
    max_beta_change_rad: float = math.radians(10.0)
    alpha_range_rad: tuple[float, float] = (math.radians(20.0), math.radians(70.0))
    speed_feedback_rad_per_m_per_s: float = 0.1
    speed_integral_rad_per_m_per_s: float = 0.05
    speed_integral_limit_rad: float = math.radians(8.0)

    def __post_init__(self) -> None:
        check_range("max_beta_change_rad", self.max_beta_change_rad, 0.0, 0.5, "rad")
        lo, hi = self.alpha_range_rad
        check_range("alpha_range_rad[0]", lo, 0.0, 0.5 * math.pi, "rad")
        check_range("alpha_range_rad[1]", hi, lo, 0.5 * math.pi, "rad")
        check_range("speed_feedback_rad_per_m_per_s", self.speed_feedback_rad_per_m_per_s, 0.0, 10.0)
        check_range("speed_integral_rad_per_m_per_s", self.speed_integral_rad_per_m_per_s, 0.0, 10.0)
        check_range("speed_integral_limit_rad", self.speed_integral_limit_rad, 0.0, 0.5, "rad")


@dataclass(frozen=True)
class GaitStabilizer:
    """The linearised stride map of the commanded condition and the landing-angle law built on it."""

    speed_m_per_s: float
    alpha_c_rad: float
    beta_c_rad: float
    f0_rad: float
    lam: float
    rho: float
    config: GaitStabilizerConfig

    @classmethod
    def from_rslip(
        cls,
        speed_m_per_s: float,
        alpha_rad: float,
        beta_rad: float,
        rslip_params: RSlipParams,
        config: GaitStabilizerConfig | None = None,
        step_rad: float = 1e-4,
    ) -> GaitStabilizer:
        """Linearise the template's stride map at the commanded condition by central differences of
        ``step_rad`` [rad]."""
        f0 = next_alpha(speed_m_per_s, alpha_rad, beta_rad, rslip_params)
        lam = (
            next_alpha(speed_m_per_s, alpha_rad + step_rad, beta_rad, rslip_params)
            - next_alpha(speed_m_per_s, alpha_rad - step_rad, beta_rad, rslip_params)
        ) / (2 * step_rad)
        rho = (
            next_alpha(speed_m_per_s, alpha_rad, beta_rad + step_rad, rslip_params)
            - next_alpha(speed_m_per_s, alpha_rad, beta_rad - step_rad, rslip_params)
        ) / (2 * step_rad)
        return cls(speed_m_per_s, alpha_rad, beta_rad, f0, lam, rho, config or GaitStabilizerConfig())

    def predicted_touchdown(
        self, height_m: float, vertical_velocity_m_per_s: float, touchdown_height_m: float, gravity_m_per_s2: float
    ) -> tuple[float, float] | None:
        """(speed [m/s], velocity angle [rad]) at the coming touchdown, or None if the estimate cannot tell.

        The vertical velocity there is ballistic from the estimated height [m] and vertical velocity [m/s] down to
        ``touchdown_height_m``; the commanded speed is taken as the touchdown speed (the forward speed estimated
        over the last stance in its place was measured worse, docs/control.md).
        """
        vz = touchdown_vertical_speed(height_m, vertical_velocity_m_per_s, touchdown_height_m, gravity_m_per_s2)
        if vz is None:
            return None
        lo, hi = self.config.alpha_range_rad
        a = math.asin(min(vz / self.speed_m_per_s, 1.0))
        return self.speed_m_per_s, min(max(a, lo), hi)

    def landing_angle(self, alpha_rad: float) -> float:
        """The angle law's landing angle for a coming touchdown at velocity angle ``alpha_rad`` [rad]: deadbeat on
        the template's linearised map, within +-max_beta_change_rad of beta_c."""
        m = self.config.max_beta_change_rad
        if abs(self.rho) < 1e-9:
            return self.beta_c_rad
        d = (self.alpha_c_rad - self.f0_rad - self.lam * (alpha_rad - self.alpha_c_rad)) / self.rho
        return self.beta_c_rad + min(max(d, -m), m)

    @property
    def target_forward_speed_m_per_s(self) -> float:
        """The forward-speed loop's target: the commanded touchdown's horizontal speed V cos(alpha) [m/s]."""
        return self.speed_m_per_s * math.cos(self.alpha_c_rad)


class ForwardSpeedLoop:
    """The forward-speed loop's state: one update per lift-off (module docstring). Mutable; the controller
    resets it with the run."""

    def __init__(self, stabilizer: GaitStabilizer) -> None:
        self.stabilizer = stabilizer
        self.integral_rad = 0.0

    def reset(self) -> None:
        self.integral_rad = 0.0

    def update(self, forward_speed_m_per_s: float | None) -> float:
        """Landing-angle change for the coming touchdown [rad] from the lift-off speed estimate [m/s]; 0 (and no
        integration) without an estimate."""
        if forward_speed_m_per_s is None or not math.isfinite(forward_speed_m_per_s):
            return 0.0
        g = self.stabilizer.config
        e = self.stabilizer.target_forward_speed_m_per_s - forward_speed_m_per_s
        lim = g.speed_integral_limit_rad
        self.integral_rad = min(max(self.integral_rad + g.speed_integral_rad_per_m_per_s * e, -lim), lim)
        return g.speed_feedback_rad_per_m_per_s * e + self.integral_rad
