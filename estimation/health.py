"""The estimator's health: ``ok``, ``degraded`` or ``lost``, with the reasons that made it so.

Each tick the filter reports the conditions it met (a reason string each, listed below); a condition keeps its
reason active for ``hold_s`` after it was last met, so a health level does not flicker tick to tick. The level is
the worst of the active reasons' levels. The controller acts on it: ``degraded`` means conservative gains,
``lost`` a safe stop (docs/estimation.md, docs/control.md).

Reasons (level):
    imu_missing (degraded): no usable IMU reading this tick (absent, refused, or frozen);
    imu_frozen, ir_front_frozen, ir_rear_frozen (degraded): the sensor repeats its output exactly;
    imu_beyond_full_scale (degraded): a reading the IMU cannot produce was refused;
    ir_front_inconsistent, ir_rear_inconsistent (degraded): one IR sensor keeps failing the gate while the other
        passes: that sensor is wrong, its readings are not used until it passes again;
    clock_suspect, clock_resync (degraded): a sample's stamp was off the period / the clock was resynchronised;
    pitch_uncertain (degraded): the pitch standard deviation is above ``degraded_pitch_std_rad``;
    roll_uncertain (degraded, 3-D filter only): the roll standard deviation is above ``degraded_pitch_std_rad``;
    initialising (degraded): the pitch standard deviation has not yet come down to ``degraded_pitch_std_rad``
        since the start (or a numerical failure): until then a wide covariance is expected, not a loss;
    recovering (degraded): the filter re-initialised pitch and height from the IR sensors;
    pitch_lost (lost): the pitch standard deviation is above ``lost_pitch_std_rad``;
    numerical_failure (lost): the state stopped being finite or the covariance positive definite (the filter
        restored its last good state and is re-initialising).
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["HEALTH_OK", "HEALTH_DEGRADED", "HEALTH_LOST", "HEALTH_LEVELS", "REASON_LEVEL", "Health", "HealthMonitor"]

HEALTH_OK = "ok"
HEALTH_DEGRADED = "degraded"
HEALTH_LOST = "lost"
HEALTH_LEVELS: tuple[str, str, str] = (HEALTH_OK, HEALTH_DEGRADED, HEALTH_LOST)
"""In order of severity (the index is the level's code in the run log)."""

REASON_LEVEL: dict[str, str] = {
    "imu_missing": HEALTH_DEGRADED,
    "imu_frozen": HEALTH_DEGRADED,
    "imu_beyond_full_scale": HEALTH_DEGRADED,
    "ir_front_frozen": HEALTH_DEGRADED,
    "ir_rear_frozen": HEALTH_DEGRADED,
    "ir_front_inconsistent": HEALTH_DEGRADED,
    "ir_rear_inconsistent": HEALTH_DEGRADED,
    "clock_suspect": HEALTH_DEGRADED,
    "clock_resync": HEALTH_DEGRADED,
    "pitch_uncertain": HEALTH_DEGRADED,
    "roll_uncertain": HEALTH_DEGRADED,
    "initialising": HEALTH_DEGRADED,
    "recovering": HEALTH_DEGRADED,
    "pitch_lost": HEALTH_LOST,
    "numerical_failure": HEALTH_LOST,
}


@dataclass(frozen=True)
class Health:
    """The estimator's health on one tick.

    Attributes:
        level: ``"ok"``, ``"degraded"`` or ``"lost"``.
        reasons: the active reasons (sorted), empty when ``ok``.
    """

    level: str = HEALTH_OK
    reasons: tuple[str, ...] = ()

    @property
    def code(self) -> int:
        """0 ok, 1 degraded, 2 lost (the run log's channel)."""
        return HEALTH_LEVELS.index(self.level)


_OK = Health()


class HealthMonitor:
    """Turns each tick's conditions into a :class:`Health`, holding each reason ``hold_s`` after it was met.

    Attributes:
        counts: ticks on which each reason was active.
        transitions: (t_s, level) of every change of level.
    """

    def __init__(self, hold_s: float) -> None:
        self.hold_s = float(hold_s)
        self._until: dict[str, float] = {}
        self._level = HEALTH_OK
        self._last = _OK
        self.counts: dict[str, int] = {}
        self.transitions: list[tuple[float, str]] = []

    def update(self, t_s: float, conditions: set[str] | frozenset[str]) -> Health:
        """The health at ``t_s`` [s] given the conditions met this tick (unknown reasons raise KeyError)."""
        until = self._until
        for r in conditions:
            if r not in REASON_LEVEL:
                raise KeyError(f"unknown health reason {r!r}; known: {sorted(REASON_LEVEL)}")
            until[r] = t_s + self.hold_s
        if not until:
            health = _OK
        else:
            for r in [r for r, t_end in until.items() if t_end < t_s]:
                del until[r]
            reasons = tuple(sorted(until))
            level = HEALTH_OK
            for r in reasons:
                lv = REASON_LEVEL[r]
                if HEALTH_LEVELS.index(lv) > HEALTH_LEVELS.index(level):
                    level = lv
            for r in reasons:
                self.counts[r] = self.counts.get(r, 0) + 1
            health = Health(level, reasons) if reasons else _OK
        if health.level != self._level:
            self.transitions.append((t_s, health.level))
            self._level = health.level
        self._last = health
        return health

    @property
    def idle(self) -> bool:
        """No reason is active (the last health was ok and nothing is held)."""
        return not self._until

    def update_ok(self, t_s: float) -> Health:
        """:meth:`update` with no conditions while :attr:`idle` (the common tick, without the bookkeeping)."""
        if self._level != HEALTH_OK:
            self.transitions.append((t_s, HEALTH_OK))
            self._level = HEALTH_OK
        self._last = _OK
        return _OK

    @property
    def last(self) -> Health:
        return self._last
