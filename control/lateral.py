"""The 3-D robot's lateral layer on top of the sagittal controller: roll damped by the legs' torque split in stance,
and turning by a phase difference between the legs.

**Roll.** Nothing on the robot turns about the body's x axis (hips, springs and tail all turn about y), so in
flight the roll rate cannot be changed; in stance the two contacts' force split can. A hip torque on one leg
changes that leg's ground force; a torque difference between the legs therefore gives a roll moment (and a yaw
moment). The layer adds, in stance only,

    tau_left += d,   tau_right -= d,   d = k_roll_rate omega_x / 2     [N m]

with omega_x the gyro's x axis (the roll rate in body axes; positive: the left side rising) less its mean (a
first-order low-pass over ``roll_rate_bias_time_s``, every tick: the roll stays bounded, so the true roll rate
averages to zero and the mean is the gyro's x bias, 3 deg/s 1 sigma at turn-on), within the drives' limits.
Without the split the stance returns the roll rate with the opposite sign and a larger magnitude (x1.5-2 per
stance): the roll grows stride over stride until a front corner strikes (docs/control.md, "Running in 3-D"). Left
in, the gyro's bias would be a constant torque split, which turns the robot (up to ~3 deg/s). The gyro's rate needs
no estimator; a roll *angle* term waits for the 3-D attitude estimate.

**Turning.** The legs' flight references are offset by +-delta (left +delta: its foot further back at
touchdown, so the right leg lands first and the robot turns left), in flight only (in stance the legs follow the
common reference). The yaw rate a delta gives grows a little faster than delta (measured on tuning seeds 0-1,
30 strides: 8.7, 20.2 and 48.2 deg/s at delta = 1, 2 and 4 deg, about delta^1.23), so the feed-forward inverts that
power law through the point measured at 20 deg/s:

    delta = delta_ref sign(w) (|w| / w_ref)^(1/1.23)

for the commanded yaw rate w. A stride-level integral of the yaw-rate error (commanded minus the gyro's z axis
averaged over the stride) is there but off: without a gyro-bias estimate it regulates the gyro's z bias into the
heading (measured: -19 deg in 30 straight strides against -3 deg without it).

Off by default (``ControllerConfig.lateral.enabled``); off, the controller's arithmetic is the sagittal one, bit
for bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from kangaroo_pin.errors import check_range

__all__ = ["LateralConfig", "LateralLayer"]

Bounds = tuple[float, float]


@dataclass(frozen=True)
class LateralConfig:
    """The lateral layer (:class:`LateralLayer`).

    Attributes:
        enabled: add the roll damping and the turn offsets (off: both hips get the sagittal controller's torques).
        roll_rate_gain_nms_per_rad: k_roll_rate, the stance's hip torque difference (left minus right) per rad/s
            of roll rate [N m s/rad].
        roll_rate_bias_time_s: the time constant of the gyro x mean taken as its bias [s] (0: no bias removed).
        turn_rate_rad_per_s: the commanded yaw rate [rad/s] (positive: turning left, about +z).
        turn_offset_at_ref_rad: delta_ref, the legs' flight offset that gives ``turn_rate_ref_rad_per_s`` [rad].
        turn_rate_ref_rad_per_s: w_ref [rad/s].
        turn_exponent: the feed-forward's power (1/1.23, measured).
        turn_integral_gain_s: the offset's change per stride per rad/s of yaw-rate error [rad s/rad].
        turn_offset_limit_rad: the largest flight offset [rad].
    """

    enabled: bool = False
    roll_rate_gain_nms_per_rad: float = 2.0
    roll_rate_bias_time_s: float = 2.0
    turn_rate_rad_per_s: float = 0.0
    turn_offset_at_ref_rad: float = 0.0346
    turn_rate_ref_rad_per_s: float = math.radians(20.0)
    turn_exponent: float = 0.81
    turn_integral_gain_s: float = 0.0
    turn_offset_limit_rad: float = math.radians(10.0)

    def __post_init__(self) -> None:
        check_range("roll_rate_gain_nms_per_rad", self.roll_rate_gain_nms_per_rad, 0.0, 20.0, "N m s/rad")
        check_range("roll_rate_bias_time_s", self.roll_rate_bias_time_s, 0.0, 100.0, "s")
        check_range("turn_rate_rad_per_s", self.turn_rate_rad_per_s, -1.0, 1.0, "rad/s")
        check_range("turn_offset_at_ref_rad", self.turn_offset_at_ref_rad, -0.2, 0.2, "rad")
        check_range("turn_rate_ref_rad_per_s", self.turn_rate_ref_rad_per_s, 0.0, 1.0, "rad/s", low_open=True)
        check_range("turn_exponent", self.turn_exponent, 0.2, 2.0)
        check_range("turn_integral_gain_s", self.turn_integral_gain_s, -2.0, 2.0, "s")
        check_range("turn_offset_limit_rad", self.turn_offset_limit_rad, 0.0, math.radians(20.0), "rad")


class LateralLayer:
    """Roll damping in stance and the turn's flight offsets (:mod:`kangaroo_pin.control.lateral`).

    Attributes:
        turn_offset_rad: the legs' flight offset delta now [rad] (left +delta, right -delta).
    """

    def __init__(self, config: LateralConfig, control_period_s: float) -> None:
        self.config = config
        t = config.roll_rate_bias_time_s
        self._bias_gain = min(control_period_s / t, 1.0) if t > 0.0 else 0.0
        self.reset()

    def reset(self) -> None:
        """Start over: no turn integral, no yaw-rate samples."""
        self._integral_rad = 0.0
        self._yaw_rate_sum = 0.0
        self._yaw_rate_n = 0
        self.roll_rate_bias_rad_per_s = 0.0
        self._bias_started = False
        self.turn_offset_rad = self._offset()

    def _offset(self) -> float:
        c = self.config
        lim = c.turn_offset_limit_rad
        w = c.turn_rate_rad_per_s
        ff = math.copysign(c.turn_offset_at_ref_rad * (abs(w) / c.turn_rate_ref_rad_per_s) ** c.turn_exponent, w)
        return min(max(ff + self._integral_rad, -lim), lim)

    def observe(self, roll_rate_rad_per_s: float, yaw_rate_rad_per_s: float) -> None:
        """One tick's gyro x and z [rad/s]: the x bias's low-pass (started at the first reading), the stride's
        mean yaw rate."""
        if math.isfinite(roll_rate_rad_per_s) and self._bias_gain > 0.0:
            if not self._bias_started:
                self.roll_rate_bias_rad_per_s, self._bias_started = roll_rate_rad_per_s, True
            self.roll_rate_bias_rad_per_s += self._bias_gain * (roll_rate_rad_per_s - self.roll_rate_bias_rad_per_s)
        if math.isfinite(yaw_rate_rad_per_s):
            self._yaw_rate_sum += yaw_rate_rad_per_s
            self._yaw_rate_n += 1

    def on_liftoff(self) -> None:
        """The stride's yaw-rate error into the turn integral; the coming flight's offset."""
        c = self.config
        if self._yaw_rate_n and c.turn_integral_gain_s != 0.0:
            error = c.turn_rate_rad_per_s - self._yaw_rate_sum / self._yaw_rate_n
            lim = c.turn_offset_limit_rad
            self._integral_rad = min(max(self._integral_rad + c.turn_integral_gain_s * error, -lim), lim)
        self._yaw_rate_sum, self._yaw_rate_n = 0.0, 0
        self.turn_offset_rad = self._offset()

    def flight_hip_offsets(self) -> tuple[float, float]:
        """(left, right) offsets of the legs' flight references [rad]."""
        return self.turn_offset_rad, -self.turn_offset_rad

    def stance_torques(
        self, t_left_nm: float, t_right_nm: float, roll_rate_rad_per_s: float, bounds: tuple[Bounds, Bounds]
    ) -> tuple[float, float]:
        """The hips' stance torques [N m] with the roll damping's difference added, within ``bounds`` (each
        hip's (lowest, highest) torque [N m]); ``roll_rate_rad_per_s``: the gyro's x axis (its mean is removed)."""
        d = 0.5 * self.config.roll_rate_gain_nms_per_rad * (roll_rate_rad_per_s - self.roll_rate_bias_rad_per_s)
        (lo_l, hi_l), (lo_r, hi_r) = bounds
        return min(max(t_left_nm + d, lo_l), hi_l), min(max(t_right_nm - d, lo_r), hi_r)
