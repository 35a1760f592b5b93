"""Forward speed at lift-off from one stance: rolling-leg kinematics fitted with the double-integrated accelerometer.

The EKF estimates pitch, height and vertical velocity; nothing on the robot measures the horizontal velocity
directly. Over a stance two things do:

* the rolling leg. The arc rolls without slipping, so its centre moves forward by r times the arc's absolute
  rotation (pitch + hip + spring, about +y), and the IMU sits at a known place relative to it:

      x_imu(t) = r theta_arc(t) - x(R(a) P_s + R(a + s) (C - P_s)) + x(R(p) r_imu) + const,   a = p + hip,

  with P_s the spring joint and C the rim centre in the hip frame, s the spring angle (solved each tick from the
  EKF's height, :meth:`BeliefModel.stance_spring_angle`), r_imu the IMU in the body frame. Position level: no
  differentiation of noisy angles.
* the accelerometer, rotated to the world with the estimated pitch: a_x = cos(p) f_x + sin(p) (f_z - b_z). Its
  double integral D(t) from a start time t1 gives the IMU's horizontal motion up to the unknown velocity v1 there.

So x_kin(t_i) - D(t_i) = x0 + v1 (t_i - t1) for every stance tick where the leg surely rolls: a two-parameter
linear least-squares fit gives v1, and the single integral of a_x from t1 to now carries it to the present, which
covers the end of the stance where the rolling kinematics no longer hold (the spring unloads, the rim lifts) and
the ticks the lift-off detection lags. In flight the COM's horizontal velocity is constant; the IMU is mounted at
the robot's COM (within 7 mm), so its velocity is the COM's up to the pitch rate times that offset.

Ticks used for the fit: from ``settle_s`` after the detected touchdown (the impact rings the accelerometer and the
rim may still slide) while the spring is loaded beyond ``loaded_rad`` (the rim surely carries the robot).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from kangaroo_pin.errors import check_range


@dataclass(frozen=True)
class ForwardSpeedConfig:
    """Which stance ticks the fit uses [s, rad] and how many it needs."""

    settle_s: float = 0.01
    loaded_rad: float = math.radians(12.0)
    min_samples: int = 8

    def __post_init__(self) -> None:
        check_range("settle_s", self.settle_s, 0.0, 0.2, "s")
        check_range("loaded_rad", self.loaded_rad, 0.0, 1.0, "rad")
        check_range("min_samples", self.min_samples, 3, 1000)


class StanceForwardSpeed:
    """Collects one stance's samples and estimates the IMU's horizontal velocity [m/s] at any later time.

    Args:
        rim_radius_m: the arc's rolling radius r [m].
        spring_in_hip_m: (x, z) of the spring joint P_s in the hip frame [m].
        centre_from_spring_m: (x, z) of C - P_s, the rim centre relative to the spring joint, in the rod frame [m].
        imu_in_body_m: (x, z) of the IMU relative to the hip axis in the body frame [m].
        control_period_s: time between samples [s] (the accelerometer reads the mean over one period).
    """

    def __init__(
        self,
        rim_radius_m: float,
        spring_in_hip_m: tuple[float, float],
        centre_from_spring_m: tuple[float, float],
        imu_in_body_m: tuple[float, float],
        control_period_s: float,
        config: ForwardSpeedConfig | None = None,
    ) -> None:
        self.config = config or ForwardSpeedConfig()
        self._r = rim_radius_m
        self._ps = spring_in_hip_m
        self._d = centre_from_spring_m
        self._imu = imu_in_body_m
        self._dt = control_period_s
        self.start(-math.inf)

    def start(self, touchdown_s: float) -> None:
        """A new stance began at ``touchdown_s`` [s]: forget the previous one."""
        self._t0 = touchdown_s
        self._t: list[float] = []
        self._x: list[float] = []  # x_imu from the rolling kinematics [m]
        self._usable: list[bool] = []
        self._a: list[float] = []  # horizontal acceleration of the IMU point [m/s^2]

    def kinematic_x(self, pitch_rad: float, hip_rad: float, spring_rad: float) -> float:
        """IMU x position from the rolling leg, up to a constant of the stance [m]."""
        a = pitch_rad + hip_rad
        sx, sz = self._ps
        dx, dz = self._d
        # rotation about +y acting on (x, z): x' = x cos + z sin
        cx = (sx * math.cos(a) + sz * math.sin(a)) + (dx * math.cos(a + spring_rad) + dz * math.sin(a + spring_rad))
        ix, iz = self._imu
        return self._r * (a + spring_rad) - cx + (ix * math.cos(pitch_rad) + iz * math.sin(pitch_rad))

    def add(
        self,
        t_s: float,
        pitch_rad: float,
        hip_rad: float,
        spring_rad: float,
        rolling: bool,
        accel_x_m_per_s2: float,
        accel_z_m_per_s2: float,
        accel_bias_z_m_per_s2: float = 0.0,
    ) -> None:
        """One tick: the estimate (pitch, mean hip angle, solved spring angle), whether the leg is in stance, and
        the accelerometer's specific force in the IMU frame (x forward, z up) with the EKF's z bias."""
        c = self.config
        az = accel_z_m_per_s2 - (accel_bias_z_m_per_s2 if math.isfinite(accel_bias_z_m_per_s2) else 0.0)
        self._t.append(t_s)
        self._a.append(math.cos(pitch_rad) * accel_x_m_per_s2 + math.sin(pitch_rad) * az)
        ok = rolling and t_s - self._t0 >= c.settle_s and abs(spring_rad) >= c.loaded_rad
        self._usable.append(ok)
        self._x.append(self.kinematic_x(pitch_rad, hip_rad, spring_rad) if ok else math.nan)

    def estimate(self) -> float | None:
        """Horizontal velocity of the IMU at the last sample [m/s], or None (too few usable ticks)."""
        use = np.flatnonzero(self._usable)
        if len(use) < self.config.min_samples:
            return None
        i1 = int(use[0])
        a = np.asarray(self._a[i1:])
        dt = self._dt
        # sample k reads the mean acceleration over (t_k - dt, t_k]: v(t_k) - v(t_1) = dt * sum_{j=2..k} a_j
        v_rel = np.concatenate(([0.0], np.cumsum(a[1:]) * dt))
        d = np.concatenate(([0.0], np.cumsum(0.5 * (v_rel[1:] + v_rel[:-1])) * dt))
        k = use - i1
        t = np.asarray(self._t)[use] - self._t[i1]
        y = np.asarray(self._x)[use] - d[k]
        A = np.stack([np.ones_like(t), t], axis=1)
        (x0, v1), *_ = np.linalg.lstsq(A, y, rcond=None)
        return float(v1 + v_rel[-1])
