"""The truth a judged backend gives its runner: the robot's true state, for judging and logging runs only.

The controller never sees any of this (it gets sensor samples through :class:`~kangaroo_pin.robot.backend.Backend`).
The experiment runner reads :class:`TruthState` every tick (cheap: a few copies and scalars) and
:class:`TruthDetail` only on the ticks it logs or shows (it costs Pinocchio calls). :class:`TruthBackend` is what
a runner needs from a backend beyond the robot's contract: :class:`~kangaroo_pin.sim.backend_sim.SimBackend`
implements it from the plant; a log-replay backend would implement it from a run log's truth channel.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np

from kangaroo_pin.robot.backend import Backend

__all__ = ["TruthState", "TruthDetail", "TruthBackend"]


class TruthState(NamedTuple):
    """The robot's true state at the end of the last tick (world frame, sagittal plane x forward, z up).

    An immutable tuple (built every tick: a NamedTuple costs a fraction of a frozen dataclass's ``__init__``).

    Attributes:
        t_s: simulated time [s].
        x_m, z_m: base position, forward and up [m].
        pitch_rad: body pitch about +y [rad] (nose down positive, REP 103).
        vx_m_per_s: base forward velocity [m/s].
        q, v: full configuration and velocity (Pinocchio order; copies).
        contact_active: (n_contacts,) True where that contact candidate pushed on the ground in the last physics
            step, in the order of ``TruthBackend.contact_names``.
    """

    t_s: float
    x_m: float
    z_m: float
    pitch_rad: float
    vx_m_per_s: float
    q: np.ndarray
    v: np.ndarray
    contact_active: np.ndarray


class TruthDetail(NamedTuple):
    """The costlier true quantities, computed on request (for logs and viewers).

    Attributes:
        com_m: whole-robot centre of mass in world [m].
        contact_points_m: (n_contacts, 3) contact candidates' points in world [m] (``contact_names`` order).
        energy_j: total mechanical energy [J] (kinetic incl. rotor armature + gravity + springs).
    """

    com_m: np.ndarray
    contact_points_m: np.ndarray
    energy_j: float


@runtime_checkable
class TruthBackend(Backend, Protocol):
    """A :class:`~kangaroo_pin.robot.backend.Backend` that also tells its runner the truth and takes pushes."""

    @property
    def contact_names(self) -> tuple[str, ...]:
        """Names of the contact candidates, in the order of ``TruthState.contact_active``."""
        ...

    def truth_state(self) -> TruthState:
        """The true state now (after the last ``reset`` or ``step``)."""
        ...

    def truth_detail(self) -> TruthDetail:
        """COM, contact points and energy now."""
        ...

    def apply_impulse(self, impulse_world_ns: np.ndarray) -> None:
        """An impulsive push (N s, world axes) on the body at its IMU, taking effect before the next step."""
        ...
