"""The coming flight's tail budget, from the centroidal angular momentum the stance would lift off with.

In flight the angular momentum about the COM, k_y, is conserved. With Pinocchio's centroidal map A_G(q) its pitch
row gives k_y = I_p pitch_rate + c_h (hip rates, both legs) + c_t tail_rate (+ the springs' rates, unmeasured and
taken at rest). Taking the coefficients as constant over the flight and integrating over its duration T:

    I_p (pitch_td - pitch_lo) + c_h (hip_td - hip_lo) + c_t (tail_td - tail_lo) = k_y T

so a body that is to land at the pitch target with the legs at their landing angle needs the tail to move by

    d_tail = (k_y T - I_p (target - pitch_lo) - c_h (hip_td - hip_lo)) / c_t            [rad].

Late in a stance, evaluated on the present state as if it lifted off now, ``tail + d_tail`` is where the tail
would end the flight. Beyond the tail's usable band (its stops less a margin) that overflow is pitch the flight
cannot take out, and the stance, where the hips still push against the ground, is the last place to change the
momentum it lifts off with: :func:`liftoff_pitch_target_shift` turns the overflow into a shift of the stance
QP's pitch target that asks for the momentum which removes it.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from kangaroo_pin.control.belief import BeliefModel

#: the angular (y) row of Pinocchio's centroidal momentum [linear x, y, z, angular x, y, z]
_K_Y = 4


class FlightTailBudget(NamedTuple):
    """The tail the coming flight would need if the stance lifted off now.

    Attributes:
        momentum_nms: k_y, the angular momentum about the COM [N m s] (positive: nose-down, about +y).
        pitch_inertia_kg_m2, tail_coefficient_kg_m2: I_p and c_t of A_G's pitch row [kg m^2].
        tail_excursion_rad: d_tail, the tail's change over the flight [rad].
        tail_end_rad: where the tail would end the flight [rad].
    """

    momentum_nms: float
    pitch_inertia_kg_m2: float
    tail_coefficient_kg_m2: float
    tail_excursion_rad: float
    tail_end_rad: float


class FlightTailBudgetModel:
    """Evaluates :class:`FlightTailBudget` on the belief model (its Pinocchio model and data; indices cached).

    Args:
        belief: the controller's belief model (sagittal root).
    """

    def __init__(self, belief: BeliefModel) -> None:
        self.belief = belief
        robot = belief.robot
        self._iq_hips = (robot.q_index("hip_left"), robot.q_index("hip_right"))
        self._iq_tail = robot.q_index("tail")

    def budget(
        self,
        q: np.ndarray,
        v: np.ndarray,
        *,
        pitch_target_rad: float,
        landing_hip_rad: float,
        flight_time_s: float,
    ) -> FlightTailBudget:
        """The tail budget of a flight starting at (q, v) (the belief model's configuration and velocity) and
        lasting ``flight_time_s`` [s], landing at ``pitch_target_rad`` with both hips at ``landing_hip_rad``
        [rad]."""
        b = self.belief
        row = np.asarray(pin.computeCentroidalMap(b.model, b.data, q))[_K_Y]
        k_y = float(row @ v)
        ip = float(row[b.pitch_index])
        i_l, i_r = b.hip_v_indices
        c_h = float(row[i_l] + row[i_r])
        c_t = float(row[b.tail_v_index])
        hip_now = 0.5 * (float(q[self._iq_hips[0]]) + float(q[self._iq_hips[1]]))
        tail_now = float(q[self._iq_tail])
        pitch_now = float(q[b.pitch_index])
        d_tail = (k_y * flight_time_s - ip * (pitch_target_rad - pitch_now) - c_h * (landing_hip_rad - hip_now)) / c_t
        return FlightTailBudget(k_y, ip, c_t, d_tail, tail_now + d_tail)


class SpringRate:
    """The leg springs' deflection rate in stance [rad/s]: the difference of the solved deflection (the one that
    puts the rim on the ground, :meth:`BeliefModel.stance_spring_angle`) over consecutive stance ticks; no
    encoder measures it. At lift-off the springs release at ~11 rad/s (nominal plant): left out, the momentum they
    carry made the flight's predicted tail end 20-29 deg low; with it, 2-8 deg."""

    def __init__(self) -> None:
        self._last: tuple[float, float] | None = None
        self.rate_rad_per_s = 0.0

    def reset(self) -> None:
        """Not in stance (a flight tick): the next stance starts the difference afresh."""
        self._last = None
        self.rate_rad_per_s = 0.0

    def update(self, t_s: float, spring_rad: float) -> float:
        """A stance tick at ``t_s`` [s] with the solved deflection ``spring_rad`` [rad]; returns the rate [rad/s]
        (0 on a stance's first tick)."""
        last = self._last
        if last is not None and t_s > last[0]:
            self.rate_rad_per_s = (spring_rad - last[1]) / (t_s - last[0])
        else:  # a stance's first tick (or its clock restarted: a cancelled lift-off resumes the stance)
            self.rate_rad_per_s = 0.0
        self._last = (t_s, spring_rad)
        return self.rate_rad_per_s


def tail_overflow_rad(tail_end_rad: float, band_rad: tuple[float, float]) -> float:
    """How far ``tail_end_rad`` lies beyond ``band_rad`` (lower, upper) [rad]: positive above, negative below,
    0 inside."""
    lo, hi = band_rad
    return tail_end_rad - min(max(tail_end_rad, lo), hi)


def liftoff_pitch_target_shift(
    budget: FlightTailBudget,
    overflow_rad: float,
    flight_time_s: float,
    kp_per_s2: float,
    kd_per_s: float,
    gain: float,
) -> float:
    """The stance QP's pitch-target shift [rad] that asks for the lift-off momentum removing ``overflow_rad``.

    The momentum change that takes ``overflow_rad`` off the tail's flight excursion is dk = -c_t overflow / T;
    as a body pitch rate, dk / I_p. The QP tracks pitch_acc* = -kp (pitch - target) - kd pitch_rate, so a rate
    target w* is the pitch-target shift (kd / kp) w*; ``gain`` scales it (the hips' authority fades as the legs
    unload at the stance's end)."""
    if overflow_rad == 0.0 or kp_per_s2 <= 0.0 or flight_time_s <= 0.0 or budget.pitch_inertia_kg_m2 <= 0.0:
        return 0.0
    rate = -budget.tail_coefficient_kg_m2 * overflow_rad / (flight_time_s * budget.pitch_inertia_kg_m2)
    shift = gain * (kd_per_s / kp_per_s2) * rate
    return shift if math.isfinite(shift) else 0.0
