"""The filter's clock: which time a sample is given, when its stamp is off the sensor's period.

The IMU delivers one reading per period ``T`` (500 Hz), so the stamps of consecutive samples advance by ``T``, by a
few ``T`` when readings were lost, and never stand still or run backwards. A stamp that breaks that rule is either a
**glitch** (one bad stamp: the samples after it continue on the old clock) or a **real change** (a gap in the data
stream, or the robot's clock re-zeroed: the samples after it continue from the new stamp). One sample cannot tell
the two apart; the samples that follow can, so the decision waits for them:

* a stamp within ``max_gap_s`` after the last one is **accepted** (a longer step than ``T`` is a short gap: the
  filter predicts across it);
* a stamp equal to the last one is a **duplicate** (the same packet delivered twice): refused;
* any other stamp (backwards, or further ahead than ``max_gap_s``) is **suspect**: the sample is used at the old
  clock's next tick (``last + T``: the IMU's sample count is the better clock for one sample), and its stamp is kept
  as a candidate. The next samples decide: one that continues the old clock confirms the glitch; ``confirm_samples``
  in a row that continue the candidate (within ``tolerance_s`` of ``T`` apart) confirm a real change, and the
  clock **resynchronises**: a forward jump is taken as real time that passed without data (the filter predicts across
  it with the missing-IMU noise, so the covariance says what was not seen), a backward jump as the clock re-zeroed
  (the filter's internal time keeps running; later stamps are shifted by the measured offset).

Internal time (what the filter integrates with) is therefore always monotonic; a delayed reading's stamp (IR) is
shifted onto it as its sample's stamp was (the EKF adds ``t_internal - sample stamp``). Nothing is refused for
longer than one sample: a bad stamp never blinds the filter.
"""

from __future__ import annotations

from typing import Literal, NamedTuple

__all__ = ["Clock", "ClockDecision", "ClockKind"]

ClockKind = Literal["first", "ok", "gap", "duplicate", "suspect", "resync_forward", "resync_back"]


class ClockDecision(NamedTuple):
    """What the clock made of one stamp.

    Attributes:
        kind: ``first`` (the first sample), ``ok`` (on the period), ``gap`` (ahead by more than a period, within
            ``max_gap_s``), ``duplicate`` (same stamp as the last: refuse the sample), ``suspect`` (off the clock: used
            at the old clock's next tick), ``resync_forward`` / ``resync_back`` (the candidate was confirmed: this
            sample is on the new clock).
        t_internal_s: the sample's time on the filter's internal clock [s] (meaningless for ``duplicate``).
        dt_s: internal time since the last accepted sample [s] (0 for ``first`` and ``duplicate``).
        glitch_confirmed: this sample continued the old clock after a suspect one: that stamp was a glitch.
        jump_s: for ``suspect``/``resync_*``: the stamp's offset from where the old clock expected it [s].
    """

    kind: ClockKind
    t_internal_s: float
    dt_s: float
    glitch_confirmed: bool = False
    jump_s: float = 0.0


class Clock:
    """Arbitrates sample stamps into a monotonic internal time (see the module docstring for the rules).

    Args:
        period_s: the IMU's sample period ``T`` [s].
        max_gap_s: the longest step accepted without suspicion [s] (lost samples).
        tolerance_s: how far from a multiple of the period a stamp may be and still continue a clock [s].
        confirm_samples: samples in a row on a candidate clock that confirm it (1: the next sample decides).
    """

    def __init__(self, period_s: float, max_gap_s: float, tolerance_s: float, confirm_samples: int = 1) -> None:
        self.period_s = float(period_s)
        self.max_gap_s = float(max_gap_s)
        self.tolerance_s = float(tolerance_s)
        self.confirm_samples = int(confirm_samples)
        self._last_stamp: float | None = None  # where the current clock stands (advanced by suspect samples)
        self._seen: tuple[float, float] = (float("nan"), float("nan"))  # the last two accepted raw stamps
        self._t_internal: float | None = None
        self._offset = 0.0  # internal = stamp + offset
        self._candidate: float | None = None  # last stamp on a candidate clock
        self._candidate_count = 0
        self._candidate_jump = 0.0

    @property
    def t_internal_s(self) -> float | None:
        """Internal time of the last accepted sample [s] (None before the first)."""
        return self._t_internal

    @property
    def offset_s(self) -> float:
        """Internal time minus stamp on the current clock [s] (0 until a backward resynchronisation)."""
        return self._offset

    @property
    def suspect(self) -> bool:
        """A candidate clock is pending (the last sample(s) were off the clock)."""
        return self._candidate is not None

    def _continues(self, stamp: float, last: float) -> bool:
        """``stamp`` lies 1..max_gap_s after ``last`` (a period or a few lost ones)."""
        d = stamp - last
        return self.period_s - self.tolerance_s <= d <= self.max_gap_s

    def observe(self, stamp_s: float) -> ClockDecision:
        """Arbitrate one (finite) sample stamp [s]; returns the decision (see :class:`ClockDecision`)."""
        stamp = float(stamp_s)
        if self._last_stamp is None or self._t_internal is None:
            self._last_stamp, self._t_internal = stamp, stamp
            self._seen = (stamp, stamp)
            return ClockDecision("first", stamp, 0.0)
        if stamp in self._seen:  # the same packet again (also the one before a suspect sample)
            return ClockDecision("duplicate", self._t_internal, 0.0)
        self._seen = (self._seen[1], stamp)
        last = self._last_stamp
        expected_next = self._t_internal + self.period_s
        if self._continues(stamp, last):  # on the old clock (or a short gap)
            glitch = self._candidate is not None
            self._candidate, self._candidate_count = None, 0
            t_int = stamp + self._offset
            # after a suspect sample used at last + T the internal clock is ahead of the old stamps: keep monotonic
            t_int = max(t_int, self._t_internal + self.period_s) if glitch else t_int
            dt = t_int - self._t_internal
            self._last_stamp, self._t_internal = stamp, t_int
            kind: ClockKind = "ok" if dt <= self.period_s + self.tolerance_s else "gap"
            return ClockDecision(kind, t_int, dt, glitch_confirmed=glitch)
        if self._candidate is not None and self._continues(stamp, self._candidate):
            self._candidate_count += 1
            self._candidate = stamp
            if self._candidate_count >= self.confirm_samples:
                return self._resync(stamp)
            return self._use_as_suspect(stamp, expected_next)
        # a new candidate: backwards, far ahead, or not continuing the pending candidate
        self._candidate, self._candidate_count = stamp, 0
        self._candidate_jump = stamp + self._offset - expected_next
        return self._use_as_suspect(stamp, expected_next)

    def _use_as_suspect(self, stamp: float, expected_next: float) -> ClockDecision:
        """Use the sample at the old clock's next tick (its stamp stays a candidate)."""
        assert self._t_internal is not None
        dt = expected_next - self._t_internal
        self._t_internal = expected_next
        if self._last_stamp is not None:
            self._last_stamp += self.period_s  # the old clock advanced by the one sample used on it
        return ClockDecision("suspect", expected_next, dt, jump_s=stamp + self._offset - expected_next)

    def _resync(self, stamp: float) -> ClockDecision:
        """The candidate clock is confirmed: move onto it."""
        assert self._t_internal is not None
        jump = self._candidate_jump
        self._candidate, self._candidate_count = None, 0
        if stamp + self._offset > self._t_internal:  # forward: real time passed without data
            t_int = stamp + self._offset
            dt = t_int - self._t_internal
            self._last_stamp, self._t_internal = stamp, t_int
            return ClockDecision("resync_forward", t_int, dt, jump_s=jump)
        # backward (the clock re-zeroed): the internal clock runs on; later stamps get the new offset
        t_int = self._t_internal + self.period_s
        self._offset = t_int - stamp
        self._last_stamp, self._t_internal = stamp, t_int
        return ClockDecision("resync_back", t_int, self.period_s, jump_s=jump)

    def __repr__(self) -> str:
        return (
            f"Clock(period_s={self.period_s}, t_internal_s={self._t_internal}, offset_s={self._offset}, "
            f"suspect={self.suspect})"
        )
