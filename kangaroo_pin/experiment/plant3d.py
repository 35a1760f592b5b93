"""The 3-D plant of ``ExperimentConfig.model = "3d"``: its start state and the attitude the judge reads.

The free-flyer robot (``load_robot(root="free-flyer")``, docs/sim.md "The 3-D plant") starts at the same touchdown
condition as the sagittal one, heading along +x with no roll and no lateral velocity: the sagittal start state
carried over (position (x, 0, z), the pitch as a rotation about +y, the free flyer's velocity in body axes).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from kangaroo_pin.errors import ParameterError
from kangaroo_pin.model import KangarooModel, load_robot
from kangaroo_pin.sim.initial import InitialCondition, TouchdownCondition

__all__ = ["FreeFlyerTouchdown", "free_flyer_state", "roll_pitch_yaw"]


def free_flyer_state(
    free_flyer: KangarooModel, q_sagittal: np.ndarray, v_sagittal: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The free-flyer (q, v) of a sagittal (q, v): the same motion in the x-z plane, no roll, yaw or lateral
    motion (q: position [m], unit quaternion, joints [rad]; v: body-frame linear [m/s] and angular [rad/s])."""
    if free_flyer.root != "free-flyer":
        raise ParameterError(f"free_flyer_state needs the free-flyer root; this model has root {free_flyer.root!r}")
    x, z, pitch = (float(a) for a in q_sagittal[:3])
    R = pin.utils.rpyToMatrix(0.0, pitch, 0.0)
    q = free_flyer.neutral()
    q[:3] = (x, 0.0, z)
    q[3:7] = pin.Quaternion(R).coeffs()
    q[7:] = q_sagittal[3:]
    v = np.zeros(free_flyer.nv)
    v[0:3] = R.T @ np.array([v_sagittal[0], 0.0, v_sagittal[1]])
    v[3:6] = R.T @ np.array([0.0, v_sagittal[2], 0.0])
    v[6:] = v_sagittal[3:]
    return q, v


@dataclass(frozen=True)
class FreeFlyerTouchdown(InitialCondition):
    """A :class:`TouchdownCondition` for the free-flyer robot: the sagittal start state of the same robot
    description, carried into 3-D by :func:`free_flyer_state`."""

    sagittal: TouchdownCondition

    def state(self, robot: KangarooModel) -> tuple[np.ndarray, np.ndarray]:
        planar = load_robot(urdf_path=robot.urdf_path, params=robot.params)
        return free_flyer_state(robot, *self.sagittal.state(planar))


def roll_pitch_yaw(quaternion_xyzw: np.ndarray) -> tuple[float, float, float]:
    """Roll about x, pitch about y, yaw about z [rad] (Z-Y-X: R = Rz(yaw) Ry(pitch) Rx(roll)) of a unit
    quaternion (x, y, z, w), Pinocchio's order in the free flyer's q; pitch in [-pi/2, pi/2]."""
    x, y, z, w = (float(a) for a in quaternion_xyzw)
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw
