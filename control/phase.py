"""Stance / flight detection from the sensors the robot has.

The accelerometer reads the specific force: ~0 in flight (free fall; only the legs' and tail's swing moves the
IMU off the COM's parabola, < 0.3 g), above 1 g through most of a stance (the ground carries the robot's weight
and decelerates it: 2-4 g at 1.5 m/s), with spikes of several g at touchdown. A threshold with hysteresis and a
two-sample confirmation separates them; each transition is also gated by the time the phase has lasted, as a
fraction of the database's expected stance / flight time, so an impact ringing or a dropout cannot flip the
phase twice.

Without a usable IMU reading (missing, refused or frozen) the phase runs on time: it is kept until it has lasted
as long as the last stance / flight the accelerometer measured (the database's expected duration before any was
measured), then changes at that time (a "timed" event). A 1 s IMU dropout is three strides; the gait is periodic
enough that its measured timing carries the stance and flight playback through it. (The database's stance time
is the template's; the accelerometer's lift-off, when the specific force falls below its threshold, comes later.)

A lift-off can be false: on a compliant ground or after a weak stance the specific force dips below the lift-off
threshold while the rim is still (or within a few milliseconds again) on the ground, and the legs are loaded
again long before the minimum flight time. So inside the minimum flight time a confirmed touchdown-level force
with the estimated IMU within ``touchdown_height_margin_m`` of its touchdown height (the ground right there, not a
shake higher up) cancels the lift-off: the event is a touchdown with ``cancels_liftoff`` set and the stance
resumes from where it was (its start and duration as before the false lift-off). Without a height estimate the
minimum flight time still gates.
"""

from __future__ import annotations

from dataclasses import dataclass

from kangaroo_pin.errors import check_range
from kangaroo_pin.robot.conventions import GRAVITY_M_PER_S2

FLIGHT = "flight"
STANCE = "stance"


@dataclass(frozen=True)
class PhaseDetectorConfig:
    """Thresholds on the specific force [m/s^2], confirmations [samples], minimum phase durations [fraction of the
    expected stance / flight time], and how far above its touchdown height the estimated IMU may be for a
    touchdown to be believed [m] (a fast leg swing in a short flight shakes the body by up to ~0.9 g vertically;
    the ground is then still centimetres away)."""

    touchdown_threshold_m_per_s2: float = 0.8 * GRAVITY_M_PER_S2
    liftoff_threshold_m_per_s2: float = 0.35 * GRAVITY_M_PER_S2
    confirm_samples: int = 2
    min_stance_fraction: float = 0.4
    min_flight_fraction: float = 0.35
    touchdown_height_margin_m: float = 0.025

    def __post_init__(self) -> None:
        check_range("touchdown_threshold_m_per_s2", self.touchdown_threshold_m_per_s2, 0.0, 100.0, low_open=True)
        check_range(
            "liftoff_threshold_m_per_s2",
            self.liftoff_threshold_m_per_s2,
            0.0,
            self.touchdown_threshold_m_per_s2,
            low_open=True,
        )
        check_range("confirm_samples", self.confirm_samples, 1, 20)
        check_range("min_stance_fraction", self.min_stance_fraction, 0.0, 1.0)
        check_range("min_flight_fraction", self.min_flight_fraction, 0.0, 1.0)
        check_range("touchdown_height_margin_m", self.touchdown_height_margin_m, 0.0, 1.0, "m", low_open=True)


@dataclass(frozen=True)
class PhaseEvent:
    kind: str  # "touchdown" or "liftoff"
    t_s: float  # estimated time of the transition (first confirming sample) [s]
    timed: bool = False  # from the expected duration (no IMU reading), not from the accelerometer
    cancels_liftoff: bool = False  # a touchdown inside the minimum flight time: the last lift-off was false


class PhaseDetector:
    """Tracks the phase; :meth:`update` returns a PhaseEvent on the tick a transition is confirmed."""

    def __init__(
        self,
        config: PhaseDetectorConfig,
        expected_stance_s: float,
        expected_flight_s: float,
        initial_phase: str = FLIGHT,
        t0_s: float = 0.0,
    ) -> None:
        self.config = config
        self.expected_stance_s = expected_stance_s
        self.expected_flight_s = expected_flight_s
        self.phase = initial_phase
        self.phase_start_s = t0_s
        self._count = 0
        self._first_t: float | None = None
        self.measured_stance_s: float | None = None
        self.measured_flight_s: float | None = None
        # the stance's (start [s], measured duration before it [s]) at the last lift-off, to resume it if false
        self._stance_before_liftoff: tuple[float, float | None] | None = None

    def update(
        self, t_s: float, specific_force_m_per_s2: float | None, height_above_touchdown_m: float | None = None
    ) -> PhaseEvent | None:
        """One tick at ``t_s`` [s] with the thresholded specific force [m/s^2] (None: no usable IMU reading, the
        phase runs on its expected duration) and the estimated IMU height above its touchdown height [m] (None:
        unknown): the event if a transition is confirmed on this tick, else None."""
        if specific_force_m_per_s2 is None:
            return self._timed(t_s)
        c = self.config
        f = specific_force_m_per_s2
        elapsed = t_s - self.phase_start_s
        early = False
        if self.phase == FLIGHT:
            early = elapsed < c.min_flight_fraction * self.expected_flight_s
            # inside the minimum flight time only with the ground known to be right below (a false lift-off)
            resumable = height_above_touchdown_m is not None and self._stance_before_liftoff is not None
            crossing = f > c.touchdown_threshold_m_per_s2 and (not early or resumable)
            if height_above_touchdown_m is not None and height_above_touchdown_m > c.touchdown_height_margin_m:
                crossing = False  # the ground is still too far below: a shake, not a touchdown
        else:
            crossing = f < c.liftoff_threshold_m_per_s2 and elapsed >= c.min_stance_fraction * self.expected_stance_s
        if not crossing:
            self._count = 0
            self._first_t = None
            return None
        if self._count == 0:
            self._first_t = t_s
        self._count += 1
        if self._count < c.confirm_samples:
            return None
        t_event = self._first_t if self._first_t is not None else t_s
        self._count = 0
        self._first_t = None
        if self.phase == FLIGHT and early and self._stance_before_liftoff is not None:
            return self._cancel_liftoff(t_event, self._stance_before_liftoff)
        if self.phase == FLIGHT:
            self.measured_flight_s = t_event - self.phase_start_s
            self._stance_before_liftoff = None
        else:
            self._stance_before_liftoff = (self.phase_start_s, self.measured_stance_s)
            self.measured_stance_s = t_event - self.phase_start_s
        self.phase = STANCE if self.phase == FLIGHT else FLIGHT
        self.phase_start_s = t_event
        return PhaseEvent("touchdown" if self.phase == STANCE else "liftoff", t_event)

    def _cancel_liftoff(self, t_event: float, stance_before: tuple[float, float | None]) -> PhaseEvent:
        """Back to the stance the last lift-off ended: its start [s] and the stance time measured before it [s]."""
        self.phase_start_s, self.measured_stance_s = stance_before
        self._stance_before_liftoff = None
        self.phase = STANCE
        return PhaseEvent("touchdown", t_event, cancels_liftoff=True)

    def _timed(self, t_s: float) -> PhaseEvent | None:
        """The phase's change at its expected end, on a tick without a reading (None before it)."""
        if self.phase == FLIGHT:
            expected = self.measured_flight_s if self.measured_flight_s is not None else self.expected_flight_s
        else:
            expected = self.measured_stance_s if self.measured_stance_s is not None else self.expected_stance_s
        t_end = self.phase_start_s + expected
        if t_s < t_end:
            return None
        self._stance_before_liftoff = None
        self.phase = STANCE if self.phase == FLIGHT else FLIGHT
        self.phase_start_s = t_end
        self._count = 0
        self._first_t = None
        return PhaseEvent("touchdown" if self.phase == STANCE else "liftoff", t_end, timed=True)
