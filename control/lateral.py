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

**The heading loop.** At each lift-off the yaw rate asked of the coming stride is the path's rate plus a
proportional term on the heading error,

    w = w_path(t) + k_heading (psi_path(t) - psi_hat)

with the path's heading and rate from :class:`~kangaroo_pin.control.heading.HeadingReference` (a circle or a
figure-eight) and ``psi_hat`` the gyro integrated in world axes (:class:`~kangaroo_pin.control.heading.
HeadingIntegrator`). The gyro's bias comes from a calibration at rest before the run (``gyro_calibration_s``: the
robot held still on its stand, the readings averaged, :meth:`LateralLayer.calibrate`); without it the heading
integrates the gyro z's turn-on bias (3 deg/s 1 sigma) and the loop would turn the robot by that much. The
feed-forward's error (the power law is a fit) then costs only a constant heading lag, not a rate error.

Off by default (``ControllerConfig.lateral.enabled``); off, the controller's arithmetic is the sagittal one, bit
for bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from kangaroo_pin.control.heading import TURN_PATHS, HeadingIntegrator, HeadingReference, gyro_bias_from_rest
from kangaroo_pin.control.roll_estimate import RollEstimator
from kangaroo_pin.errors import ConfigError, check_range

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
        roll_stride_gain: the share of the accelerometer's roll correction taken at each stride
            (:class:`~kangaroo_pin.control.roll_estimate.RollEstimator`).
        turn_rate_rad_per_s: the commanded yaw rate [rad/s] (positive: turning left, about +z).
        turn_path: ``"circle"`` (the rate held) or ``"figure-eight"`` (reversed after each full turn).
        heading_gain_per_s: k_heading, the yaw rate asked per rad of heading error [1/s] (0: feed-forward only).
        gyro_calibration_s: how long the robot stands still before the run while the gyro's bias is averaged [s]
            (0: no calibration; the roll's x bias then comes from the running mean alone, the heading carries the
            gyro z's bias).
        turn_offset_at_ref_rad: delta_ref, the legs' flight offset that gives ``turn_rate_ref_rad_per_s`` [rad].
        turn_rate_ref_rad_per_s: w_ref [rad/s].
        turn_exponent: the feed-forward's power (1/1.23, measured).
        turn_offset_limit_rad: the largest flight offset [rad].
        turn_roll_split_nms_per_rad: c_turn, the stance's hip torque difference (left minus right) per rad/s of the
            path's yaw rate at the stride's lift-off [N m s/rad]: a feed-forward of the turn's outward lean (0:
            none; running straight it adds nothing).
    """

    enabled: bool = False
    roll_rate_gain_nms_per_rad: float = 2.0
    roll_rate_bias_time_s: float = 2.0
    roll_stride_gain: float = 0.3
    turn_rate_rad_per_s: float = 0.0
    turn_path: str = "circle"
    heading_gain_per_s: float = 1.0
    gyro_calibration_s: float = 1.0
    turn_offset_at_ref_rad: float = 0.0346
    turn_rate_ref_rad_per_s: float = math.radians(20.0)
    turn_exponent: float = 0.81
    turn_offset_limit_rad: float = math.radians(10.0)
    turn_roll_split_nms_per_rad: float = 0.0

    def __post_init__(self) -> None:
        check_range("roll_rate_gain_nms_per_rad", self.roll_rate_gain_nms_per_rad, 0.0, 20.0, "N m s/rad")
        check_range("roll_rate_bias_time_s", self.roll_rate_bias_time_s, 0.0, 100.0, "s")
        check_range("roll_stride_gain", self.roll_stride_gain, 0.0, 1.0)
        check_range("turn_rate_rad_per_s", self.turn_rate_rad_per_s, -1.0, 1.0, "rad/s")
        check_range("turn_offset_at_ref_rad", self.turn_offset_at_ref_rad, -0.2, 0.2, "rad")
        check_range("turn_rate_ref_rad_per_s", self.turn_rate_ref_rad_per_s, 0.0, 1.0, "rad/s", low_open=True)
        check_range("turn_exponent", self.turn_exponent, 0.2, 2.0)
        if self.turn_path not in TURN_PATHS:
            raise ConfigError(f"turn_path={self.turn_path!r} is not a path; choose one of {TURN_PATHS}")
        check_range("heading_gain_per_s", self.heading_gain_per_s, 0.0, 5.0, "1/s")
        check_range("gyro_calibration_s", self.gyro_calibration_s, 0.0, 60.0, "s")
        check_range("turn_offset_limit_rad", self.turn_offset_limit_rad, 0.0, math.radians(20.0), "rad")
        check_range("turn_roll_split_nms_per_rad", self.turn_roll_split_nms_per_rad, 0.0, 5.0, "N m s/rad")


class LateralLayer:
    """Roll damping in stance, the heading loop and the turn's flight offsets (:mod:`kangaroo_pin.control.lateral`).

    Attributes:
        turn_offset_rad: the legs' flight offset delta now [rad] (left +delta, right -delta).
        gyro_bias_rad_per_s: the gyro's bias (3,) [rad/s] from the calibration at rest (zeros without one).
        heading: the believed heading (the bias-corrected gyro integrated; :class:`HeadingIntegrator`).
        roll: the believed roll (:class:`~kangaroo_pin.control.roll_estimate.RollEstimator`).
        reference: the commanded path's heading and rate (:class:`HeadingReference`).
        yaw_rate_command_rad_per_s: the yaw rate asked of the stride now [rad/s].
        path_rate_rad_per_s: the path's own yaw rate at the last lift-off [rad/s] (the lean feed-forward's).
    """

    def __init__(self, config: LateralConfig, control_period_s: float) -> None:
        self.config = config
        t = config.roll_rate_bias_time_s
        self._bias_gain = min(control_period_s / t, 1.0) if t > 0.0 else 0.0
        self.reference = HeadingReference(config.turn_rate_rad_per_s, config.turn_path)
        self.reset()

    def reset(self) -> None:
        """Start over: no calibration, the heading at 0, the path's starting rate."""
        self.roll_rate_bias_rad_per_s = 0.0
        self._bias_started = False
        self.gyro_bias_rad_per_s = np.zeros(3)  # from the calibration at rest (calibrate)
        self.heading = HeadingIntegrator()
        self.roll = RollEstimator(self.config.roll_stride_gain)
        self._stride_start: tuple[float, float] | None = None  # (time [s], heading [rad]) at the last lift-off
        self.yaw_rate_command_rad_per_s = self.path_rate_rad_per_s = self.reference.rate_rad_per_s(0.0)
        self.turn_offset_rad = self._offset(self.yaw_rate_command_rad_per_s)

    def calibrate(self, gyro_readings_rad_per_s: np.ndarray) -> np.ndarray:
        """The gyro's readings (n, 3) [rad/s] with the robot held still: their mean is its bias, taken off the
        heading's rates and the roll rate's (whose running mean then starts there). Returns the bias [rad/s]."""
        bias = gyro_bias_from_rest(gyro_readings_rad_per_s)
        self.gyro_bias_rad_per_s = bias
        self.roll_rate_bias_rad_per_s, self._bias_started = float(bias[0]), True
        return bias

    def _offset(self, yaw_rate_rad_per_s: float) -> float:
        c = self.config
        lim = c.turn_offset_limit_rad
        w = yaw_rate_rad_per_s
        ff = math.copysign(c.turn_offset_at_ref_rad * (abs(w) / c.turn_rate_ref_rad_per_s) ** c.turn_exponent, w)
        return min(max(ff, -lim), lim)

    def observe(self, t_s: float, gyro_rad_per_s: np.ndarray, accel_m_per_s2: np.ndarray, pitch_rad: float) -> None:
        """One tick's IMU reading at ``t_s`` [s] (gyro (3,) [rad/s], specific force (3,) [m/s^2]) with the
        estimated pitch [rad]: the x bias's running mean (started at the first reading unless calibrated), the roll
        and the heading."""
        roll_rate = float(gyro_rad_per_s[0])
        if math.isfinite(roll_rate) and self._bias_gain > 0.0:
            if not self._bias_started:
                self.roll_rate_bias_rad_per_s, self._bias_started = roll_rate, True
            self.roll_rate_bias_rad_per_s += self._bias_gain * (roll_rate - self.roll_rate_bias_rad_per_s)
        pitch = pitch_rad if math.isfinite(pitch_rad) else 0.0
        body_rate = np.asarray(gyro_rad_per_s, dtype=float) - self.gyro_bias_rad_per_s
        roll = self.roll.update(t_s, body_rate, accel_m_per_s2, pitch)
        self.heading.update(t_s, body_rate, roll, pitch)

    def on_liftoff(self, t_s: float, forward_speed_m_per_s: float) -> None:
        """At a lift-off (``t_s`` [s]): the roll's stride correction (with the forward speed [m/s] and the stride's
        yaw rate for its centripetal term), the coming stride's yaw rate (the path's, plus the heading loop's) and
        its flight offset."""
        psi = self.heading.heading_rad
        if self._stride_start is not None and t_s > self._stride_start[0]:
            yaw_rate = (psi - self._stride_start[1]) / (t_s - self._stride_start[0])
            self.roll.on_stride(forward_speed_m_per_s, yaw_rate)
        else:
            self.roll.on_stride(math.nan, math.nan)  # the first lift-off: a part stride, no correction
        self._stride_start = (t_s, psi)
        ref = self.reference
        error = ref.heading_rad(t_s) - self.heading.heading_rad
        self.path_rate_rad_per_s = ref.rate_rad_per_s(t_s)
        self.yaw_rate_command_rad_per_s = self.path_rate_rad_per_s + self.config.heading_gain_per_s * error
        self.turn_offset_rad = self._offset(self.yaw_rate_command_rad_per_s)

    def flight_hip_offsets(self) -> tuple[float, float]:
        """(left, right) offsets of the legs' flight references [rad]."""
        return self.turn_offset_rad, -self.turn_offset_rad

    def stance_torques(
        self, t_left_nm: float, t_right_nm: float, roll_rate_rad_per_s: float, bounds: tuple[Bounds, Bounds]
    ) -> tuple[float, float]:
        """The hips' stance torques [N m] with the roll damping's difference added, within ``bounds`` (each
        hip's (lowest, highest) torque [N m]); ``roll_rate_rad_per_s``: the gyro's x axis (its mean is removed)."""
        c = self.config
        d = 0.5 * c.roll_rate_gain_nms_per_rad * (roll_rate_rad_per_s - self.roll_rate_bias_rad_per_s)
        d += 0.5 * c.turn_roll_split_nms_per_rad * self.path_rate_rad_per_s  # the turn's lean, fed forward
        (lo_l, hi_l), (lo_r, hi_r) = bounds
        return min(max(t_left_nm + d, lo_l), hi_l), min(max(t_right_nm - d, lo_r), hi_r)
