"""The stance tail return: how far the tail returns towards its flight-start angle in each stance.

In a stance the closed loop returns the tail towards its flight-start angle; the return's reaction turns the body,
and the pitch QP holds the body with the hips, which push along the ground, so the return costs or gives forward
speed (docs/control.md, "The stance tail return"). The flights' tail excursions alternate stride by stride (the
tail touches down high after one flight, low after the next); a return of the whole touchdown offset makes the
returns, and with them the forward speed, alternate too.

:class:`StanceTailReturn` returns a **running mean** of the touchdown offsets (each the tail's angle at a
touchdown minus that stride's flight-start angle [rad]), plus at most ``deviation_limit_rad`` of the touchdown's
own departure from that mean, within ``limit_rad``. With no deviation allowed, every stance returns about the same
amount, the mean the flights need returned, and their stride-to-stride alternation is left in the tail (a period-2
offset of amplitude b moves the mean by g b / (2 - g) only). A steady drift (every flight moving the tail by the
same ``a``) is returned in full: the mean, and the return, settle at ``a``, the tail then touching down ``a`` from
its start and lifting off at it.

The loop, per stride (x the touchdown offset, m the mean, r the return, e the next flight's excursion, g the
gain), with no deviation: ``m[k] = m[k-1] + g (x[k] - m[k-1])``, ``r[k] = m[k]``, ``x[k+1] = x[k] - r[k] + e[k]``.
Its poles are ``(1 - g) +- i sqrt(g (1 - g))``, of magnitude ``sqrt(1 - g)`` (0.84 a stride at g = 0.3): stable
for every gain in (0, 1]. A deviation allowed adds damping (with the whole departure returned, r = x and the poles
are 0). ``mean_gain = 0`` (and 1) return the touchdown's offset alone, within the limit: the law before this
module, bit for bit.
"""

from __future__ import annotations

from kangaroo_pin.errors import ParameterError


class StanceTailReturn:
    """The stance's tail return from the recent touchdown offsets (module docstring).

    Args:
        limit_rad: at most this much return a stance [rad], >= 0.
        mean_gain: the running mean's gain per touchdown, 0 to 1 (0: no mean, the touchdown's offset returned).
        deviation_limit_rad: at most this much return beyond the running mean, either way [rad], >= 0.
    """

    def __init__(self, limit_rad: float, mean_gain: float = 0.0, deviation_limit_rad: float = 0.0) -> None:
        if not limit_rad >= 0.0:
            raise ParameterError(f"tail return limit = {limit_rad} rad: must be >= 0")
        if not 0.0 <= mean_gain <= 1.0:
            raise ParameterError(f"tail return mean gain = {mean_gain}: valid 0 to 1")
        if not deviation_limit_rad >= 0.0:
            raise ParameterError(f"tail return deviation limit = {deviation_limit_rad} rad: must be >= 0")
        self.limit_rad = limit_rad
        self.mean_gain = mean_gain
        self.deviation_limit_rad = deviation_limit_rad
        self.mean_offset_rad = 0.0  # the running mean of the touchdown offsets [rad]

    def reset(self) -> None:
        """Start of a run: the tail at its start."""
        self.mean_offset_rad = 0.0

    def commanded_return_rad(self, tail_rad: float, tail_start_rad: float) -> float:
        """Record a touchdown (the tail's angle ``tail_rad`` and the stride's flight-start angle ``tail_start_rad``,
        [rad]) and return the stance's return [rad], signed so that ``tail_rad - return`` is the target
        (positive: the tail moves down towards its start)."""
        offset = tail_rad - tail_start_rad
        lim = self.limit_rad
        if self.mean_gain <= 0.0:
            return min(max(offset, -lim), lim)
        self.mean_offset_rad += self.mean_gain * (offset - self.mean_offset_rad)
        m = self.mean_offset_rad
        dev = self.deviation_limit_rad
        return min(max(m + min(max(offset - m, -dev), dev), -lim), lim)

    def target_rad(self, tail_rad: float, tail_start_rad: float) -> float:
        """Where the stance's tail return ends [rad] (records the touchdown: call once a touchdown)."""
        return tail_rad - self.commanded_return_rad(tail_rad, tail_start_rad)
