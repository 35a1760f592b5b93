"""Where the IR sensors sit relative to the IMU, read from the robot model (URDF), never hard-coded.

The estimator's height state is the height of the IMU frame origin above the ground; each IR sensor is a lever arm
``r_i`` from the IMU in body axes and a beam direction ``u_i`` (its frame's +x axis) in body axes. In the sagittal
plane only the x and z components matter.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kangaroo_pin.errors import EstimationError
from kangaroo_pin.robot.conventions import IR_SENSORS


@dataclass(frozen=True)
class SensorGeometry:
    """IR sensor placement relative to the IMU, in body axes (x forward, z up) [m].

    Attributes:
        names: sensor frame names, in the order of the arrays.
        lever_arm_x_m, lever_arm_z_m: sensor origin minus IMU origin, body x and z [m], shape (2,).
        beam_x, beam_z: unit beam direction (sensor frame +x) in body axes, shape (2,) ([0, -1] = straight down).
    """

    names: tuple[str, ...]
    lever_arm_x_m: np.ndarray
    lever_arm_z_m: np.ndarray
    beam_x: np.ndarray
    beam_z: np.ndarray

    def index(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise EstimationError(f"no IR sensor named {name!r}; valid: {self.names}") from None

    @property
    def baseline_m(self) -> float:
        """Distance between the first two sensors along body x [m]."""
        return float(abs(self.lever_arm_x_m[0] - self.lever_arm_x_m[1]))

    def ranges_m(self, pitch_rad: float, imu_height_m: float) -> np.ndarray:
        """True beam ranges to flat ground [m] for a body at ``pitch_rad`` with the IMU at ``imu_height_m``
        (``inf`` where the beam does not point at the ground)."""
        s, c = np.sin(pitch_rad), np.cos(pitch_rad)
        height = imu_height_m - s * self.lever_arm_x_m + c * self.lever_arm_z_m
        down = s * self.beam_x - c * self.beam_z  # -(world z of the beam): cos(pitch) for a downward beam
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.where(down > 1e-9, height / np.where(down > 1e-9, down, 1.0), np.inf)
        return np.where(height > 0.0, r, 0.0)


def sensor_geometry_from_model(model=None) -> SensorGeometry:
    """Lever arms and beams of the IR sensors relative to the IMU, from the robot's Pinocchio model.

    Args:
        model: a :class:`kangaroo_pin.model.KangarooModel` (default: ``load_robot()``, the shipped URDF).
    Raises:
        EstimationError: the IMU frame is not aligned with the body (the filter assumes gyro y = pitch rate).
    """
    if model is None:
        from kangaroo_pin.model import load_robot  # here: the contract package must not load Pinocchio

        model = load_robot()
    q = model.nominal_configuration(x=0.0, z=0.5, pitch=0.0)
    imu = model.frame_placement(q, "imu")
    base = model.frame_placement(q, "base_link") if model.model.existFrame("base_link") else None
    rot_imu = np.asarray(imu.rotation)
    if base is not None:
        rot_body = np.asarray(base.rotation)
        if not np.allclose(rot_body.T @ rot_imu, np.eye(3), atol=1e-9):
            raise EstimationError(
                "the URDF's imu frame is rotated relative to the body; the pitch filter assumes "
                "IMU axes = body axes (gyro y = pitch rate)"
            )
    lx, lz, bx, bz = [], [], [], []
    for name in IR_SENSORS:
        pl = model.frame_placement(q, name)
        r = rot_imu.T @ (np.asarray(pl.translation) - np.asarray(imu.translation))
        u = rot_imu.T @ np.asarray(pl.rotation)[:, 0]
        lx.append(r[0])
        lz.append(r[2])
        bx.append(u[0])
        bz.append(u[2])
    return SensorGeometry(
        names=IR_SENSORS,
        lever_arm_x_m=np.array(lx),
        lever_arm_z_m=np.array(lz),
        beam_x=np.array(bx),
        beam_z=np.array(bz),
    )
