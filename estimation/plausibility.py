"""Plausibility of raw readings, from the sensors' datasheets: full scale, saturation, and frozen readings.

A reading the sensor cannot produce is not a noisy measurement but a corrupted one (a bit flip on the bus, a
garbled packet): it is refused and never integrated. The ADIS16xxx parts clip their output at the datasheet range,
so a value more than ``full_scale_margin`` beyond it is impossible; a value within ``saturation_fraction`` of it is
a real but clipped reading (handled as saturated: bounded, its noise inflated).

A sensor that freezes (a stalled driver, a hung SPI transfer) repeats its last output exactly. A working sensor
repeats a quantised reading only by chance: two consecutive readings of an axis with white noise ``sigma`` and step
``lsb`` agree with probability about ``lsb / (2 sqrt(pi) sigma)`` (the density of the difference of two N(0, sigma^2)
draws at zero, times one step), and a stationary signal is the worst case (motion makes repeats rarer). The
detector adds up the log-probabilities of the exact repeats in a row, over the axes that are not saturated (a
clipped axis repeats legitimately), and declares the sensor frozen when the chance that a working sensor did this
falls below ``false_alarm_probability``. With the shipped IMU (gyro 0.8 deg/s noise in 0.05 deg/s steps, accel
4.9 mg in 1 mg steps) two repeated 6-axis readings already have a chance of ~1e-18; with the IR sensors (10 mV
noise in 1.2 mV ADC steps) seven repeated codes have ~6e-11.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

__all__ = ["repeat_probability", "FrozenDetector", "full_scale_limit"]


def repeat_probability(sigma: float, lsb: float) -> float:
    """Chance that two consecutive readings of a stationary axis with white noise ``sigma`` quantised to ``lsb`` are
    equal (same units for both; 1 for a noise-free or unquantised-to-zero axis)."""
    if sigma <= 0.0:
        return 1.0
    return min(1.0, lsb / (2.0 * math.sqrt(math.pi) * sigma))


def full_scale_limit(range_: float, margin: float) -> float:
    """Largest magnitude a sensor that clips at its datasheet range ``range_`` can plausibly output:
    ``range_ (1 + margin)`` (same unit)."""
    return range_ * (1.0 + margin)


class FrozenDetector:
    """Counts the evidence that a sensor repeats its output exactly (see the module docstring).

    Args:
        repeat_probabilities: per axis, the chance a working sensor repeats it (:func:`repeat_probability`).
        false_alarm_probability: declare frozen when the repeats seen so far are less likely than this.
    """

    def __init__(self, repeat_probabilities: Sequence[float], false_alarm_probability: float) -> None:
        self._log_p = [math.log(p) if p > 0.0 else -math.inf for p in repeat_probabilities]
        self._threshold = math.log(false_alarm_probability)
        self._last: tuple[float, ...] | None = None
        self._evidence = 0.0
        self.repeats = 0

    @property
    def frozen(self) -> bool:
        """The current run of repeats is too unlikely for a working sensor."""
        return self._evidence <= self._threshold

    def observe(self, values: Sequence[float], saturated: Sequence[bool] | None = None) -> bool:
        """Take one reading (values per axis; ``saturated`` marks clipped axes, which are no evidence); returns
        :attr:`frozen` after it."""
        vals = tuple(values)
        if self._last is not None and vals == self._last:
            self.repeats += 1
            sat = saturated if saturated is not None else (False,) * len(vals)
            self._evidence += sum(lp for lp, s in zip(self._log_p, sat, strict=True) if not s)
        else:
            self.repeats = 0
            self._evidence = 0.0
        self._last = vals
        return self.frozen

    def reset(self) -> None:
        """Forget the last reading (e.g. after a dropout: the next reading starts a new run)."""
        self._last = None
        self._evidence = 0.0
        self.repeats = 0

    def repeats_to_detect(self) -> int:
        """Exact repeats in a row (no axis saturated) after which the sensor is declared frozen."""
        per = sum(self._log_p)
        return 1 if per == -math.inf else int(math.ceil(self._threshold / per)) if per < 0 else 10**9
