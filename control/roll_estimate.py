"""The 3-D robot's roll angle for the lateral layer: the bias-corrected gyro integrated, pulled once a stride
towards the roll the accelerometer's stride mean gives.

**Between strides** the roll follows the Z-Y-X Euler kinematics of the body rates (gyro less its bias),

    roll_dot = omega_x + (omega_y sin(roll) + omega_z cos(roll)) tan(pitch),

with the pitch EKF's pitch. Alone it drifts with the gyro x's residual bias (about 0.04 deg/s after a 1 s
calibration at rest: 2.5 deg a minute).

**Once a stride** the accelerometer fixes it. Over a whole stride the body's mean acceleration in the heading
frame is the turn's centripetal ``a_y = V yaw_rate`` (to the left when turning left) and no vertical part (the
stride is periodic), so the stride's mean specific force in body axes is ``R^T (0, a_y, g)``. With
``R = Ry(pitch) Rx(roll)`` (the heading taken out) its body y and z components are

    f_y = cos(roll) a_y + sin(roll) g cos(pitch),     f_z = -sin(roll) a_y + cos(roll) g cos(pitch),

hence ``roll = atan2(f_y, f_z) - atan2(a_y, g cos(pitch))`` (derived from the rotation; the pitch oscillation
within a stride mixes the x and z components, not y). The estimate moves by ``stride_gain`` of the difference
between that roll and its own mean over the stride. What limits it: the accelerometer's y bias (8 mg 1 sigma is
0.46 deg of roll) and the speed used for ``a_y``.
"""

from __future__ import annotations

import math

import numpy as np

from kangaroo_pin.errors import ParameterError

__all__ = ["RollEstimator", "roll_from_mean_specific_force"]

GRAVITY_M_PER_S2 = 9.81


def roll_from_mean_specific_force(
    f_body_m_per_s2: np.ndarray, centripetal_m_per_s2: float, pitch_rad: float, g_m_per_s2: float = GRAVITY_M_PER_S2
) -> float:
    """The roll [rad] whose rotation turns the heading frame's mean specific force (0, ``centripetal``, g) [m/s^2]
    into the body-axis mean ``f_body_m_per_s2`` (3,) [m/s^2] at ``pitch_rad`` [rad]."""
    f = np.asarray(f_body_m_per_s2, dtype=float)
    return math.atan2(float(f[1]), float(f[2])) - math.atan2(centripetal_m_per_s2, g_m_per_s2 * math.cos(pitch_rad))


class RollEstimator:
    """The roll [rad] (positive: the left side up, about the body's x) from the gyro and the accelerometer.

    Args:
        stride_gain: the share of the accelerometer's stride correction applied at each stride (0-1).
    """

    def __init__(self, stride_gain: float = 0.3) -> None:
        if not 0.0 <= stride_gain <= 1.0:
            raise ParameterError(f"stride_gain must be in [0, 1]; got {stride_gain!r}")
        self.stride_gain = stride_gain
        self.roll_rad = 0.0
        self._t_last: float | None = None
        self._clear_stride()

    def _clear_stride(self) -> None:
        self._f_sum = np.zeros(3)
        self._roll_sum = 0.0
        self._pitch_sum = 0.0
        self._n = 0

    def update(
        self, t_s: float, body_rate_rad_per_s: np.ndarray, f_body_m_per_s2: np.ndarray, pitch_rad: float
    ) -> float:
        """One IMU reading at ``t_s`` [s]: the body rates (3,) [rad/s] (the gyro less its bias), specific force
        (3,) [m/s^2], the estimated pitch [rad]. Returns the roll [rad]. A reading that is not finite, or a stamp
        that does not advance, is skipped."""
        w = body_rate_rad_per_s
        f = np.asarray(f_body_m_per_s2, dtype=float)
        ok = np.all(np.isfinite(w)) and np.all(np.isfinite(f)) and math.isfinite(pitch_rad) and math.isfinite(t_s)
        if not ok or abs(pitch_rad) > 1.4 or (self._t_last is not None and t_s <= self._t_last):
            return self.roll_rad
        if self._t_last is not None:
            r = self.roll_rad
            rate = float(w[0]) + (float(w[1]) * math.sin(r) + float(w[2]) * math.cos(r)) * math.tan(pitch_rad)
            self.roll_rad += rate * (t_s - self._t_last)
        self._t_last = t_s
        self._f_sum += f
        self._roll_sum += self.roll_rad
        self._pitch_sum += pitch_rad
        self._n += 1
        return self.roll_rad

    def on_stride(self, forward_speed_m_per_s: float, yaw_rate_rad_per_s: float) -> float:
        """A stride's end (a lift-off): the accelerometer's correction from the stride's mean specific force, with
        the turn's centripetal acceleration from the forward speed [m/s] and the yaw rate [rad/s]. Returns the
        correction [rad] (0 without readings or with a speed or rate that is not finite)."""
        n = self._n
        correction = 0.0
        if n > 0 and math.isfinite(forward_speed_m_per_s) and math.isfinite(yaw_rate_rad_per_s):
            measured = roll_from_mean_specific_force(
                self._f_sum / n, forward_speed_m_per_s * yaw_rate_rad_per_s, self._pitch_sum / n
            )
            correction = self.stride_gain * (measured - self._roll_sum / n)
            self.roll_rad += correction
        self._clear_stride()
        return correction
