"""Hip and tail drives: brushed DC motor + planetary gearhead, driven by a voltage (PWM H-bridge) command.

Model of one drive (joint side quantities carry ``joint``; motor side ``motor``):

    V      = clip(V_cmd, -V_supply, +V_supply)                  voltage saturation at the supply [V]
    w_m    = N * qdot_joint                                      motor shaft speed [rad/s]
    i      = clip((V - k_e w_m) / R, -i_max, +i_max)             winding current, back-EMF, driver current limit [A]
    tau    = eta * N * k_t * i                                   joint torque [N m]

The electrical time constant L/R (0.19 ms for the chosen winding) is neglected: it is shorter than the physics
step, so the current is taken to follow the voltage instantly. Gearhead efficiency ``eta`` is applied to the
motor torque in both directions of power flow, and no Coulomb friction or backlash is modelled. The rotor
inertia reflected through the gearhead, N^2 J_rotor, is carried by Pinocchio as the joint's armature
(``pin.Model.armature``), so ABA and the Delassus matrix include it. :meth:`MotorParams.torque_nm` is the readable
model; the plant's compiled per-step version is ``kangaroo_pin.sim.drive_kernels.generalized_torques``, tested
against it. With the driver disabled (``enabled=False``) the windings are open: no current, no torque, the rotor
inertia stays.

The figures are the maxon RE 30 (Ø30 mm, graphite brushes, 60 W, 24 V winding, order no. 310007) on a maxon
GP 32 C planetary gearhead, 33:1 (3 stages); see docs/sim.md for the table and its sources.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from kangaroo_pin.errors import check_range
from kangaroo_pin.robot.conventions import HIP_JOINTS, TAIL_JOINT

if TYPE_CHECKING:
    from kangaroo_pin.model import KangarooModel


@dataclass(frozen=True)
class MotorParams:
    """One brushed DC motor with its gearhead and driver (datasheet figures, SI units).

    Attributes:
        name: what the figures describe.
        terminal_resistance_ohm: winding + brush resistance R [ohm] (RE 30 310007: 0.611 ohm).
        torque_constant_nm_per_a: k_t [N m/A]; the back-EMF constant k_e equals it in SI [V s/rad]
            (RE 30 310007: 25.9 mN m/A, speed constant 369 rpm/V).
        rotor_inertia_kg_m2: rotor inertia [kg m^2] (RE 30: 33.5 g cm^2).
        terminal_inductance_h: L [H] (RE 30 310007: 0.119 mH); documented only: L/R is neglected.
        gear_ratio: gearhead reduction N (GP 32 C 3-stage: 33:1; belt / bevel stage 1:1).
        gear_efficiency: gearhead efficiency eta (GP 32 C 3-stage: 0.70).
        supply_voltage_v: H-bridge supply [V] (the motor's nominal 24 V).
        current_limit_a: driver current limit [A] (our choice: 10 A, ~3x the motor's 3.4 A nominal current,
            i.e. short bursts; gives eta N k_t i_max = 5.98 N m at the joint, the URDF effort limit of 6 N m).
    """

    name: str = "maxon RE 30 (310007, 24 V) + GP 32 C 33:1"
    terminal_resistance_ohm: float = 0.611
    torque_constant_nm_per_a: float = 25.9e-3
    rotor_inertia_kg_m2: float = 33.5e-7
    terminal_inductance_h: float = 0.119e-3
    gear_ratio: float = 33.0
    gear_efficiency: float = 0.70
    supply_voltage_v: float = 24.0
    current_limit_a: float = 10.0

    def __post_init__(self) -> None:
        check_range("terminal_resistance_ohm", self.terminal_resistance_ohm, 0.0, 1e3, "ohm", low_open=True)
        check_range("torque_constant_nm_per_a", self.torque_constant_nm_per_a, 0.0, 10.0, "N m/A", low_open=True)
        check_range("rotor_inertia_kg_m2", self.rotor_inertia_kg_m2, 0.0, 1.0, "kg m^2")
        check_range("terminal_inductance_h", self.terminal_inductance_h, 0.0, 1.0, "H")
        check_range("gear_ratio", self.gear_ratio, 0.0, 1e4, low_open=True)
        check_range("gear_efficiency", self.gear_efficiency, 0.0, 1.0, low_open=True)
        check_range("supply_voltage_v", self.supply_voltage_v, 0.0, 1e3, "V", low_open=True)
        check_range("current_limit_a", self.current_limit_a, 0.0, 1e3, "A", low_open=True)

    # ---- derived figures at the joint (used in docs and tests)
    @property
    def reflected_inertia_kg_m2(self) -> float:
        """Rotor inertia seen at the joint, N^2 J_rotor [kg m^2]."""
        return self.gear_ratio**2 * self.rotor_inertia_kg_m2

    @property
    def no_load_speed_rad_per_s(self) -> float:
        """Joint speed at full supply voltage and zero current [rad/s]."""
        return self.supply_voltage_v / (self.torque_constant_nm_per_a * self.gear_ratio)

    @property
    def peak_torque_nm(self) -> float:
        """Joint torque at the current limit [N m]."""
        return self.gear_efficiency * self.gear_ratio * self.torque_constant_nm_per_a * self.current_limit_a

    @property
    def electrical_time_constant_s(self) -> float:
        """L / R [s] (neglected by the model)."""
        return self.terminal_inductance_h / self.terminal_resistance_ohm

    def short_circuit_damping_nms_per_rad(self) -> float:
        """Joint damping when the driver holds 0 V (windings shorted), eta N^2 k_t^2 / R [N m s/rad]."""
        kt = self.torque_constant_nm_per_a
        return self.gear_efficiency * self.gear_ratio**2 * kt * kt / self.terminal_resistance_ohm

    def torque_nm(self, volts: float, joint_rate_rad_per_s: float) -> tuple[float, float]:
        """(joint torque [N m], current [A]) for a terminal voltage command [V] and joint speed [rad/s].

        The reference version of the motor model (the module docstring's four lines); the plant's compiled
        ``kangaroo_pin.sim.drive_kernels.generalized_torques`` must agree with it.
        """
        v = min(max(volts, -self.supply_voltage_v), self.supply_voltage_v)
        i = (v - self.torque_constant_nm_per_a * self.gear_ratio * joint_rate_rad_per_s) / self.terminal_resistance_ohm
        i = min(max(i, -self.current_limit_a), self.current_limit_a)
        return self.gear_efficiency * self.gear_ratio * self.torque_constant_nm_per_a * i, i


HIP_MOTOR = MotorParams()
"""Both hip drives (belt stage 1:1 to the hip axis)."""

TAIL_MOTOR = MotorParams(name="maxon RE 30 (310007, 24 V) + GP 32 C 33:1 + bevel pair 1:1")
"""The tail drive (the bevel pair of Section IV taken as 1:1)."""


def rotor_armature(robot: KangarooModel, hip_motor: MotorParams, tail_motor: MotorParams) -> np.ndarray:
    """(nv,) joint-space armature of ``robot``: N^2 J_rotor on both hips and the tail, 0 elsewhere [kg m^2].
    The plant and the controller's model both put it in ``pin.Model.armature``."""
    arm = np.zeros(robot.model.nv)
    for joint, motor in ((HIP_JOINTS[0], hip_motor), (HIP_JOINTS[1], hip_motor), (TAIL_JOINT, tail_motor)):
        arm[robot.v_index(joint)] = motor.reflected_inertia_kg_m2
    return arm


def leg_rim_speed_at_half_no_load_m_per_s(motor: MotorParams, rim_radius_m: float) -> float:
    """Rolling speed r * w of the rim at half the no-load speed, where the drive gives half its stall torque [m/s]."""
    return rim_radius_m * 0.5 * motor.no_load_speed_rad_per_s


__all__ = ["MotorParams", "HIP_MOTOR", "TAIL_MOTOR", "rotor_armature", "leg_rim_speed_at_half_no_load_m_per_s"]
