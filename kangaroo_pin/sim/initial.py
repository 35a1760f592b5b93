"""Initial states of the plant: a flight state just before a touchdown condition, and a drop from a height.

Touchdown condition (the R-SLIP's, see kangaroo_pin.rslip.stride): speed V [m/s] at angle alpha [rad] below the
forward horizontal, velocity (V cos alpha, -V sin alpha); landing angle beta [rad] between the horizontal and the
segment rim centre -> hip, the hip behind (-x) and above the centre. The rim centre C lies r below the hip along
the leg's diameter at hip angle 0; rotating the leg by the total angle a = pitch + hip (spring at rest) about +y
puts the hip at angle pi/2 - a about C (x-z plane, atan2(z, x)); that angle must be pi - beta, so

    q_hip = -(pi/2 - beta) - pitch.

At touchdown the rim's lowest point C - r z is on the ground (so the hip height is r (1 + sin beta) above the
contact's ground), and every body moves with the same velocity (joint rates zero, pitch rate ``pitch_rate``).
``time_before_s`` backs the state off along its ballistic flight, so the touchdown happens at that time with
exactly (V, alpha) if pitch_rate = 0 (then the robot translates rigidly and its COM moves on a parabola).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from kangaroo_pin.errors import ParameterError, check_range
from kangaroo_pin.model import KangarooModel
from kangaroo_pin.robot.conventions import HIP_JOINTS, hip_angle_for_landing_angle  # the contract's, re-exported


def touchdown_state(
    robot: KangarooModel,
    speed_m_per_s: float,
    alpha_rad: float,
    beta_rad: float,
    *,
    pitch_rad: float = 0.0,
    tail_rad: float | None = None,
    x_rim_centre_m: float = 0.0,
    ground_height_m: float = 0.0,
    time_before_s: float = 0.0,
    pitch_rate_rad_per_s: float = 0.0,
    gravity_m_per_s2: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(q, v) of the robot ``time_before_s`` [s] before touching down with (V, alpha, beta) on flat ground.

    Args:
        robot: the model (sagittal root).
        speed_m_per_s: touchdown speed V [m/s].
        alpha_rad: velocity angle below the forward horizontal [rad], in (-pi/2, pi/2).
        beta_rad: landing angle [rad]; the contact below the centre is on the arc iff
            max(0, zeta - pi/2) < beta < pi/2 (at pitch 0).
        pitch_rad, tail_rad: body pitch (REP 103, positive nose down) and tail angle [rad].
        x_rim_centre_m: abscissa of the rim centre (the contact point) at touchdown [m].
        ground_height_m: ground height under the contact [m].
        time_before_s: back the state off along the ballistic flight by this time [s].
    """
    if robot.root != "sagittal":
        raise ParameterError("touchdown_state needs the sagittal root")
    check_range("speed_m_per_s", speed_m_per_s, 0.0, 100.0, "m/s")
    check_range("alpha_rad", alpha_rad, -0.5 * math.pi, 0.5 * math.pi, "rad", low_open=True, high_open=True)
    check_range("beta_rad", beta_rad, 0.0, math.pi, "rad", low_open=True, high_open=True)
    check_range("time_before_s", time_before_s, 0.0, 10.0, "s")
    p = robot.params
    g = p.gravity_m_per_s2 if gravity_m_per_s2 is None else gravity_m_per_s2
    r = p.rim_radius_m
    hip = hip_angle_for_landing_angle(beta_rad, pitch_rad)
    q = robot.nominal_configuration(
        x=x_rim_centre_m - r * math.cos(beta_rad),
        z=ground_height_m + r * (1.0 + math.sin(beta_rad)),
        pitch=pitch_rad,
        hip=hip,
        tail=tail_rad,
    )
    vx = speed_m_per_s * math.cos(alpha_rad)
    vz = -speed_m_per_s * math.sin(alpha_rad)
    v = np.zeros(robot.nv)
    v[0], v[1], v[2] = vx, vz, pitch_rate_rad_per_s
    if time_before_s > 0.0:
        T = time_before_s
        # rigid translation under gravity: back along the parabola (and the pitch rate, if any)
        q[0] -= vx * T
        q[1] -= vz * T + 0.5 * g * T * T
        q[2] -= pitch_rate_rad_per_s * T
        for j in HIP_JOINTS:
            q[robot.q_index(j)] = hip
        v[1] = vz + g * T
    return q, v


def drop_state(
    robot: KangarooModel,
    height_m: float,
    *,
    pitch_rad: float = 0.0,
    hip_rad: float = 0.0,
    tail_rad: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(q, v) at rest with the lowest point of the legs (the tips, at hip angle 0) ``height_m`` above z = 0."""
    check_range("height_m", height_m, 0.0, 10.0, "m")
    r = robot.params.rim_radius_m
    q = robot.nominal_configuration(z=2.0 * r + height_m, pitch=pitch_rad, hip=hip_rad, tail=tail_rad)
    return q, np.zeros(robot.nv)


class InitialCondition:
    """Anything with ``state(robot) -> (q, v)`` can start an episode of the SimBackend."""

    def state(self, robot: KangarooModel) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover - interface
        raise NotImplementedError


@dataclass(frozen=True)
class TouchdownCondition(InitialCondition):
    """Start ``time_before_s`` before a touchdown with (V, alpha, beta); defaults: the paper's 1.5 m/s, 44, 58 deg."""

    speed_m_per_s: float = 1.5
    alpha_rad: float = math.radians(44.0)
    beta_rad: float = math.radians(58.0)
    pitch_rad: float = 0.0
    tail_rad: float | None = None
    time_before_s: float = 0.05

    def state(self, robot: KangarooModel) -> tuple[np.ndarray, np.ndarray]:
        return touchdown_state(
            robot,
            self.speed_m_per_s,
            self.alpha_rad,
            self.beta_rad,
            pitch_rad=self.pitch_rad,
            tail_rad=self.tail_rad,
            time_before_s=self.time_before_s,
        )


@dataclass(frozen=True)
class DropCondition(InitialCondition):
    """Start at rest with the leg tips ``height_m`` above the ground."""

    height_m: float = 0.1
    pitch_rad: float = 0.0
    hip_rad: float = 0.0
    tail_rad: float | None = None

    def state(self, robot: KangarooModel) -> tuple[np.ndarray, np.ndarray]:
        return drop_state(robot, self.height_m, pitch_rad=self.pitch_rad, hip_rad=self.hip_rad, tail_rad=self.tail_rad)


__all__ = [
    "hip_angle_for_landing_angle",
    "touchdown_state",
    "drop_state",
    "InitialCondition",
    "TouchdownCondition",
    "DropCondition",
]
