"""The safe stop: stop hopping and sit on the legs and the tail, as a kangaroo rests: a posture that needs no balance.

Started by a lost estimate (``lost_for_s``), a lost IMU (``imu_missing_for_s``) or a request
(:meth:`kangaroo_pin.control.controller.Controller.request_stop`, ``ExperimentConfig.stop_at_s``).

Why sitting and not standing: standing on the rolling arcs is an inverted pendulum on a wheel segment whose
contact lies within a few millimetres of the arc's tip (the whole robot's COM is within ~1 cm of the hip, so the
contact below it is near the tip end of the arc): it needs a balance controller, and a balance controller needs the
very pitch estimate that is lost when the stop is called. Sitting back on the arcs and the tail tip is a two-point
support with the COM between the points, statically stable with the joints held on their encoders alone (checked
in the plant: it comes to rest from a drop and from a push). Measured and documented in docs/control.md.

The manoeuvre, on the controller's clock and its phase detector (:class:`SafeStop`):

1. ``requested``: a stance in progress is finished by the gait (its references and corrections run on);
   ``slowing``: a requested stop (not one the estimator's or the IMU's loss started) whose flight is faster than
   ``brake_forward_speed_max_m_per_s`` first lets the gait slow down, its speed set-point lowered to
   ``slow_to_speed_m_per_s``, for up to ``max_slowing_strides`` strides: the braking stance takes about 1 m/s of
   forward speed out, and from faster flights (a 2 m/s gait, an operator's speed-up) it leaves the body pitching
   nose-down over its legs (docs/control.md, "The safe stop from a fast gait");
2. ``flight``: the next flight (this one, if the stop comes with at least ``min_flight_left_s`` of it left: the
   leg's swing is re-planned from where it is) is still the gait's (its tail law and pitch corrections), but it
   lands at the braking landing angle ``brake_beta_rad`` (the leg further forward than the gait's landings, so
   that the stance takes the forward speed out);
3. ``sitting``: from that touchdown the stop drives the joints: the hips ramp (``sit_ramp_s``) from where they
   were to ``sit_hip_rad``, but never put the legs' world angle (hip angle plus body pitch) behind
   ``sit_leg_max_rad`` (forward of the vertical: the arcs' contact stays ahead of the COM however far the body
   pitched nose-down in the braking stance, so the robot rocks back instead of tipping over the arcs); the tail
   damps the body's pitch rate and goes down to its lower stop (``tail_ramp_s`` of ramp, run only while the body
   is nose-up of ``tail_down_below_pitch_rad``: a tail swung down turns the body nose-down, which is the wrong way
   while it still pitches forward, and right once it sits back, to catch it);
4. ``stopped``: once the joints (encoders) and the body (the gyro's pitch rate, integrated) have moved by less than
   ``still_rate_rad_per_s`` x ``still_time_s`` over ``still_time_s``. The runner ends the run there, as "stopped
   safely: <reason>", not a fall.

The pitch the legs' world angle needs is the estimate's while it is not lost, and from there on the estimate's last
such pitch carried on by its (gyro) pitch rate: over the second or two of a stop the gyro's integral drifts by a
fraction of a degree, while a lost filter's pitch may be anything. The phase detector falls back on timing and the
specific force's magnitude without a usable estimate.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from kangaroo_pin.control.servo import ServoGains
from kangaroo_pin.errors import ParameterError, check_range

__all__ = [
    "SafeStopConfig",
    "SafeStop",
    "STOP_IDLE",
    "STOP_REQUESTED",
    "STOP_SLOWING",
    "STOP_FLIGHT",
    "STOP_SITTING",
    "STOP_STOPPED",
]

STOP_IDLE = "idle"
STOP_REQUESTED = "requested"
STOP_SLOWING = "slowing"
STOP_FLIGHT = "flight"
STOP_SITTING = "sitting"
STOP_STOPPED = "stopped"
IMU_LOST = "IMU lost"  # the reason of a stop the IMU's loss started
ESTIMATOR_LOST = "estimator lost"  # the reason of a stop the estimate's loss started


@dataclass(frozen=True)
class SafeStopConfig:
    """The safe stop (module docstring). Angles in the body frame [rad], times [s].

    Attributes:
        on_lost: stop when the estimator's health has been ``lost`` for ``lost_for_s``.
        lost_for_s: how long a lost estimate must last before the stop is requested [s] (the IR pair's
            re-initialisation usually brings it back within 0.1 s).
        imu_missing_for_s: stop when the IMU has been missing (absent, refused or frozen) this long [s]; inf: never
            (the gait runs on through a short loss, docs/control.md has the measured trade-off).
        brake_beta_rad: landing angle of the braking touchdown [rad] (smaller than the gait's: the leg further
            forward): a braking flight from a lift-off plays the database's entry at the predicted speed and velocity
            angle with this landing angle; one re-planned in flight swings the leg to its hip angle (body frame).
        sit_hip_rad: hip angle of the sitting posture [rad].
        sit_leg_max_rad: the legs' world-frame angle (hip angle + body pitch) is kept at or below this while
            sitting [rad]; negative: the legs' tips forward of the hips, the arcs' contact ahead of the COM.
        tail_sit_rad: tail reference while stopping [rad]: below the lower stop (0), so the drive holds the tail on
            its stop and the ground's push on the tail tip is taken by the drive.
        sit_hip_gains, tail_gains: the servos' PD gains while sitting.
        sit_hip_gains_imu_lost: the hips' gains while sitting in a stop the IMU's loss started (``imu_missing_for_s``):
            softer damping; the stiffer ``sit_hip_gains`` damp the sitting posture's rocking, which tips a few
            requested stops over, but lose stops without the gyro (docs/control.md, "The safe stop").
        brake_forward_speed_max_m_per_s: a requested stop brakes in a flight whose forward speed (the controller's
            estimate at the lift-off, the COM's) is at most this [m/s]; from a faster one it first slows (``slowing``).
            inf: brake at once from any speed.
        slow_to_speed_m_per_s: the gait's touchdown speed set-point while a stop slows, if the set-point is above it
            [m/s] (the braking stance's design speed: the paper's 1.5 m/s).
        max_slowing_strides: a stop slows for at most this many strides, then brakes whatever the speed.
        min_flight_left_s: a stop requested in flight brakes in this flight's landing if this much of the flight
            is left [s] (the leg's swing to the braking angle needs it), else in the next flight's.
        brake_swing_s: that re-planned swing's duration (at most; it ends half ``min_flight_left_s`` before the
            expected touchdown, and lasts at least that half) [s].
        sit_ramp_s, tail_ramp_s: the hips' and the tail's ramps to the sitting posture [s].
        tail_pitch_rate_gain_nms_per_rad: tail torque per rad/s of the body's pitch rate while sitting [N m s/rad]:
            a nose-down rate swings the tail up, whose reaction turns the body back (a damper on the pitch; the
            tail's position servo brings it back to the stop).
        tail_down_below_pitch_rad: the tail's ramp down runs only while the pitch is below this [rad].
        still_rate_rad_per_s, still_time_s: the robot is at rest when over ``still_time_s`` [s] no joint and not the
            body turned by more than ``still_rate_rad_per_s`` [rad/s] x ``still_time_s``.
    """

    on_lost: bool = True
    lost_for_s: float = 0.2
    imu_missing_for_s: float = 0.1
    brake_beta_rad: float = math.radians(40.0)
    sit_hip_rad: float = math.radians(12.0)
    sit_leg_max_rad: float = math.radians(-8.0)
    tail_sit_rad: float = math.radians(-6.0)
    sit_hip_gains: ServoGains = ServoGains(20.0, 2.5)
    sit_hip_gains_imu_lost: ServoGains = ServoGains(20.0, 1.0)
    tail_gains: ServoGains = ServoGains(40.0, 1.2)
    still_rate_rad_per_s: float = 0.05
    still_time_s: float = 0.3
    sit_ramp_s: float = 0.8
    brake_forward_speed_max_m_per_s: float = 1.15
    slow_to_speed_m_per_s: float = 1.5
    max_slowing_strides: int = 6
    min_flight_left_s: float = 0.04
    brake_swing_s: float = 0.12
    tail_ramp_s: float = 0.25
    tail_pitch_rate_gain_nms_per_rad: float = 1.5
    tail_down_below_pitch_rad: float = 0.0

    def __post_init__(self) -> None:
        check_range("safe_stop.lost_for_s", self.lost_for_s, 0.0, 10.0, "s")
        if not self.imu_missing_for_s >= 0.0:  # inf (never) is valid; NaN and negatives are not
            raise ParameterError(
                f"safe_stop.imu_missing_for_s = {self.imu_missing_for_s!r} s: must be >= 0 s (inf: never stop for it)"
            )
        check_range("safe_stop.brake_beta_rad", self.brake_beta_rad, 0.0, 0.5 * math.pi, "rad", low_open=True)
        check_range("safe_stop.sit_hip_rad", self.sit_hip_rad, -0.5 * math.pi, 0.5 * math.pi, "rad")
        check_range("safe_stop.sit_leg_max_rad", self.sit_leg_max_rad, -0.5 * math.pi, 0.5 * math.pi, "rad")
        check_range("safe_stop.tail_sit_rad", self.tail_sit_rad, -0.5, 0.5, "rad")
        for name in ("sit_hip_gains", "sit_hip_gains_imu_lost", "tail_gains"):
            if not isinstance(getattr(self, name), ServoGains):
                raise ParameterError(f"safe_stop.{name} = {getattr(self, name)!r}: must be a ServoGains")
        check_range("safe_stop.still_rate_rad_per_s", self.still_rate_rad_per_s, 0.0, 10.0, "rad/s", low_open=True)
        check_range("safe_stop.still_time_s", self.still_time_s, 0.0, 10.0, "s", low_open=True)
        check_range("safe_stop.sit_ramp_s", self.sit_ramp_s, 0.0, 10.0, "s")
        check_range("safe_stop.tail_ramp_s", self.tail_ramp_s, 0.0, 10.0, "s")
        check_range("safe_stop.tail_pitch_rate_gain_nms_per_rad", self.tail_pitch_rate_gain_nms_per_rad, 0.0, 100.0)
        check_range("safe_stop.tail_down_below_pitch_rad", self.tail_down_below_pitch_rad, -0.5, 0.5, "rad")
        if not self.brake_forward_speed_max_m_per_s > 0.0:  # inf (never slow) is valid; NaN and <= 0 are not
            raise ParameterError(
                f"safe_stop.brake_forward_speed_max_m_per_s = {self.brake_forward_speed_max_m_per_s!r} m/s: must be "
                "> 0 m/s (inf: brake at once from any speed)"
            )
        check_range("safe_stop.slow_to_speed_m_per_s", self.slow_to_speed_m_per_s, 0.0, 10.0, "m/s", low_open=True)
        if isinstance(self.max_slowing_strides, bool) or not isinstance(self.max_slowing_strides, int):
            raise ParameterError(
                f"safe_stop.max_slowing_strides = {self.max_slowing_strides!r}: must be an integer (0: never slow)"
            )
        check_range("safe_stop.max_slowing_strides", self.max_slowing_strides, 0, 100)
        check_range("safe_stop.min_flight_left_s", self.min_flight_left_s, 0.0, 10.0, "s")
        check_range("safe_stop.brake_swing_s", self.brake_swing_s, 0.0, 10.0, "s", low_open=True)


class SafeStop:
    """The stop's stage machine (module docstring); the controller asks it each tick.

    Attributes:
        stage: ``idle``, ``requested``, ``slowing``, ``flight``, ``sitting`` or ``stopped``.
        reason: why the stop was requested ("estimator lost", "IMU lost", "requested", ...), or None.
        slowing_strides: the strides the stop has let the gait slow for.
        requested_s, stopped_s: when it was requested and when the robot came to rest [s], or None.
    """

    def __init__(self, config: SafeStopConfig) -> None:
        self.config = config
        self.reset()

    def reset(self) -> None:
        """Start of a run: idle."""
        self.stage = STOP_IDLE
        self.reason: str | None = None
        self.requested_s: float | None = None
        self.stopped_s: float | None = None
        self.slowing_strides = 0
        self._lost_since_s: float | None = None
        self._imu_missing_since_s: float | None = None
        self._window_start_s: float | None = None  # the stillness window: its start [s], the last tick [s],
        self._window_t_s: float | None = None  # the joint angles at its start [rad] and the gyro's pitch since [rad]
        self._window_angles: list[float] | None = None
        self._window_pitch_rad = 0.0
        self._sit_t0 = 0.0
        self._sit_from = (0.0, 0.0)  # (hip, tail) angles at the sitting touchdown [rad]
        self._tail_ramp_s = 0.0  # time the tail's ramp has run [s]
        self._ref_t_s: float | None = None
        self.pitch_rad = 0.0  # the pitch the stop uses (module docstring) [rad]
        self._pitch_t_s: float | None = None

    @property
    def active(self) -> bool:
        """A stop has been requested (the robot will not hop again this run)."""
        return self.stage != STOP_IDLE

    @property
    def in_control(self) -> bool:
        """The stop, not the gait, sets the joints' references this tick."""
        return self.stage in (STOP_SITTING, STOP_STOPPED)

    def request(self, t_s: float, reason: str) -> None:
        """Request the stop at ``t_s`` [s] (idempotent: the first request's reason is kept)."""
        if self.active:
            return
        self.reason, self.requested_s = reason, t_s
        self.stage = STOP_REQUESTED

    def watch_health(self, t_s: float, lost: bool, imu_missing: bool) -> None:
        """Request the stop once the estimate has been lost for ``lost_for_s`` (if ``on_lost``) or the IMU missing
        for ``imu_missing_for_s``."""
        c = self.config
        self._lost_since_s = (self._lost_since_s if self._lost_since_s is not None else t_s) if lost else None
        self._imu_missing_since_s = (
            (self._imu_missing_since_s if self._imu_missing_since_s is not None else t_s) if imu_missing else None
        )
        if c.on_lost and self._lost_since_s is not None and t_s - self._lost_since_s >= c.lost_for_s:
            self.request(t_s, ESTIMATOR_LOST)
        elif self._imu_missing_since_s is not None and t_s - self._imu_missing_since_s >= c.imu_missing_for_s:
            self.request(t_s, IMU_LOST)

    @property
    def by_health(self) -> bool:
        """The stop was started by the estimator's or the IMU's loss (it brakes at once: the gait cannot slow
        without the estimate)."""
        return self.reason in (ESTIMATOR_LOST, IMU_LOST)

    def must_slow(self, forward_speed_m_per_s: float | None) -> bool:
        """Whether a stop in ``requested`` or ``slowing`` should let the gait slow for another stride before it
        brakes, at a flight's forward speed [m/s] (None: unknown, brake)."""
        c = self.config
        return (
            self.stage in (STOP_REQUESTED, STOP_SLOWING)
            and not self.by_health
            and forward_speed_m_per_s is not None
            and forward_speed_m_per_s > c.brake_forward_speed_max_m_per_s
            and self.slowing_strides < c.max_slowing_strides
        )

    def on_liftoff(self, forward_speed_m_per_s: float | None = None) -> bool:
        """A lift-off into a flight of forward speed ``forward_speed_m_per_s`` [m/s] (None: unknown): a requested
        stop's braking flight starts (or starts again, after a lift-off found false), unless the stop must slow
        first (:meth:`must_slow`: the stage is then ``slowing``); returns whether this flight is the braking one
        (it then lands at ``brake_beta_rad``)."""
        if self.stage not in (STOP_REQUESTED, STOP_SLOWING, STOP_FLIGHT):
            return False
        if self.must_slow(forward_speed_m_per_s):
            self.stage = STOP_SLOWING
            self.slowing_strides += 1
            return False
        self.stage = STOP_FLIGHT
        return True

    def track_pitch(self, t_s: float, pitch_rad: float, pitch_rate_rad_per_s: float, trusted: bool) -> None:
        """The pitch the stop uses at ``t_s`` [s]: the estimate's ``pitch_rad`` while ``trusted``, else the last
        one carried on by ``pitch_rate_rad_per_s`` [rad/s]."""
        if trusted and math.isfinite(pitch_rad):
            self.pitch_rad = pitch_rad
        elif self._pitch_t_s is not None and math.isfinite(pitch_rate_rad_per_s):
            self.pitch_rad += pitch_rate_rad_per_s * (t_s - self._pitch_t_s)
        self._pitch_t_s = t_s

    def on_touchdown(self, t_s: float, hip_rad: float, tail_rad: float) -> None:
        """A touchdown at ``t_s`` [s] in the stop's flight, the joints at (``hip_rad``, ``tail_rad``) [rad]: sit."""
        if self.stage == STOP_FLIGHT:
            self.stage = STOP_SITTING
            self._sit_t0, self._sit_from = t_s, (hip_rad, tail_rad)

    def references(self, t_s: float) -> tuple[float, ServoGains, float, ServoGains]:
        """(hip angle [rad], hip gains, tail angle [rad], tail gains) at ``t_s`` [s] while sitting (called once a
        tick): the hips and the tail ramped (smoothstep) from where they were at the touchdown to the sitting
        posture, the hip angle at most ``sit_leg_max_rad`` less the pitch (:meth:`track_pitch`), the tail's ramp
        running only while the pitch is below ``tail_down_below_pitch_rad``."""
        c = self.config
        hip0, tail0 = self._sit_from
        hip = min(
            hip0 + _smoothstep(t_s - self._sit_t0, c.sit_ramp_s) * (c.sit_hip_rad - hip0),
            c.sit_leg_max_rad - self.pitch_rad,
        )
        if self._ref_t_s is not None and self.pitch_rad < c.tail_down_below_pitch_rad:
            self._tail_ramp_s += max(t_s - self._ref_t_s, 0.0)
        self._ref_t_s = t_s
        tail = tail0 + _smoothstep(self._tail_ramp_s, c.tail_ramp_s) * (c.tail_sit_rad - tail0)
        hip_gains = c.sit_hip_gains_imu_lost if self.reason == IMU_LOST else c.sit_hip_gains
        return hip, hip_gains, tail, c.tail_gains

    def watch_rest(self, t_s: float, joint_angles_rad: Sequence[float], body_rate_rad_per_s: float) -> None:
        """While sitting: the robot is stopped once, over ``still_time_s``, no joint angle (encoders [rad]) and
        not the body's pitch (the gyro's rate [rad/s] integrated) moved by more than ``still_rate_rad_per_s`` x
        ``still_time_s`` (angles over a window, not rates per tick: one encoder count per 2 ms tick is already
        0.05 rad/s)."""
        if self.stage != STOP_SITTING:
            return
        c = self.config
        tol = c.still_rate_rad_per_s * c.still_time_s
        if self._window_start_s is not None and self._window_t_s is not None:
            self._window_pitch_rad += body_rate_rad_per_s * (t_s - self._window_t_s)
        self._window_t_s = t_s
        moved = self._window_angles is None or abs(self._window_pitch_rad) > tol
        if not moved and self._window_angles is not None:
            moved = max(abs(a - b) for a, b in zip(joint_angles_rad, self._window_angles)) > tol
        if moved or self._window_start_s is None:
            self._window_start_s, self._window_angles, self._window_pitch_rad = t_s, list(joint_angles_rad), 0.0
            return
        if t_s - self._window_start_s >= c.still_time_s:
            self.stage, self.stopped_s = STOP_STOPPED, t_s


def _smoothstep(t_s: float, duration_s: float) -> float:
    """0 -> 1 over ``duration_s`` [s] with zero slope at both ends (1 at once for a zero duration)."""
    if duration_s <= 0.0:
        return 1.0
    u = min(max(t_s / duration_s, 0.0), 1.0)
    return u * u * (3.0 - 2.0 * u)
