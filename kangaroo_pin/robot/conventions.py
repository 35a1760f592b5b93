"""Conventions every layer shares: joint and sensor names, gravity, the paper's angles and its touchdown condition.

Frames follow ROS REP 103 (x forward, y left, z up); pitch is the rotation about +y, so positive pitch is
nose-down. The paper's angles in this convention (docs/rslip.md has the figure):

* ``alpha`` (velocity angle): the COM velocity's angle below the horizontal at touchdown [rad].
* ``beta`` (landing angle): the angle between the horizontal and the segment rim centre -> COM at touchdown, the
  COM behind (-x) and above the centre [rad].
* ``theta`` (R-SLIP rolling angle): ``theta0 = pi/2 - beta + zeta/2`` at touchdown, ``zeta`` the rim's arc span.
* hip angle (the URDF's ``hip_left`` / ``hip_right``, about +y): ``q_hip = -(pi/2 - beta) - pitch`` puts the hip at
  landing angle ``beta`` behind the rim centre for a body at ``pitch``.

Gravity: :data:`GRAVITY_M_PER_S2` is the gravitational acceleration of the physics (plant, template, controller and
estimator alike); :data:`STANDARD_GRAVITY_M_PER_S2` is the unit ``g`` of the datasheets (ranges and noise given in
g or mg), a unit conversion and not a physical parameter.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from kangaroo_pin.errors import ParameterError

#: The gravitational acceleration of every model in the project [m/s^2] (Table I of the paper).
GRAVITY_M_PER_S2: float = 9.81
#: The unit g of datasheet figures (ISO 80000-3) [m/s^2].
STANDARD_GRAVITY_M_PER_S2: float = 9.80665

HIP_JOINTS: tuple[str, str] = ("hip_left", "hip_right")
SPRING_JOINTS: tuple[str, str] = ("spring_left", "spring_right")
TAIL_JOINT: str = "tail"
#: The driven joints, in the order of motor commands, encoder samples and voltage arrays.
ACTUATED_JOINTS: tuple[str, str, str] = (HIP_JOINTS[0], HIP_JOINTS[1], TAIL_JOINT)
IR_SENSORS: tuple[str, str] = ("ir_front", "ir_rear")
#: Sensor frames the URDF must carry.
SENSOR_FRAMES: tuple[str, ...] = ("imu", *IR_SENSORS)


def hip_angle_for_landing_angle(beta_rad: float, pitch_rad: float = 0.0) -> float:
    """Hip angle [rad] that puts the hip at landing angle ``beta_rad`` behind the rim centre, body at ``pitch_rad``."""
    return -(0.5 * math.pi - beta_rad) - pitch_rad


def landing_angle_for_hip_angle(hip_rad: float, pitch_rad: float = 0.0) -> float:
    """Inverse of :func:`hip_angle_for_landing_angle`: the landing angle beta [rad] of a hip angle at a pitch."""
    return hip_rad + pitch_rad + 0.5 * math.pi


def rslip_theta0_rad(beta_rad: float, zeta_rad: float) -> float:
    """The R-SLIP rolling angle at touchdown for landing angle ``beta_rad`` and arc span ``zeta_rad`` [rad]."""
    return 0.5 * math.pi - beta_rad + 0.5 * zeta_rad


@dataclass(frozen=True)
class GaitCondition:
    """A touchdown condition (speed, velocity angle, landing angle): what indexes the gait database and starts an
    R-SLIP stride. (Not :class:`kangaroo_pin.sim.initial.TouchdownCondition`, a simulation start state built from one.)

    Attributes:
        speed_m_per_s: COM speed at touchdown [m/s].
        alpha_rad: velocity angle below the horizontal [rad].
        beta_rad: landing angle [rad].
    """

    speed_m_per_s: float
    alpha_rad: float
    beta_rad: float

    def __post_init__(self) -> None:
        for name in ("speed_m_per_s", "alpha_rad", "beta_rad"):
            if not math.isfinite(getattr(self, name)):
                raise ParameterError(f"GaitCondition.{name} = {getattr(self, name)!r}: must be finite")

    @classmethod
    def from_degrees(cls, speed_m_per_s: float, alpha_deg: float, beta_deg: float) -> GaitCondition:
        """The condition from degrees, as the CLI and config files give them."""
        return cls(float(speed_m_per_s), math.radians(alpha_deg), math.radians(beta_deg))


#: The paper's running condition: 1.5 m/s at alpha = 44 deg, landing at beta = 58 deg (Section III).
PAPER_TOUCHDOWN = GaitCondition(1.5, math.radians(44.0), math.radians(58.0))
