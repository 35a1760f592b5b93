"""The 3-D robot's heading: the commanded heading over time (a circle or a figure-eight) and the heading the
controller believes, integrated from the gyro.

**The commanded heading** (:class:`HeadingReference`). A circle is a constant yaw rate ``w``: ``psi_ref(t) = w t``.
A figure-eight is two circles of opposite sense joined where the heading has come back: the rate is ``+w`` until
the heading has turned a full ``2 pi``, then ``-w`` until it is back at the start, and so on (``psi_ref`` is a
triangle wave of amplitude ``2 pi``; the path's two loops meet at the start point). Positive is turning left
(about +z).

**The believed heading** (:class:`HeadingIntegrator`). Nothing on the robot measures the heading (no compass, no
vision), so it is the gyro integrated in world axes. With the Z-Y-X angles of the body (``R = Rz(yaw) Ry(pitch)
Rx(roll)``) the world yaw rate is

    yaw_dot = (omega_y sin(roll) + omega_z cos(roll)) / cos(pitch)

from the body rates ``omega`` (the gyro less its bias). Its error grows with the bias left after the calibration
at rest (``gyro_bias_from_rest``): the gyro's white noise averaged over the stand (``sigma_g / sqrt(n)``) and the
bias's random walk since; docs/estimation.md ("Yaw drift and its bound") has the figures (about 2.5 deg after a
minute for a 1 s stand). The x bias's estimate serves the roll: the same average.
"""

from __future__ import annotations

import math

import numpy as np

from kangaroo_pin.errors import ParameterError

__all__ = ["TURN_PATHS", "HeadingReference", "HeadingIntegrator", "gyro_bias_from_rest"]

TURN_PATHS: tuple[str, ...] = ("circle", "figure-eight")
"""The commanded paths of :class:`HeadingReference`: a constant yaw rate, or two opposite circles joined."""

_FULL_TURN_RAD = 2.0 * math.pi


class HeadingReference:
    """The commanded heading ``psi_ref(t)`` [rad] and yaw rate [rad/s] of a path, from ``t = 0`` (the run's
    start).

    Args:
        turn_rate_rad_per_s: the yaw rate of the path's circles [rad/s] (positive: the first circle to the left;
            0: straight).
        path: ``"circle"`` (the rate held) or ``"figure-eight"`` (the rate reversed after each full turn).
    """

    def __init__(self, turn_rate_rad_per_s: float, path: str = "circle") -> None:
        if path not in TURN_PATHS:
            raise ParameterError(f"turn path {path!r} is not one of {TURN_PATHS}")
        if not math.isfinite(turn_rate_rad_per_s):
            raise ParameterError(f"turn rate must be a finite yaw rate [rad/s]; got {turn_rate_rad_per_s!r}")
        self.turn_rate_rad_per_s = float(turn_rate_rad_per_s)
        self.path = path

    @property
    def loop_time_s(self) -> float:
        """The time of one full turn at the path's rate [s] (infinite running straight)."""
        w = abs(self.turn_rate_rad_per_s)
        return _FULL_TURN_RAD / w if w > 0.0 else math.inf

    def rate_rad_per_s(self, t_s: float) -> float:
        """The commanded yaw rate at ``t_s`` [rad/s]."""
        w = self.turn_rate_rad_per_s
        if self.path == "circle" or w == 0.0:
            return w
        return w if int(max(t_s, 0.0) // self.loop_time_s) % 2 == 0 else -w

    def heading_rad(self, t_s: float) -> float:
        """The commanded heading at ``t_s`` [rad], 0 at the start, unwrapped."""
        w, t = self.turn_rate_rad_per_s, max(t_s, 0.0)
        if self.path == "circle" or w == 0.0:
            return w * t
        loop = self.loop_time_s
        n, within = divmod(t, loop)
        rising = int(n) % 2 == 0
        turned = abs(w) * within if rising else _FULL_TURN_RAD - abs(w) * within
        return math.copysign(turned, w)


def gyro_bias_from_rest(gyro_readings_rad_per_s: np.ndarray) -> np.ndarray:
    """The gyro's bias (3,) [rad/s]: the mean of its readings (n, 3) [rad/s] taken with the robot held still (its
    true rate zero). A reading that is not finite is left out; fewer than two usable readings is an error."""
    g = np.asarray(gyro_readings_rad_per_s, dtype=float)
    if g.ndim != 2 or g.shape[1] != 3:
        raise ParameterError(f"gyro readings at rest must be an (n, 3) array [rad/s]; got shape {g.shape}")
    usable = g[np.all(np.isfinite(g), axis=1)]
    if len(usable) < 2:
        raise ParameterError(
            f"the gyro calibration needs at least 2 finite readings at rest; got {len(usable)} of {len(g)}"
        )
    return usable.mean(axis=0)


class HeadingIntegrator:
    """The believed heading [rad], the world yaw rate of the body rates (the gyro less its bias,
    :func:`gyro_bias_from_rest`) integrated tick by tick."""

    def __init__(self) -> None:
        self.heading_rad = 0.0
        self._t_last: float | None = None
        self._rate_last = 0.0

    def update(self, t_s: float, body_rate_rad_per_s: np.ndarray, roll_rad: float, pitch_rad: float) -> float:
        """The body rates (3,) [rad/s] (the gyro less its bias) at ``t_s`` [s] with the body's roll and pitch
        [rad] (the pitch EKF's); returns the
        heading [rad]. The rate is integrated by the trapezoid between readings; a reading that is not finite, or a
        stamp that does not advance, leaves the heading as it is."""
        w = body_rate_rad_per_s
        cos_pitch = math.cos(pitch_rad)
        if not (np.all(np.isfinite(w)) and math.isfinite(t_s) and math.isfinite(roll_rad)) or cos_pitch < 0.1:
            return self.heading_rad
        rate = (float(w[1]) * math.sin(roll_rad) + float(w[2]) * math.cos(roll_rad)) / cos_pitch
        if self._t_last is not None and t_s > self._t_last:
            self.heading_rad += 0.5 * (rate + self._rate_last) * (t_s - self._t_last)
        if self._t_last is None or t_s > self._t_last:
            self._t_last, self._rate_last = t_s, rate
        return self.heading_rad
