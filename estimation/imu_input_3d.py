"""The three-axis IMU input of the 3-D attitude EKF: the sagittal filter's validation, saturation and missing-IMU
model (:mod:`kangaroo_pin.estimation.imu_input`) applied to all three gyro and accelerometer axes.

The checks are :class:`~kangaroo_pin.estimation.imu_input.ImuInput`'s own (shape, finite, stamp, beyond full scale,
frozen; the same reasons and flags); what differs is the reading handed on: the three rates and the three specific
forces instead of the pitch rate and (f_x, f_z). While the IMU is missing each rate decays from the last good
reading as the Gauss-Markov process of the module above, and the specific force decays towards what an
unaccelerated IMU reads, ``g n + b_a`` (``n`` the world's up direction in body axes).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from kangaroo_pin.estimation.config import PitchEkfConfig
from kangaroo_pin.estimation.imu_input import (
    FLAG_ACCEL_SATURATED,
    FLAG_GYRO_SATURATED,
    FLAG_IMU_MISSING,
    IMU_FROZEN,
    ImuInput,
)

__all__ = ["ImuReading3d", "ImuInput3d"]


class ImuReading3d(NamedTuple):
    """One tick's IMU input: body rates (3,) [rad/s], specific force (3,) [m/s^2] (biases not removed), whether it
    was a good reading, and the extra per-axis gyro [rad^2/s^2] and accelerometer [m^2/s^4] variances for it."""

    omega: np.ndarray
    f: np.ndarray
    good: bool
    gyro_var_extra: float
    accel_var_extra: float


class ImuInput3d(ImuInput):
    """:class:`ImuInput` for all three axes (see the module docstring); :meth:`reading_3d` replaces ``reading``.

    Attributes (besides the base class's):
        last_omega_3d, last_f_3d: the last good reading's rates (3,) [rad/s] and specific force (3,) [m/s^2]
            (``last_f_3d`` None before the first).
    """

    def __init__(self, cfg: PitchEkfConfig) -> None:
        super().__init__(cfg)
        self.last_omega_3d = np.zeros(3)
        self.last_f_3d: np.ndarray | None = None

    def reading_3d(
        self, imu, stamp_s: float, dt_s: float, up_body: np.ndarray, accel_bias_m_per_s2: np.ndarray
    ) -> tuple[ImuReading3d, str | None, set[str]]:
        """The tick's input, the refusal reason (None if the reading was used or absent) and the flags.

        Args:
            up_body: the estimated world up direction in body axes (for the missing-IMU stand-in).
            accel_bias_m_per_s2: the estimated accelerometer bias (3,).
        """
        flags: set[str] = set()
        reason = None
        if imu is not None:
            reason, values = self._check(imu, stamp_s)
            if reason is None:
                out = self._good_3d(values, flags)
                if out is not None:
                    self.missing_s = 0.0
                    return out, None, flags
                reason = IMU_FROZEN
        flags.add(FLAG_IMU_MISSING)
        return self._missing_3d(dt_s, up_body, accel_bias_m_per_s2), reason, flags

    def _good_3d(self, values: tuple[float, ...], flags: set[str]) -> ImuReading3d | None:
        """The reading, bounded to the range where saturated (noise inflated), or None when the IMU is frozen."""
        sg, sa = self._sat_g, self._sat_a
        sat = tuple(abs(v) >= sg for v in values[:3]) + tuple(abs(v) >= sa for v in values[3:])
        if self.frozen is not None and self.frozen.observe(values, sat):
            return None
        gyro, acc = np.array(values[:3]), np.array(values[3:])
        gyro_extra = accel_extra = 0.0
        if sat[3] or sat[4] or sat[5]:
            flags.add(FLAG_ACCEL_SATURATED)
            accel_extra = self._cfg.saturation_accel_std_m_per_s2**2
            acc = np.clip(acc, -self._range_a, self._range_a)
        if sat[0] or sat[1] or sat[2]:
            flags.add(FLAG_GYRO_SATURATED)
            gyro_extra = self._cfg.missing_gyro_std_rad_per_s**2
            gyro = np.clip(gyro, -self._range_g, self._range_g)
        self.last_omega_3d, self.last_f_3d, self.have_good = gyro, acc, True
        return ImuReading3d(gyro, acc, True, gyro_extra, accel_extra)

    def _missing_3d(self, dt_s: float, up_body: np.ndarray, accel_bias_m_per_s2: np.ndarray) -> ImuReading3d:
        """The Gauss-Markov stand-in for a missing reading over the tick of length ``dt_s``."""
        cfg = self._cfg
        self.missing_s += max(dt_s, 0.0)
        tau_w, tau_a = cfg.missing_rate_correlation_s, cfg.missing_accel_correlation_s
        e_w = math.exp(-self.missing_s / tau_w)
        e_a = math.exp(-self.missing_s / tau_a)
        f0 = self._g * np.asarray(up_body, float) + np.asarray(accel_bias_m_per_s2, float)
        last_f = self.last_f_3d if self.last_f_3d is not None else f0
        omega = self.last_omega_3d * e_w
        f = f0 + (last_f - f0) * e_a
        if dt_s <= 0.0:
            return ImuReading3d(omega, f, False, 0.0, 0.0)
        gyro_extra = 2.0 * cfg.missing_gyro_std_rad_per_s**2 * tau_w * (1.0 - e_w) ** 2 / dt_s
        accel_extra = 2.0 * cfg.missing_accel_std_m_per_s2**2 * tau_a * (1.0 - e_a) ** 2 / dt_s
        return ImuReading3d(omega, f, False, gyro_extra, accel_extra)

    def reset_missing(self) -> None:
        """Forget the last reading (after a long gap nothing of it is known any more)."""
        super().reset_missing()
        self.last_omega_3d = np.zeros(3)
        self.last_f_3d = None
