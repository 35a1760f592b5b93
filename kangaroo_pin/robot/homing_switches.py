"""The homing switches and the encoders' zero: where each switch triggers, and the offsets homing finds.

The joints' encoders are incremental: they count from wherever the joint was when the board powered up, so an
encoder reads the joint's angle minus an unknown offset. Three switches give absolute references: a hall sensor on
each leg (absolute leg orientation) and a photo interrupter at the tail's motion boundary (Section IV of the paper).
Each switch changes state at a known joint angle (its trigger, the middle of its hysteresis band: the switch turns on
``hysteresis/2`` past it and off ``hysteresis/2`` before it); homing (:mod:`kangaroo_pin.control.homing`) finds
both edges in encoder counts and so the offset::

    angle_rad = encoder_rad + offset_rad,   offset_rad = trigger_rad - (edge_on_rad + edge_off_rad) / 2

:class:`EncoderOffsets` turns encoder readings into joint angles; the stack applies it to every sample once homing
is done (``NetworkBackend.encoder_offsets``, :class:`~kangaroo_pin.experiment.homing_run.HomedBackend`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from kangaroo_pin.errors import ParameterError
from kangaroo_pin.robot.conventions import ACTUATED_JOINTS
from kangaroo_pin.robot.samples import EncoderSample, SensorSample

__all__ = ["SwitchSpec", "HOMING_SWITCHES", "SWITCH_NAMES", "EncoderOffsets", "switch_for_joint"]


@dataclass(frozen=True)
class SwitchSpec:
    """One homing switch as mounted on the robot.

    Attributes:
        name: ``"hall_left"``, ``"hall_right"`` or ``"tail_photo"`` (the field of
            :class:`~kangaroo_pin.robot.samples.SwitchSample`).
        joint: the joint it references (a name of ACTUATED_JOINTS).
        trigger_rad: the joint angle of the switch's transition, the middle of its hysteresis band [rad].
        on_above: the switch is on for angles above the trigger (False: below).
        bit: its bit in the sensor packet's ``switches`` byte.
    """

    name: str
    joint: str
    trigger_rad: float
    on_above: bool
    bit: int

    def __post_init__(self) -> None:
        if self.joint not in ACTUATED_JOINTS:
            raise ParameterError(f"SwitchSpec {self.name!r}: joint {self.joint!r} is not one of {ACTUATED_JOINTS}")
        if not math.isfinite(self.trigger_rad):
            raise ParameterError(f"SwitchSpec {self.name!r}: trigger_rad must be finite, got {self.trigger_rad!r}")


HOMING_SWITCHES: tuple[SwitchSpec, ...] = (
    SwitchSpec("hall_left", "hip_left", 0.0, True, 0),
    SwitchSpec("hall_right", "hip_right", 0.0, True, 1),
    SwitchSpec("tail_photo", "tail", 0.15, False, 2),
)
"""The shipped robot's switches: a hall sensor at hip angle 0 on each leg (on with the leg rotated forward of it),
the tail's photo interrupter 0.15 rad above the tail's lower stop (on below it)."""

SWITCH_NAMES: tuple[str, ...] = tuple(s.name for s in HOMING_SWITCHES)


def switch_for_joint(joint: str, switches: tuple[SwitchSpec, ...] = HOMING_SWITCHES) -> SwitchSpec:
    """The switch that references ``joint``."""
    for s in switches:
        if s.joint == joint:
            return s
    raise ParameterError(f"no homing switch references joint {joint!r}; switches: {[s.name for s in switches]}")


@dataclass(frozen=True)
class EncoderOffsets:
    """Joint angle minus encoder reading, per actuated joint [rad] (what homing finds)."""

    hip_left_rad: float = 0.0
    hip_right_rad: float = 0.0
    tail_rad: float = 0.0

    def as_tuple(self) -> tuple[float, float, float]:
        return (self.hip_left_rad, self.hip_right_rad, self.tail_rad)

    def of(self, joint: str) -> float:
        """The offset of ``joint`` [rad]."""
        return dict(zip(ACTUATED_JOINTS, self.as_tuple()))[joint]

    def encoders(self, e: EncoderSample) -> EncoderSample:
        """The reading ``e`` as joint angles [rad]."""
        return EncoderSample(
            e.t_s, e.hip_left_rad + self.hip_left_rad, e.hip_right_rad + self.hip_right_rad, e.tail_rad + self.tail_rad
        )

    def sample(self, s: SensorSample) -> SensorSample:
        """``s`` with its encoder reading (if any) as joint angles."""
        return s if s.encoders is None else replace(s, encoders=self.encoders(s.encoders))
