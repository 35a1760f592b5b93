"""The true physical quantities the sensor models turn into readings (simulation only: the robot has no truth)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class SensorTruth:
    """True physical quantities the sensor models turn into readings (computed by the plant from Pinocchio).

    Attributes:
        t_s: time [s].
        gyro_true_rad_per_s: angular velocity of the IMU frame, in the IMU frame (3,) [rad/s].
        specific_force_true_m_per_s2: classical acceleration minus gravity at the IMU, in the IMU frame (3,).
        ir_range_true_m: per IR sensor frame name, distance along its beam (+x of its frame) to the ground [m];
            ``inf`` when the beam does not hit the ground.
        joint_angles_rad: per actuated joint name, its true angle [rad].
    """

    t_s: float
    gyro_true_rad_per_s: np.ndarray
    specific_force_true_m_per_s2: np.ndarray
    ir_range_true_m: dict[str, float] = field(default_factory=dict)
    joint_angles_rad: dict[str, float] = field(default_factory=dict)
