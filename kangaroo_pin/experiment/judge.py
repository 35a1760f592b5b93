"""Judging a run from the truth: strides (truth touchdown to truth touchdown) and the failure rules.

A stride is counted at a touchdown of either leg's arc that follows a touchdown and a flight of at least
:data:`MIN_FLIGHT_FRACTION` of the commanded gait's flight time. A shorter break in the legs' contact is a bounce,
not a stride: the stance goes on through it. On a yielding ground the contact chatters at impact (2-15 ms on and
off: counted as strides, a 15 mm ground's first landing made six) and a failing gait makes hops of 30-40 ms that
leave the leg no swing. A run fails when
the body pitches beyond 45 deg, a contact candidate other than the legs' arcs (body corners, tail tip) touches
the ground, the robot moves backwards faster than 0.2 m/s, or no touchdown comes for three stride periods plus
0.5 s. While the controller's safe stop sits the robot down, the tail tip is a support (the robot sits on the
arcs and the tail, :mod:`kangaroo_pin.control.safe_stop`), and the stall and backwards rules are off (rocking back
onto the tail moves the body backwards); the body still may not touch and the pitch limit holds.

On the 3-D plant (``free_flyer=True``) the body's eight corners are among the candidates that may not touch, a roll
beyond 30 deg also fails the run, a stride's speed is its horizontal distance (in x and y) over its time, and the
judge keeps the roll and the heading (yaw, unwrapped) of every tick and the touchdowns' positions in the plane.
"""

from __future__ import annotations

import math
from array import array
from dataclasses import dataclass

import numpy as np

from kangaroo_pin.experiment.plant3d import roll_pitch_yaw
from kangaroo_pin.sim.truth import TruthState

__all__ = [
    "StrideRow",
    "Judge",
    "PITCH_LIMIT_RAD",
    "ROLL_LIMIT_RAD",
    "LEG_CONTACTS",
    "SITTING_CONTACTS",
    "BACKWARDS_LIMIT_M_PER_S",
    "MIN_FLIGHT_FRACTION",
]

PITCH_LIMIT_RAD: float = math.radians(45.0)
"""A body pitch beyond this fails the run [rad]."""
ROLL_LIMIT_RAD: float = math.radians(30.0)
"""A body roll beyond this fails a run on the 3-D plant [rad] (a lower corner of the body is then ~0.05 m lower
than level, and nothing on the robot can bring it back in flight)."""
LEG_CONTACTS: tuple[str, str] = ("arc_left", "arc_right")
"""The contact candidates a hopping robot stands on; any other candidate touching the ground fails the run."""
SITTING_CONTACTS: tuple[str, ...] = (*LEG_CONTACTS, "tail_tip")
"""The contact candidates a robot sitting down in a safe stop rests on."""
BACKWARDS_LIMIT_M_PER_S: float = -0.2
"""A forward velocity below this fails the run [m/s]."""
MIN_FLIGHT_FRACTION: float = 0.25
"""The shortest flight of a stride, as a share of the commanded gait's flight time: 0.05 s at the nominal gait, whose
flights measure 0.19-0.21 s; a quarter of the flight leaves the leg a quarter of its swing."""


@dataclass
class StrideRow:
    """One completed stride, measured from the truth (SI units, pitch in degrees for tables)."""

    index: int
    touchdown_s: float
    stance_time_s: float
    flight_time_s: float
    pitch_at_touchdown_deg: float
    apex_height_m: float
    forward_speed_m_per_s: float


class Judge:
    """Counts strides and applies the failure rules, one truth state per tick.

    Args:
        contact_names: the backend's contact candidates (``TruthBackend.contact_names``).
        stride_period_s: the commanded gait's stride period [s] (for the stall rule).
        flight_time_s: the commanded gait's flight time [s]; a stride's flight lasts at least
            :data:`MIN_FLIGHT_FRACTION` of it (``min_flight_s``).
        free_flyer: the backend simulates the 3-D plant (q holds a position and a unit quaternion).

    Attributes:
        strides: strides completed so far; ``rows`` their figures.
        bounces: breaks in the legs' contact too short to be a stride's flight (``min_flight_s``; the stance goes
            on through them).
        times_s, pitches_rad, estimate_errors_rad: per tick, the time, the true pitch and the estimate's error
            (estimate - truth), as packed doubles (8 bytes a tick each, for the result's traces and figures).
        in_stance: a leg touched the ground in the last physics step of the last tick.
        rolls_rad, headings_rad: on the 3-D plant, per tick, the true roll and heading (yaw, unwrapped) [rad].
        path_xy_m: on the 3-D plant, the base's (x, y) at the start and at each truth touchdown [m].
    """

    def __init__(
        self,
        contact_names: tuple[str, ...],
        stride_period_s: float,
        flight_time_s: float,
        *,
        free_flyer: bool = False,
    ) -> None:
        self._legs = tuple(contact_names.index(n) for n in LEG_CONTACTS)
        self._others = np.array([i for i, n in enumerate(contact_names) if n not in LEG_CONTACTS], dtype=np.intp)
        self._not_sitting = np.array(
            [i for i, n in enumerate(contact_names) if n not in SITTING_CONTACTS], dtype=np.intp
        )
        self._names = contact_names
        self._stall_s = 3.0 * stride_period_s + 0.5
        self.min_flight_s = MIN_FLIGHT_FRACTION * flight_time_s
        self.strides = 0
        self.bounces = 0
        self.rows: list[StrideRow] = []
        self.times_s: array[float] = array("d")
        self.pitches_rad: array[float] = array("d")
        self.estimate_errors_rad: array[float] = array("d")
        self.in_stance = False
        self._last_td: float | None = None
        self._last_lo: float | None = None
        self._apex = 0.0
        self._stride_x0 = 0.0
        self.free_flyer = free_flyer
        self.rolls_rad: array[float] = array("d")
        self.headings_rad: array[float] = array("d")
        self.path_xy_m: list[tuple[float, float]] = []
        self._roll = 0.0
        self._stride_y0 = 0.0

    def _observe_3d(self, state: TruthState) -> None:
        """The roll and unwrapped heading of this tick (3-D plant), and the start of the path."""
        q = state.q
        roll, _, yaw = roll_pitch_yaw(q[3:7])
        if self.headings_rad:
            last = self.headings_rad[-1]
            yaw = last + math.remainder(yaw - last, 2.0 * math.pi)
        else:
            self.path_xy_m.append((float(q[0]), float(q[1])))
        self._roll = roll
        self.rolls_rad.append(roll)
        self.headings_rad.append(yaw)

    def observe(self, state: TruthState, pitch_estimate_rad: float) -> tuple[bool, bool]:
        """Take one tick's truth (and the controller's pitch estimate); returns (touchdown, liftoff) this tick."""
        pitch, t = state.pitch_rad, state.t_s
        if self.free_flyer:
            self._observe_3d(state)
        self.times_s.append(t)
        self.pitches_rad.append(pitch)
        self.estimate_errors_rad.append(pitch_estimate_rad - pitch)
        contact = state.contact_active
        legs = bool(contact[self._legs[0]] or contact[self._legs[1]])
        self._apex = max(self._apex, state.z_m)
        touchdown, liftoff = legs and not self.in_stance, not legs and self.in_stance
        if touchdown and self._is_bounce(t):
            self.bounces += 1
        elif touchdown:
            if self._last_td is not None and self._last_lo is not None:
                self.strides += 1
                self.rows.append(
                    StrideRow(
                        self.strides,
                        self._last_td,
                        self._last_lo - self._last_td,
                        t - self._last_lo,
                        math.degrees(pitch),
                        self._apex,
                        self._stride_distance_m(state) / (t - self._last_td),
                    )
                )
            self._last_td, self._stride_x0, self._apex = t, state.x_m, 0.0
            if self.free_flyer:
                self._stride_y0 = float(state.q[1])
                self.path_xy_m.append((state.x_m, self._stride_y0))
        if liftoff:
            self._last_lo = t
        self.in_stance = legs
        return touchdown, liftoff

    def _is_bounce(self, t_s: float) -> bool:
        """A touchdown at ``t_s`` [s] ends a break of the contact too short to be a stride's flight."""
        lo, td = self._last_lo, self._last_td
        return lo is not None and td is not None and lo > td and t_s - lo < self.min_flight_s

    def _stride_distance_m(self, state: TruthState) -> float:
        """The base's travel since the last touchdown [m]: along x (sagittal), in the plane (3-D)."""
        if self.free_flyer:
            return math.hypot(state.x_m - self._stride_x0, float(state.q[1]) - self._stride_y0)
        return state.x_m - self._stride_x0

    def failure(self, state: TruthState, sitting: bool = False) -> str | None:
        """The failure cause at this tick's truth, or None; ``sitting``: the controller's safe stop is sitting the
        robot down (the tail tip may touch; no stall or backwards rule)."""
        pitch = state.pitch_rad
        if abs(pitch) > PITCH_LIMIT_RAD:
            return f"body pitch beyond {math.degrees(PITCH_LIMIT_RAD):.0f} deg ({math.degrees(pitch):.1f} deg)"
        if self.free_flyer and abs(self._roll) > ROLL_LIMIT_RAD:
            return f"body roll beyond {math.degrees(ROLL_LIMIT_RAD):.0f} deg ({math.degrees(self._roll):.1f} deg)"
        others = self._not_sitting if sitting else self._others
        if state.contact_active[others].any():
            hit = [self._names[i] for i in others if state.contact_active[i]]
            return f"{', '.join(hit)} hit the ground"
        if not sitting and state.vx_m_per_s < BACKWARDS_LIMIT_M_PER_S:
            return "the robot moves backwards"
        if not sitting and self._last_td is not None and state.t_s - self._last_td > self._stall_s:
            return "stalled: no touchdown for 3 stride periods"
        return None
