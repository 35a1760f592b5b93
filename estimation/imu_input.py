"""The IMU reading the EKF predicts with on one tick: validated, bounded, or modelled while missing.

A reading is refused (and the IMU counted as missing for the tick) when it has the wrong shape, is not finite, is
stamped off its sample's time, lies beyond what the part can output (``full_scale_margin`` past the datasheet
range: a corrupted value, not a measurement), or repeats exactly so often that the IMU is frozen
(:mod:`kangaroo_pin.estimation.plausibility`). A reading at the range is saturated: it is bounded to the range and
its noise inflated.

While the IMU is missing, the pitch rate is a first-order Gauss-Markov process (stationary std ``sigma``,
correlation time ``tau``) started at the last good reading: the rate input decays as ``w0 exp(-t/tau)`` and the
integrated rate's variance grows at ``2 sigma^2 tau (1 - exp(-t/tau))^2`` per second, the derivative of the integrated
process's conditional variance ``sigma^2 tau^2 (2 t/tau - 3 + 4 e^{-t/tau} - e^{-2 t/tau})``. It is passed to the
prediction as extra input variance over the tick (divided by dt^2 there, so ``extra = 2 sigma^2 tau (1-e)^2 / dt``).
The specific force decays the same way towards the reading of an unaccelerated IMU at the estimated pitch
(``(-g sin(pitch), g cos(pitch) + b_a)``: the stride's mean vertical acceleration is zero).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from kangaroo_pin.estimation.config import PitchEkfConfig
from kangaroo_pin.estimation.plausibility import FrozenDetector, full_scale_limit, repeat_probability

__all__ = ["ImuReading", "ImuInput"]

IMU_NOT_FINITE = "imu_not_finite"
IMU_BAD_SHAPE = "imu_bad_shape"
IMU_TIME_MISMATCH = "imu_time_mismatch"
IMU_BEYOND_FULL_SCALE = "imu_beyond_full_scale"
IMU_FROZEN = "imu_frozen"

FLAG_IMU_MISSING = "imu_missing"
FLAG_ACCEL_SATURATED = "accel_saturated"
FLAG_GYRO_SATURATED = "gyro_saturated"


class ImuReading(NamedTuple):
    """One tick's IMU input: pitch rate [rad/s], specific force x, z [m/s^2], whether it was a good reading, and
    the extra gyro [rad^2/s^2] and accelerometer [m^2/s^4] variances to add for it."""

    omega: float
    fx: float
    fz: float
    good: bool
    gyro_var_extra: float
    accel_var_extra: float


class ImuInput:
    """Validates each tick's IMU reading and stands in for it while it is missing (see the module docstring).

    Attributes:
        last_omega, last_f: the last good reading's pitch rate [rad/s] and specific force (x, z) [m/s^2].
        have_good: a good reading has been seen.
        missing_s: time since the last good reading [s] (0 while readings are good).
        frozen: the frozen detector (None when ``frozen_false_alarm_probability`` is 0).
    """

    def __init__(self, cfg: PitchEkfConfig) -> None:
        imu = cfg.sensors.imu
        self._cfg = cfg
        self._g = cfg.gravity_m_per_s2
        self._tick = cfg.tick_s
        self._lim_g = full_scale_limit(imu.gyro_range_rad_per_s, cfg.full_scale_margin)
        self._lim_a = full_scale_limit(imu.accel_range_m_per_s2, cfg.full_scale_margin)
        self._sat_g = cfg.saturation_fraction * imu.gyro_range_rad_per_s
        self._sat_a = cfg.saturation_fraction * imu.accel_range_m_per_s2
        self._range_g, self._range_a = imu.gyro_range_rad_per_s, imu.accel_range_m_per_s2
        pg = repeat_probability(imu.gyro_sigma_rad_per_s, imu.gyro_lsb_rad_per_s)
        pa = repeat_probability(imu.accel_sigma_m_per_s2, imu.accel_lsb_m_per_s2)
        p_fa = cfg.frozen_false_alarm_probability
        self.frozen = FrozenDetector((pg, pg, pg, pa, pa, pa), p_fa) if p_fa > 0.0 else None
        self.last_omega = 0.0
        self.last_f = (0.0, self._g)
        self.have_good = False
        self.missing_s = 0.0

    def reading(
        self, imu, stamp_s: float, dt_s: float, pitch_rad: float, accel_bias_m_per_s2: float
    ) -> tuple[ImuReading, str | None, set[str]]:
        """The tick's input, the refusal reason (None if the reading was used or absent) and the flags."""
        flags: set[str] = set()
        reason = None
        if imu is not None:
            reason, values = self._check(imu, stamp_s)
            if reason is None:
                out = self._good(values, flags)
                if out is not None:
                    self.missing_s = 0.0
                    return out, None, flags
                reason = IMU_FROZEN
        flags.add(FLAG_IMU_MISSING)
        return self._missing(dt_s, pitch_rad, accel_bias_m_per_s2), reason, flags

    @staticmethod
    def _values(imu) -> tuple[float, float, float, float, float, float]:
        """The six axes as floats (gyro x, y, z, accel x, y, z)."""
        g3, a3 = imu.gyro_rad_per_s, imu.accel_m_per_s2
        g = g3.tolist() if type(g3) is np.ndarray else [float(v) for v in g3]
        a = a3.tolist() if type(a3) is np.ndarray else [float(v) for v in a3]
        return (float(g[0]), float(g[1]), float(g[2]), float(a[0]), float(a[1]), float(a[2]))

    # ------------------------------------------------------------------ a reading
    def _check(self, imu, stamp_s: float) -> tuple[str | None, tuple[float, ...]]:
        """(the refusal reason or None, the six axes as floats)."""
        g3, a3 = imu.gyro_rad_per_s, imu.accel_m_per_s2
        nd = np.ndarray
        if (g3.shape if type(g3) is nd else np.shape(g3)) != (3,) or (a3.shape if type(a3) is nd else np.shape(a3)) != (
            3,
        ):
            return IMU_BAD_SHAPE, ()
        try:
            ti = float(imu.t_s)
            vals = self._values(imu)
        except (TypeError, ValueError, OverflowError):
            return IMU_NOT_FINITE, ()
        if not (math.isfinite(ti) and all(math.isfinite(v) for v in vals)):
            return IMU_NOT_FINITE, ()
        if abs(ti - stamp_s) > 0.5 * self._tick:
            return IMU_TIME_MISMATCH, ()
        lg, la = self._lim_g, self._lim_a
        if abs(vals[0]) > lg or abs(vals[1]) > lg or abs(vals[2]) > lg:
            return IMU_BEYOND_FULL_SCALE, ()
        if abs(vals[3]) > la or abs(vals[4]) > la or abs(vals[5]) > la:
            return IMU_BEYOND_FULL_SCALE, ()
        return None, vals

    def _good(self, values: tuple[float, ...], flags: set[str]) -> ImuReading | None:
        """The reading as the prediction's input (bounded, saturation noted), or None when the IMU is frozen."""
        gx, omega, gz, fx, fy, fz = values
        sg, sa = self._sat_g, self._sat_a
        if self.frozen is not None:
            sat = (abs(gx) >= sg, abs(omega) >= sg, abs(gz) >= sg, abs(fx) >= sa, abs(fy) >= sa, abs(fz) >= sa)
            if self.frozen.observe(values, sat):
                return None
        gyro_extra = accel_extra = 0.0
        if abs(fx) >= sa or abs(fy) >= sa or abs(fz) >= sa:
            flags.add(FLAG_ACCEL_SATURATED)
            accel_extra += self._cfg.saturation_accel_std_m_per_s2**2
            ra = self._range_a
            fx, fz = max(-ra, min(ra, fx)), max(-ra, min(ra, fz))
        if abs(omega) >= sg:
            flags.add(FLAG_GYRO_SATURATED)
            gyro_extra += self._cfg.missing_gyro_std_rad_per_s**2
            omega = max(-self._range_g, min(self._range_g, omega))
        self.last_omega, self.last_f, self.have_good = omega, (fx, fz), True
        return ImuReading(omega, fx, fz, True, gyro_extra, accel_extra)

    # ------------------------------------------------------------------ no reading
    def _missing(self, dt_s: float, pitch_rad: float, accel_bias_m_per_s2: float) -> ImuReading:
        """The Gauss-Markov stand-in for a missing reading over the tick of length ``dt_s``."""
        cfg = self._cfg
        self.missing_s += max(dt_s, 0.0)
        tau_w, tau_a = cfg.missing_rate_correlation_s, cfg.missing_accel_correlation_s
        e_w = math.exp(-self.missing_s / tau_w)
        e_a = math.exp(-self.missing_s / tau_a)
        omega = self.last_omega * e_w
        g, s, c = self._g, math.sin(pitch_rad), math.cos(pitch_rad)
        fx0, fz0 = -g * s, g * c + accel_bias_m_per_s2
        fx = fx0 + (self.last_f[0] - fx0) * e_a
        fz = fz0 + (self.last_f[1] - fz0) * e_a
        if dt_s <= 0.0:
            return ImuReading(omega, fx, fz, False, 0.0, 0.0)
        gyro_extra = 2.0 * cfg.missing_gyro_std_rad_per_s**2 * tau_w * (1.0 - e_w) ** 2 / dt_s
        accel_extra = 2.0 * cfg.missing_accel_std_m_per_s2**2 * tau_a * (1.0 - e_a) ** 2 / dt_s
        return ImuReading(omega, fx, fz, False, gyro_extra, accel_extra)

    def reset_missing(self) -> None:
        """Forget the last reading (after a long gap nothing of it is known any more)."""
        self.last_omega = 0.0
        self.last_f = (0.0, self._g)
        if self.frozen is not None:
            self.frozen.reset()
