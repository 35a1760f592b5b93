"""Joint trajectories the robot plays back: stance quintics, the leg's flight profile, the tail's stance return.

All angles are joint angles relative to the body, as the motor sees them [rad]; times run from the start of the
phase [s]. Every profile is position- and velocity-continuous at its phase boundaries (tests check it).

Leg over a stride (the paper's Fig. 4):

* stance: a quintic q(t) = a0 + a1 t + ... + a5 t^5 fitted to the R-SLIP rod angle (:func:`fit_quintic`).
* flight (:class:`LegFlightProfile`): decelerate from the lift-off rate to rest (constant deceleration), hold
  briefly "to prevent the leg from colliding with the ground", follow a cosine curve to slightly above the
  touchdown position (further forward: a more negative hip angle), then accelerate down into the touchdown
  position so that it arrives with the stance quintic's initial rate, "reducing the velocity discontinuity".

Tail over a stride (Fig. 6): in flight the quintic b0..b5 from the tail law; in stance
(:class:`TailStanceProfile`) the tail "gradually slows down and then smoothly moves back to the initial position
of the flight phase by following a cosine curve".
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from kangaroo_pin.errors import ParameterError, check_range


@dataclass(frozen=True)
class Quintic:
    """q(t) = sum_k c[k] t^k for t in [0, duration_s] [rad]; evaluation clamps t to the interval."""

    coeffs: tuple[float, float, float, float, float, float]
    duration_s: float

    def __post_init__(self) -> None:
        if len(self.coeffs) != 6 or not all(math.isfinite(c) for c in self.coeffs):
            raise ParameterError(f"a quintic needs 6 finite coefficients, got {self.coeffs!r}")
        check_range("duration_s", self.duration_s, 0.0, 10.0, "s", low_open=True)

    def position(self, t: float) -> float:
        t = min(max(t, 0.0), self.duration_s)
        c = self.coeffs
        return ((((c[5] * t + c[4]) * t + c[3]) * t + c[2]) * t + c[1]) * t + c[0]

    def velocity(self, t: float) -> float:
        t = min(max(t, 0.0), self.duration_s)
        c = self.coeffs
        return (((5 * c[5] * t + 4 * c[4]) * t + 3 * c[3]) * t + 2 * c[2]) * t + c[1]

    def acceleration(self, t: float) -> float:
        t = min(max(t, 0.0), self.duration_s)
        c = self.coeffs
        return ((20 * c[5] * t + 12 * c[4]) * t + 6 * c[3]) * t + 2 * c[2]

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Vectorised (position, velocity, acceleration) at times ``t`` (clamped) [rad, rad/s, rad/s^2]."""
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.duration_s)
        c = np.asarray(self.coeffs)
        pos = np.polyval(c[::-1], t)
        dc = c[1:] * np.arange(1, 6)
        vel = np.polyval(dc[::-1], t)
        ddc = dc[1:] * np.arange(1, 5)
        acc = np.polyval(ddc[::-1], t)
        return pos, vel, acc


def fit_quintic(
    t: np.ndarray, y: np.ndarray, *, start: tuple[float, float] | None = None, end: tuple[float, float] | None = None
) -> tuple[Quintic, float]:
    """Least-squares quintic through samples (t, y) on [0, t[-1]]; returns it and the max |error| [rad].

    ``start = (y(0), y'(0))`` and/or ``end = (y(T), y'(T))`` are met exactly (equality-constrained least squares,
    solved through its KKT system), so consecutive phases can join with continuous position and velocity.
    The fit is done in the normalised time s = t / T (well conditioned) and converted back to powers of t.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.ndim != 1 or t.shape != y.shape or len(t) < 6:
        raise ParameterError(f"fit_quintic needs matching 1-D t and y with >= 6 samples; got {t.shape}, {y.shape}")
    T = float(t[-1])
    if not T > 0 or abs(t[0]) > 1e-12:
        raise ParameterError("fit_quintic needs samples from t = 0 to a positive end time")
    s = t / T
    V = np.vander(s, 6, increasing=True)
    rows, rhs = [], []
    k = np.arange(6)
    if start is not None:
        rows += [np.eye(6)[0], np.eye(6)[1]]
        rhs += [float(start[0]), float(start[1]) * T]
    if end is not None:
        rows += [np.ones(6), k.astype(float)]
        rhs += [float(end[0]), float(end[1]) * T]
    if rows:
        C = np.array(rows)
        n = len(rows)
        kkt = np.block([[2 * V.T @ V, C.T], [C, np.zeros((n, n))]])
        sol = np.linalg.solve(kkt, np.concatenate([2 * V.T @ y, rhs]))
        c_s = sol[:6]
    else:
        c_s, *_ = np.linalg.lstsq(V, y, rcond=None)
    coeffs = tuple(float(c_s[i] / T**i) for i in range(6))
    residual = float(np.max(np.abs(V @ c_s - y)))
    return Quintic(coeffs, T), residual  # type: ignore[arg-type]


@dataclass(frozen=True)
class FlightProfileSettings:
    """Shape of the leg's flight profile, shared by every condition of a database.

    Attributes:
        decel_fraction: share of the flight time spent decelerating the leg to rest after lift-off.
        hold_fraction: share of the flight time the leg is then held still.
        overshoot_rad: how far beyond (forward of) the touchdown angle the cosine curve goes [rad].
        min_cosine_fraction: the cosine swing must keep at least this share of the flight time.
    """

    decel_fraction: float = 0.12
    hold_fraction: float = 0.08
    overshoot_rad: float = math.radians(4.0)
    min_cosine_fraction: float = 0.3

    def __post_init__(self) -> None:
        check_range("decel_fraction", self.decel_fraction, 0.0, 0.5, low_open=True)
        check_range("hold_fraction", self.hold_fraction, 0.0, 0.5)
        check_range("overshoot_rad", self.overshoot_rad, 0.0, 0.5, "rad", low_open=True)
        check_range("min_cosine_fraction", self.min_cosine_fraction, 0.05, 0.9)


@dataclass(frozen=True)
class LegFlightProfile:
    """Hip angle over a flight phase, from lift-off (angle, rate) to touchdown (angle, rate) [rad, rad/s].

    Phases: decelerate (constant deceleration to rest) -> hold -> cosine to ``q_td - overshoot`` -> constant
    acceleration into ``q_td`` arriving at rate ``qd_td``.
    """

    q_lo: float
    qd_lo: float
    q_td: float
    qd_td: float
    flight_time_s: float
    settings: FlightProfileSettings = FlightProfileSettings()

    def __post_init__(self) -> None:
        check_range("flight_time_s", self.flight_time_s, 0.0, 10.0, "s", low_open=True)
        if self.qd_td <= 0.0:
            raise ParameterError(
                f"qd_td = {self.qd_td} rad/s: the leg must arrive swinging backwards (> 0) so the "
                "final acceleration phase can end on the stance quintic's rate"
            )
        if self.cosine_time_s < self.settings.min_cosine_fraction * self.flight_time_s:
            raise ParameterError(
                f"flight time {self.flight_time_s:.4f} s is too short for this profile: the cosine swing would "
                f"last {self.cosine_time_s:.4f} s (< {self.settings.min_cosine_fraction:.0%} of the flight)"
            )

    @property
    def decel_time_s(self) -> float:
        return self.settings.decel_fraction * self.flight_time_s

    @property
    def hold_time_s(self) -> float:
        return self.settings.hold_fraction * self.flight_time_s

    @property
    def accel_time_s(self) -> float:
        """Constant-acceleration approach: covers the overshoot from rest to qd_td in 2 overshoot / qd_td [s]."""
        return 2.0 * self.settings.overshoot_rad / self.qd_td

    @property
    def cosine_time_s(self) -> float:
        return self.flight_time_s - self.decel_time_s - self.hold_time_s - self.accel_time_s

    @property
    def q_rest(self) -> float:
        """Angle where the deceleration brings the leg to rest [rad]."""
        return self.q_lo + 0.5 * self.qd_lo * self.decel_time_s

    @property
    def q_up(self) -> float:
        """End of the cosine curve: slightly beyond (forward of) the touchdown angle [rad]."""
        return self.q_td - self.settings.overshoot_rad

    @property
    def boundaries_s(self) -> tuple[float, float, float, float]:
        """Ends of the decelerate, hold, cosine and accelerate phases [s]."""
        t1 = self.decel_time_s
        t2 = t1 + self.hold_time_s
        t3 = t2 + self.cosine_time_s
        return t1, t2, t3, self.flight_time_s

    def state(self, t: float) -> tuple[float, float, float]:
        """(angle, rate, acceleration) at time t after lift-off [rad, rad/s, rad/s^2] (clamped to the flight)."""
        t = min(max(t, 0.0), self.flight_time_s)
        t1, t2, t3, t4 = self.boundaries_s
        if t < t1:
            dec = self.qd_lo / t1
            return self.q_lo + self.qd_lo * t - 0.5 * dec * t * t, self.qd_lo - dec * t, -dec
        if t < t2:
            return self.q_rest, 0.0, 0.0
        if t < t3:
            T = t3 - t2
            s = (t - t2) / T
            dq = self.q_up - self.q_rest
            return (
                self.q_rest + 0.5 * dq * (1.0 - math.cos(math.pi * s)),
                0.5 * dq * math.pi / T * math.sin(math.pi * s),
                0.5 * dq * (math.pi / T) ** 2 * math.cos(math.pi * s),
            )
        acc = self.qd_td / (t4 - t3)
        tau = t - t3
        return self.q_up + 0.5 * acc * tau * tau, acc * tau, acc

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        out = np.array([self.state(float(ti)) for ti in np.asarray(t, dtype=float)])
        return out[:, 0], out[:, 1], out[:, 2]


@dataclass(frozen=True)
class TailStanceProfile:
    """Tail angle over a stance phase: slow from the touchdown (angle, rate) to rest, then a cosine back to the
    flight-start angle, arriving at rest [rad, rad/s].

    The slowing phase lasts ``slow_fraction`` of the stance (constant deceleration).
    """

    q_td: float
    qd_td: float
    q_flight_start: float
    stance_time_s: float
    slow_fraction: float = 0.25

    def __post_init__(self) -> None:
        check_range("stance_time_s", self.stance_time_s, 0.0, 10.0, "s", low_open=True)
        check_range("slow_fraction", self.slow_fraction, 0.0, 0.9, low_open=True)

    @property
    def slow_time_s(self) -> float:
        return self.slow_fraction * self.stance_time_s

    @property
    def q_rest(self) -> float:
        return self.q_td + 0.5 * self.qd_td * self.slow_time_s

    def state(self, t: float) -> tuple[float, float, float]:
        t = min(max(t, 0.0), self.stance_time_s)
        t1 = self.slow_time_s
        if t < t1:
            dec = self.qd_td / t1
            return self.q_td + self.qd_td * t - 0.5 * dec * t * t, self.qd_td - dec * t, -dec
        T = self.stance_time_s - t1
        s = (t - t1) / T
        dq = self.q_flight_start - self.q_rest
        return (
            self.q_rest + 0.5 * dq * (1.0 - math.cos(math.pi * s)),
            0.5 * dq * math.pi / T * math.sin(math.pi * s),
            0.5 * dq * (math.pi / T) ** 2 * math.cos(math.pi * s),
        )

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        out = np.array([self.state(float(ti)) for ti in np.asarray(t, dtype=float)])
        return out[:, 0], out[:, 1], out[:, 2]

    @property
    def range_rad(self) -> tuple[float, float]:
        """(min, max) angle the profile visits [rad]."""
        vals = [self.q_td, self.q_rest, self.q_flight_start]
        return min(vals), max(vals)


@dataclass(frozen=True)
class QuinticSwing:
    """A joint's swing from (``q0``, ``qd0``) to ``q1`` at rest over ``duration_s``, then held: the quintic with
    zero start and end accelerations [rad, rad/s, s] (the safe stop's re-planned leg swing)."""

    q0: float
    qd0: float
    q1: float
    duration_s: float

    def __post_init__(self) -> None:
        check_range("duration_s", self.duration_s, 0.0, 10.0, "s", low_open=True)

    def state(self, t: float) -> tuple[float, float, float]:
        """(angle, rate, acceleration) at time ``t`` after the swing's start [rad, rad/s, rad/s^2]."""
        T = self.duration_s
        if t >= T:
            return self.q1, 0.0, 0.0
        s = max(t, 0.0) / T
        # the boundary-value quintic in normalised time s = t / T (v = qd0 T, d = q1 - q0):
        # q(0) = q0, q'(0) = v, q''(0) = 0, q(1) = q1, q'(1) = 0, q''(1) = 0 (checked with sympy in the tests)
        d, v = self.q1 - self.q0, self.qd0 * T
        c3 = 10.0 * d - 6.0 * v
        c4 = -15.0 * d + 8.0 * v
        c5 = 6.0 * d - 3.0 * v
        q = self.q0 + v * s + c3 * s**3 + c4 * s**4 + c5 * s**5
        qd = (v + 3.0 * c3 * s**2 + 4.0 * c4 * s**3 + 5.0 * c5 * s**4) / T
        qdd = (6.0 * c3 * s + 12.0 * c4 * s**2 + 20.0 * c5 * s**3) / (T * T)
        return q, qd, qdd
