"""IMU-only baselines for the EKF, behind the same ``update(sample) -> PitchEstimate`` interface.

* :class:`ComplementaryFilter`: gyro integration blended with the accelerometer's tilt, the accelerometer term
  gated on ``| |f| - g |`` so free fall and impacts are ignored.
* :class:`MadgwickFilter`: ``ahrs.filters.Madgwick`` (IMU variant, ``updateIMU``). ahrs quaternions are
  ``[w, x, y, z]`` and rotate sensor axes into the earth frame whose gravity is +z (its objective compares
  ``R(q)^T e_z`` with the normalised accelerometer reading), which is REP 103 for our z-up frames; a pure pitch
  ``theta`` about +y is ``q = [cos(theta/2), 0, sin(theta/2), 0]`` and pitch = asin(2 (w y - x z)). The sample
  period is passed per call (``dt``), the gain is ahrs' default for IMUs (0.033).

Neither estimates a gyro bias online, so both subtract one calibrated while the robot stands still at the start
(the mean gyro over ``calibration_s``; what a robot does before it runs). Without a standing phase in the data set
``calibration_s = 0``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from kangaroo_pin.errors import check_range
from kangaroo_pin.estimation.ekf import PitchEstimate
from kangaroo_pin.robot.conventions import GRAVITY_M_PER_S2
from kangaroo_pin.robot.conventions import STANDARD_GRAVITY_M_PER_S2 as STANDARD_GRAVITY
from kangaroo_pin.robot.samples import SensorSample


class _GyroCalibration:
    """Mean gyro over the first ``duration_s`` seconds (the robot stands still)."""

    def __init__(self, duration_s: float) -> None:
        self.duration_s = duration_s
        self._sum = np.zeros(3)
        self._n = 0
        self._t0: float | None = None
        self.bias = np.zeros(3)

    def feed(self, t: float, gyro: np.ndarray) -> None:
        if self._t0 is None:
            self._t0 = t
        if t - self._t0 < self.duration_s:
            self._sum += gyro
            self._n += 1
            self.bias = self._sum / self._n


def _valid_imu(sample: SensorSample):
    imu = sample.imu
    if imu is None:
        return None
    g = np.asarray(imu.gyro_rad_per_s, dtype=float)
    a = np.asarray(imu.accel_m_per_s2, dtype=float)
    if g.shape != (3,) or a.shape != (3,) or not (np.all(np.isfinite(g)) and np.all(np.isfinite(a))):
        return None
    return g, a


@dataclass(frozen=True)
class ComplementaryConfig:
    """Attributes:
    time_constant_s: crossover time constant [s]: gyro above 1/(2 pi tau), accelerometer below.
    accel_gate_m_per_s2: the accelerometer term is used only when | |f| - g | is below this.
    calibration_s: stand-still gyro bias calibration at the start [s].
    """

    time_constant_s: float = 1.0
    accel_gate_m_per_s2: float = 0.15 * STANDARD_GRAVITY
    calibration_s: float = 1.0
    gravity_m_per_s2: float = GRAVITY_M_PER_S2

    def __post_init__(self) -> None:
        check_range("time_constant_s", self.time_constant_s, 0.0, 1e4, "s", low_open=True)
        check_range("accel_gate_m_per_s2", self.accel_gate_m_per_s2, 0.0, 1e3, "m/s^2")
        check_range("calibration_s", self.calibration_s, 0.0, 1e4, "s")


class ComplementaryFilter:
    """First-order complementary pitch filter with a gated accelerometer term."""

    def __init__(self, config: ComplementaryConfig | None = None) -> None:
        self.config = config or ComplementaryConfig()
        self._cal = _GyroCalibration(self.config.calibration_s)
        self._pitch: float | None = None
        self._t: float | None = None
        self._rate = 0.0

    def update(self, sample: SensorSample) -> PitchEstimate:
        cfg = self.config
        t = float(sample.t_s)
        m = _valid_imu(sample)
        if m is None or (self._t is not None and t < self._t):
            return PitchEstimate(
                t_s=t, pitch_rad=math.nan if self._pitch is None else self._pitch, pitch_rate_rad_per_s=self._rate
            )
        g, a = m
        self._cal.feed(t, g)
        acc_pitch = math.atan2(-a[0], a[2])
        if self._pitch is None:
            self._pitch, self._t = acc_pitch, t
        dt = t - (t if self._t is None else self._t)
        self._t = t
        self._rate = float(g[1] - self._cal.bias[1])
        self._pitch += self._rate * dt
        if abs(math.sqrt(a @ a) - cfg.gravity_m_per_s2) < cfg.accel_gate_m_per_s2:
            k = dt / (cfg.time_constant_s + dt)
            self._pitch += k * (acc_pitch - self._pitch)
        return PitchEstimate(
            t_s=t, pitch_rad=self._pitch, pitch_rate_rad_per_s=self._rate, gyro_bias_rad_per_s=float(self._cal.bias[1])
        )


@dataclass(frozen=True)
class MadgwickConfig:
    """Attributes:
    gain: Madgwick's beta (ahrs' default for IMUs, 0.033).
    calibration_s: stand-still gyro bias calibration at the start [s].
    """

    gain: float = 0.033
    calibration_s: float = 1.0

    def __post_init__(self) -> None:
        check_range("gain", self.gain, 0.0, 100.0, low_open=True)
        check_range("calibration_s", self.calibration_s, 0.0, 1e4, "s")


class MadgwickFilter:
    """``ahrs.filters.Madgwick`` (IMU variant), pitch extracted from its quaternion."""

    def __init__(self, config: MadgwickConfig | None = None, tick_s: float = 0.002) -> None:
        # imported here, not at module top: ahrs is an optional dependency (the "test" extra), only this baseline
        # needs it, and the EKF and the complementary filter must import without it
        from ahrs.filters import Madgwick

        self.config = config or MadgwickConfig()
        self._mad = Madgwick(gain=self.config.gain, frequency=1.0 / tick_s)
        self._cal = _GyroCalibration(self.config.calibration_s)
        self._q: np.ndarray | None = None
        self._t: float | None = None
        self._rate = 0.0

    @staticmethod
    def pitch_from_quaternion(q: np.ndarray) -> float:
        """Pitch about +y [rad] of an ahrs ``[w, x, y, z]`` sensor-to-earth quaternion."""
        w, x, y, z = q
        return math.asin(max(-1.0, min(1.0, 2.0 * (w * y - x * z))))

    def update(self, sample: SensorSample) -> PitchEstimate:
        t = float(sample.t_s)
        m = _valid_imu(sample)
        if m is None or (self._t is not None and t < self._t):
            p = math.nan if self._q is None else self.pitch_from_quaternion(self._q)
            return PitchEstimate(t_s=t, pitch_rad=p, pitch_rate_rad_per_s=self._rate)
        g, a = m
        self._cal.feed(t, g)
        if self._q is None:
            th = math.atan2(-a[0], a[2])
            self._q = np.array([math.cos(th / 2), 0.0, math.sin(th / 2), 0.0])
            self._t = t
        dt = t - (t if self._t is None else self._t)
        self._t = t
        gc = g - self._cal.bias
        self._rate = float(gc[1])
        if dt > 0.0:
            self._q = self._mad.updateIMU(self._q, gyr=gc, acc=a, dt=dt)
        return PitchEstimate(
            t_s=t,
            pitch_rad=self.pitch_from_quaternion(self._q),
            pitch_rate_rad_per_s=self._rate,
            gyro_bias_rad_per_s=float(self._cal.bias[1]),
        )
