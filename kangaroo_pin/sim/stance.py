"""One passive stance of the plant, measured like the R-SLIP's: touchdown, lift-off, lift-off angle.

Lift-off is where the left spring returns to rest after being compressed (the R-SLIP's definition; the spring
angle crossing back through zero, linearly interpolated within the step). The lift-off angle is the angle of the
segment rim centre -> hip above the forward horizontal at that instant (kangaroo_pin.rslip convention).
The contact's own end (the last step with an arc pushing) is reported too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from kangaroo_pin.errors import SimulationError
from kangaroo_pin.robot.conventions import SPRING_JOINTS
from kangaroo_pin.sim.plant import Plant


@dataclass(frozen=True)
class StanceResult:
    """Figures of one stance (SI units).

    Attributes:
        touchdown_time_s: first arc contact (interpolated within the step from the closing gap) [s].
        liftoff_time_s: the left spring back at rest [s].
        stance_time_s: liftoff_time_s - touchdown_time_s [s].
        contact_end_time_s: end of the last step in which an arc pushed on the ground [s].
        liftoff_angle_rad: rim centre -> hip above the forward horizontal at lift-off [rad].
        liftoff_q, liftoff_v: the state at lift-off (interpolated).
        max_spring_deflection_rad: largest |spring angle| of either leg during the stance [rad].
        max_friction_ratio: largest |lambda_t| / lambda_n of an arc contact during the stance.
        slip_steps: steps in which an arc contact's friction was on the cone.
        energy_touchdown_j, energy_liftoff_j: total energy just after touchdown and at lift-off [J].
    """

    touchdown_time_s: float
    liftoff_time_s: float
    stance_time_s: float
    contact_end_time_s: float
    liftoff_angle_rad: float
    liftoff_q: np.ndarray
    liftoff_v: np.ndarray
    max_spring_deflection_rad: float
    max_friction_ratio: float
    slip_steps: int
    energy_touchdown_j: float
    energy_liftoff_j: float


def run_stance(
    plant: Plant, *, touchdown_time_s: float | None = None, max_time_s: float = 2.0, spring_threshold_rad: float = 0.01
) -> StanceResult:
    """Step ``plant`` (from its current flight state) through the next stance until the spring is back at rest.

    Args:
        plant: a plant in flight before touchdown.
        touchdown_time_s: the known touchdown time (e.g. from ``touchdown_state(time_before_s=...)``); default:
            detected.
        max_time_s: give up after this much simulated time [s].
        spring_threshold_rad: the spring counts as compressed once |angle| exceeds this [rad].
    Raises:
        SimulationError: no touchdown or no lift-off within max_time_s.
    """
    robot = plant.robot
    isp = robot.q_index(SPRING_JOINTS[0])
    isr = robot.q_index(SPRING_JOINTS[1])
    dt = plant.dt
    mu = plant.config.friction_coefficient
    t_end = plant.t + max_time_s
    td = touchdown_time_s
    compressed = False
    max_def = 0.0
    max_ratio = 0.0
    slips = 0
    contact_end = math.nan
    e_td = math.nan
    while plant.t < t_end:
        q_prev = plant.q.copy()
        v_prev = plant.v.copy()
        t_prev = plant.t
        plant.step()
        lam = plant.contact_impulses[:2]
        pushing = bool(lam[0, 0] > 0.0 or lam[1, 0] > 0.0)
        if pushing:
            if td is None:  # the gap and the rows are those at the start of this step
                gap_prev = float(min(plant.gaps[0], plant.gaps[1]))
                vn = float(plant._rows[0][0] @ v_prev)
                frac = min(max(gap_prev / -vn, 0.0), 1.0) if vn < 0 else 0.0
                td = t_prev + frac * dt
            if math.isnan(e_td):
                e_td = plant.energy_j()
            contact_end = plant.t
            for k in range(2):
                if lam[k, 0] > 0.0:
                    r = abs(float(lam[k, 1])) / float(lam[k, 0])
                    max_ratio = max(max_ratio, r)
                    if mu > 0 and r >= mu * (1.0 - 1e-9):
                        slips += 1
        s = float(plant.q[isp])
        max_def = max(max_def, abs(s), abs(float(plant.q[isr])))
        if abs(s) > spring_threshold_rad:
            compressed = True
        s_prev = float(q_prev[isp])
        if compressed and td is not None and s_prev != 0.0 and s_prev * s <= 0.0:
            f = s_prev / (s_prev - s)
            q_lo = q_prev + f * (plant.q - q_prev)
            v_lo = v_prev + f * (plant.v - v_prev)
            t_lo = t_prev + f * dt
            m, d = plant.model, plant.data
            pin.forwardKinematics(m, d, q_lo)
            c = pin.updateFramePlacement(m, d, robot.frame_id("arc_centre_left")).translation
            hip = pin.updateFramePlacement(m, d, robot.frame_id("rod_left")).translation
            angle = math.atan2(float(hip[2] - c[2]), float(hip[0] - c[0]))
            return StanceResult(
                td,
                t_lo,
                t_lo - td,
                contact_end,
                angle,
                q_lo,
                v_lo,
                max_def,
                max_ratio,
                slips,
                e_td,
                plant.energy_j(q_lo, v_lo),
            )
    what = "touchdown" if td is None else "lift-off (spring back at rest)"
    raise SimulationError(f"no {what} within {max_time_s} s of simulated time (t = {plant.t:.4f} s)")


__all__ = ["StanceResult", "run_stance"]
