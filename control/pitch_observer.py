"""A disturbance observer on the pitch QP's model: what the model misses of the body's pitch acceleration.

The QP predicts the pitch acceleration as affine in its torque corrections (:mod:`kangaroo_pin.control.pitch_model`):
pitch_acc = g0 + g_t dtau_t + g_h dtau_h, from the controller's nominal Pinocchio model. In stance the prediction
rests on a rigid rolling contact, the springs' deflection solved from the estimated height, and the nominal masses
and inertias; a robot that is not the model (a heavier or lighter body, its COM off the hip, softer legs, a ground
that yields) gets a steady pitch acceleration the model does not predict. The PD target of the QP then settles with
a steady error instead of at the target (measured: a randomized plant's stance ends 4-7 deg nose-up with the hip
correction far from its bound).

The observer is the standard remedy (a disturbance observer, as in time-delay / active disturbance rejection
control): the residual between the measured pitch acceleration, the difference of the estimated pitch rate over
one tick, and what the raw model predicted for the torques applied over that tick, low-passed,

    d <- d + (dt / T) (r - d),   r = (omega_k - omega_{k-1}) / dt - p_{k-1},

and added to the model's g0 on the next tick, so the QP's PD target is tracked on the robot as met. Within a phase
only: it starts from zero at each touchdown (and lift-off) and waits ``settle_s`` for the impact's ringing to pass;
it holds its value (decaying towards zero) on a tick whose pitch rate is not measured (the IMU missing, a refused
sample). Bounded by ``limit_rad_per_s2``. The gyro's noise (0.044 deg/s/sqrt(Hz), about 0.7 deg/s a reading at
500 Hz) differentiated over 2 ms is ~6 rad/s^2 a tick; the low-pass with T = 20 ms leaves ~0.6 rad/s^2 (its
impulse response's squares sum to 2 g^2 / (2 - g), g = dt / T), against a stance mismatch measured at 0.9 rad/s^2
(median) on the nominal plant and 6-10 rad/s^2 (90th percentile 9-20) on randomized draws. Off by default: on the
randomized plant it did not make the runs last longer (docs/control.md, "The randomized plant against the
controller's gains and a disturbance observer").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from kangaroo_pin.errors import check_range


@dataclass(frozen=True)
class PitchObserverConfig:
    """The pitch disturbance observer (module docstring).

    Attributes:
        stance, flight: run it in that phase (the flight's model is the free-flight momentum balance, exact up to
            the masses and inertias: off by default).
        time_constant_s: the low-pass's time constant T [s].
        settle_s: after a touchdown or lift-off, the observer waits this long before it estimates [s].
        limit_rad_per_s2: |d| bound [rad/s^2].
    """

    stance: bool = False
    flight: bool = False
    time_constant_s: float = 0.02
    settle_s: float = 0.015
    limit_rad_per_s2: float = 200.0

    def __post_init__(self) -> None:
        check_range("observer.time_constant_s", self.time_constant_s, 0.0, 1.0, "s", low_open=True)
        check_range("observer.settle_s", self.settle_s, 0.0, 0.5, "s")
        check_range("observer.limit_rad_per_s2", self.limit_rad_per_s2, 0.0, 1e4, "rad/s^2")


class PitchDisturbanceObserver:
    """The observer's state over a run. Per tick: :meth:`update` with the tick's phase and measured pitch rate
    returns the disturbance to add to g0 [rad/s^2]; :meth:`record` stores what the raw model (without it) predicted
    for the torques then applied."""

    def __init__(self, config: PitchObserverConfig, control_period_s: float) -> None:
        self.config = config
        self.period_s = control_period_s
        self._gain = min(control_period_s / config.time_constant_s, 1.0)
        self.reset()

    def reset(self) -> None:
        """Start of a run: no estimate, no phase."""
        self.disturbance_rad_per_s2 = 0.0
        self._stance: bool | None = None
        self._phase_ticks = 0
        self._last_rate: float | None = None
        self._last_prediction: float | None = None

    def _enabled(self, stance: bool) -> bool:
        return self.config.stance if stance else self.config.flight

    def update(self, stance: bool, pitch_rate_rad_per_s: float | None) -> float:
        """The disturbance [rad/s^2] for this tick's model, from the pitch rate measured now [rad/s] (None: not
        measured this tick) against the last tick's recorded prediction."""
        if stance != self._stance:  # a touchdown or a lift-off: a new phase, a new estimate
            self._stance, self._phase_ticks = stance, 0
            self.disturbance_rad_per_s2 = 0.0
            self._last_rate = self._last_prediction = None
        self._phase_ticks += 1
        if not self._enabled(stance):
            return 0.0
        rate = (
            pitch_rate_rad_per_s if pitch_rate_rad_per_s is not None and math.isfinite(pitch_rate_rad_per_s) else None
        )
        settled = self._phase_ticks * self.period_s > self.config.settle_s
        if rate is None:
            self.disturbance_rad_per_s2 *= 1.0 - self._gain  # nothing measured: decay towards the model
        elif settled and self._last_rate is not None and self._last_prediction is not None:
            residual = (rate - self._last_rate) / self.period_s - self._last_prediction
            d = self.disturbance_rad_per_s2 + self._gain * (residual - self.disturbance_rad_per_s2)
            lim = self.config.limit_rad_per_s2
            self.disturbance_rad_per_s2 = min(max(d, -lim), lim)
        self._last_rate = rate
        self._last_prediction = None
        return self.disturbance_rad_per_s2 if settled else 0.0

    def record(self, raw_prediction_rad_per_s2: float) -> None:
        """What the raw model predicted this tick for the torques applied [rad/s^2] (NaN: nothing to compare)."""
        self._last_prediction = raw_prediction_rad_per_s2 if math.isfinite(raw_prediction_rad_per_s2) else None
