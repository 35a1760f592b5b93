"""The homing stand: the simulated robot held still in the air, its legs and tail free to move.

Homing (:mod:`kangaroo_pin.control.homing`) runs before the hopping, with the robot on a stand: nothing touches the
ground and the body does not move. The simulation holds the body with the plant's pitch lock (a 1e9 kg m^2
armature on the pitch DoF, ``PlantConfig.lock_pitch``) and a model without gravity, 1 m above the ground: the
body's x and z are free but only move by the legs' and tail's reaction (millimetres), and no gravity torque loads
the joints (on the real stand the legs hang; the servo's integral-free PD then settles a little off its target,
which homing does not depend on: it reads the encoder at each switch edge, not the target).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import pinocchio as pin

from kangaroo_pin.model import KangarooModel
from kangaroo_pin.robot.conventions import ACTUATED_JOINTS
from kangaroo_pin.sim.backend_sim import SimConfig
from kangaroo_pin.sim.initial import InitialCondition
from kangaroo_pin.sim.plant import PlantConfig
from kangaroo_pin.sim.sensors import SensorSuiteConfig

__all__ = ["StandCondition", "stand_robot", "stand_sim_config", "STAND_HEIGHT_M"]

STAND_HEIGHT_M = 1.0
"""The hips' height above the ground on the stand [m] (the legs and tail reach 0.35 m at most)."""


@dataclass(frozen=True)
class StandCondition(InitialCondition):
    """At rest on the stand with the joints at ``joint_angles_rad`` (ACTUATED_JOINTS order) [rad]."""

    joint_angles_rad: tuple[float, float, float] = (0.0, 0.0, 0.785)

    def state(self, robot: KangarooModel) -> tuple[np.ndarray, np.ndarray]:
        q = robot.nominal_configuration(z=STAND_HEIGHT_M)
        for joint, angle in zip(ACTUATED_JOINTS, self.joint_angles_rad):
            q[robot.q_index(joint)] = angle
        return q, np.zeros(robot.nv)


def stand_robot(robot: KangarooModel) -> KangarooModel:
    """A copy of ``robot`` without gravity (the stand carries the weight)."""
    model = pin.Model(robot.model)
    model.gravity = pin.Motion.Zero()
    return replace(robot, model=model, _data=model.createData())


def stand_sim_config(
    sensors: SensorSuiteConfig, joint_angles_rad: tuple[float, float, float], plant: PlantConfig | None = None
) -> SimConfig:
    """The simulated episode on the stand: ``sensors`` (with their homing part), the joints starting at
    ``joint_angles_rad`` [rad], the body's pitch locked (``plant``'s other settings kept)."""
    return SimConfig(
        plant=replace(plant or PlantConfig(), lock_pitch=True),
        sensors=sensors,
        keep_truth_log=False,
        initial=StandCondition(joint_angles_rad),
    )
