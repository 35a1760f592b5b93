"""Which IR sensor to trust: frozen codes, one sensor against the other, and both against the filter.

The EKF asks this supervisor about every plausible IR reading and tells it the outcome of the reading's gate:

* a code that repeats exactly more often than the sensor's noise allows is **frozen**: refused
  (:mod:`kangaroo_pin.estimation.plausibility`);
* one sensor failing the gate ``ir_inconsistent_after`` times in a row while the other passes is **inconsistent**:
  that sensor, not the filter, is wrong; its readings are refused until ``ir_consistent_after`` of them in a row pass
  the gate again (the gate is still evaluated, the readings are not applied);
* both sensors failing the gate ``reacquire_after_rejections`` times in a row each means the filter is wrong (two
  sensors a baseline apart rarely fail the same way): the EKF re-initialises pitch and height from the pair.

A confidently wrong filter can also make one sensor pass and the other fail (a wrong pitch and height that
happen to fit one range): blaming that sensor would lock the error in. So the blame is re-tested: a sensor
inconsistent for ``ir_inconsistent_retest_s`` that is not frozen (its code moves as a working sensor's does) makes
the filter re-initialise from the pair; if the sensor was right, both pass from then on; if it really is wrong, it
is marked again and the next re-test waits twice as long.

This is how the IR innovations' consistency tells "the IMU-driven state is wrong" from "an IR sensor is wrong"
instead of always trusting the IMU.
"""

from __future__ import annotations

from kangaroo_pin.estimation.config import PitchEkfConfig
from kangaroo_pin.estimation.plausibility import FrozenDetector, repeat_probability

__all__ = ["IrSupervisor"]


class IrSupervisor:
    """Per-sensor gate streaks, frozen detectors, inconsistency marks and the latest valid ranges.

    Args:
        cfg: the filter's config (thresholds and the IR/ADC specifications).
        names: the sensors' names (two).
    """

    def __init__(self, cfg: PitchEkfConfig, names: tuple[str, ...]) -> None:
        self._cfg = cfg
        self.names = names
        p = repeat_probability(cfg.sensors.ir.noise_v, cfg.sensors.adc.lsb_v)
        p_fa = cfg.frozen_false_alarm_probability
        self._frozen = {n: FrozenDetector((p,), p_fa) for n in names} if p_fa > 0.0 else None
        self.gated_streak = {n: 0 for n in names}
        self.pass_streak = {n: 0 for n in names}
        self.inconsistent = {n: False for n in names}
        self.last_accept_s = {n: -float("inf") for n in names}
        self.inconsistent_since_s = {n: float("inf") for n in names}
        self._retest_after_s = {n: cfg.ir_inconsistent_retest_s for n in names}
        self.latest = {n: (-float("inf"), float("nan")) for n in names}  # (measurement time [s], range [m])

    def is_frozen(self, name: str, code: int) -> bool:
        """Take a plausible code of sensor ``name``; True when the sensor is frozen."""
        return self._frozen is not None and self._frozen[name].observe((float(code),))

    def record_range(self, name: str, t_meas_s: float, range_m: float) -> None:
        """A plausible, not frozen reading (for a re-initialisation from the pair)."""
        self.latest[name] = (t_meas_s, range_m)

    def other(self, name: str) -> str:
        return self.names[1] if name == self.names[0] else self.names[0]

    def gate_result(self, name: str, passed: bool, t_s: float) -> None:
        """The reading of ``name`` at tick time ``t_s`` [s] passed (or failed) the gate; updates streaks and marks."""
        cfg = self._cfg
        if passed:
            self.gated_streak[name] = 0
            self.pass_streak[name] += 1
            if self.inconsistent[name] and self.pass_streak[name] >= cfg.ir_consistent_after:
                self.inconsistent[name] = False
            if self.pass_streak[name] >= cfg.ir_consistent_after and not self.inconsistent[self.other(name)]:
                self._retest_after_s[name] = cfg.ir_inconsistent_retest_s  # trusted again: the back-off resets
            if not self.inconsistent[name]:
                self.last_accept_s[name] = t_s
            return
        self.pass_streak[name] = 0
        self.gated_streak[name] += 1
        other = self.other(name)
        if (
            not self.inconsistent[name]
            and self.gated_streak[name] >= cfg.ir_inconsistent_after
            and self.gated_streak[other] == 0
            and not self.inconsistent[other]
            and self.last_accept_s[other] > self.last_accept_s[name]
        ):
            self.inconsistent[name] = True
            self.inconsistent_since_s[name] = t_s

    def retest_due(self, name: str, t_s: float) -> bool:
        """``name`` has been inconsistent long enough, and is not frozen: re-test the blame (re-initialise from the
        pair); the next re-test of this sensor waits twice as long."""
        if not self.inconsistent[name] or t_s - self.inconsistent_since_s[name] < self._retest_after_s[name]:
            return False
        if self._frozen is not None and self._frozen[name].frozen:
            return False
        self._retest_after_s[name] *= 2.0
        return True

    def filter_lost(self) -> bool:
        """Both sensors failed the gate ``reacquire_after_rejections`` times in a row each."""
        n = self._cfg.reacquire_after_rejections
        return all(self.gated_streak[k] >= n for k in self.names)

    def fresh_pair(self, t_now_s: float) -> tuple[float, tuple[float, float]] | None:
        """(the newer measurement time [s], the two ranges [m]) when both sensors' latest valid readings are within
        ``ir_pair_max_age_s`` of now and of each other, else None."""
        (t0, r0), (t1, r1) = (self.latest[k] for k in self.names)
        age = self._cfg.ir_pair_max_age_s
        if t_now_s - min(t0, t1) > age or abs(t0 - t1) > age:
            return None
        return max(t0, t1), (r0, r1)

    def after_reinit(self) -> None:
        """Start the streaks afresh (the filter was re-initialised from the pair)."""
        for k in self.names:
            self.gated_streak[k] = 0
            self.pass_streak[k] = 0
            self.inconsistent[k] = False

    def reasons(self) -> set[str]:
        """Health reasons of the sensors' current marks (empty, without building anything, when there are none)."""
        out: set[str] = set()
        for k in self.names:
            if self.inconsistent[k]:
                out.add(f"{k}_inconsistent")
            if self._frozen is not None and self._frozen[k].repeats and self._frozen[k].frozen:
                out.add(f"{k}_frozen")
        return out
