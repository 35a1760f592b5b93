"""The backend interface: reset with a seed, step with motor commands, get sensor samples back.

The controller only ever talks to a :class:`Backend`, so it cannot tell the simulation from hardware; a mock
backend (tests) is a dozen lines. Truth (state, contacts, forces) is not part of this interface: the
simulation exposes it separately for logs and tests only.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from kangaroo_pin.robot.samples import MotorCommand, SensorSample


@runtime_checkable
class Backend(Protocol):
    """A robot the controller can drive at its control rate."""

    @property
    def control_period_s(self) -> float:
        """Time one :meth:`step` advances [s] (0.002 s: the robot's 500 Hz loop)."""
        ...

    def reset(self, seed: int) -> SensorSample:
        """Start a new episode reproducibly from ``seed``; return the first sensor sample."""
        ...

    def step(self, command: MotorCommand) -> SensorSample:
        """Apply ``command`` for one control period (zero-order hold) and return the next sensor sample."""
        ...

    def close(self) -> None:
        """Release resources (idempotent)."""
        ...
