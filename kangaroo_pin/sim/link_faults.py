"""Faults of the data link between the sensors and the controller: corrupted values, bad stamps, duplicated packets.

The sensor suite (:mod:`kangaroo_pin.sim.sensors`) models what the sensors themselves do wrong (noise, saturation,
dropouts, frozen outputs, bias steps): every value it produces is one the sensor could output. What goes wrong
between the sensor and the controller is modelled here, on the finished :class:`SensorSample`: a bit flip or a
garbled packet sets a reading to any value at all (``set``; 1e6 rad/s, 1e300); an offset is added to it (``add``);
the board stamps a packet with a wrong time (``stamp_offset``: every stamp in the sample shifted); a packet is
delivered again in place of the next one (``duplicate``).

:class:`LinkFaultInjector` applies a schedule to a stream of samples (synthetic data), and :class:`FaultyLinkBackend`
wraps any backend so that the controller receives the faulty stream (closed loop; the truth is untouched).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from kangaroo_pin.errors import ParameterError
from kangaroo_pin.robot.samples import ImuSample, IrSample, MotorCommand, SensorSample

__all__ = ["LinkFault", "LinkFaultInjector", "FaultyLinkBackend"]

LinkFaultKind = Literal["set", "add", "stamp_offset", "duplicate"]
LinkFaultTarget = Literal["gyro", "accel", "ir_front", "ir_rear", "sample"]
_KINDS = ("set", "add", "stamp_offset", "duplicate")
_TARGETS = ("gyro", "accel", "ir_front", "ir_rear", "sample")


@dataclass(frozen=True)
class LinkFault:
    """One link fault, acting on every sample stamped (truly) in ``[t_start_s, t_end_s)``.

    Attributes:
        kind: ``set`` / ``add`` (a reading's value: rad/s for the gyro, m/s^2 for the accelerometer, ADC codes for
            the IR sensors, rounded), ``stamp_offset`` (``value`` seconds added to every stamp of the sample), or
            ``duplicate`` (the previous delivered sample is delivered instead of this one).
        target: ``gyro``, ``accel`` (axis ``axis``), ``ir_front``, ``ir_rear`` for ``set``/``add``; ``sample`` for
            ``stamp_offset`` and ``duplicate``.
        t_start_s, t_end_s: the window [s] (a one-tick fault: a window one control period long).
        value: see ``kind``.
        axis: IMU axis (0 x, 1 y, 2 z) for gyro/accel faults.
    """

    kind: LinkFaultKind
    target: LinkFaultTarget
    t_start_s: float
    t_end_s: float
    value: float = 0.0
    axis: int = 1

    def __post_init__(self) -> None:
        if self.kind not in _KINDS:
            raise ParameterError(f"LinkFault.kind={self.kind!r}; valid kinds are {_KINDS}")
        if self.target not in _TARGETS:
            raise ParameterError(f"LinkFault.target={self.target!r}; valid targets are {_TARGETS}")
        if (self.kind in ("stamp_offset", "duplicate")) != (self.target == "sample"):
            raise ParameterError(
                f"LinkFault {self.kind!r} needs target 'sample' for stamp_offset/duplicate and a reading "
                f"(gyro, accel, ir_front, ir_rear) for set/add; got {self.target!r}"
            )
        if not (math.isfinite(self.t_start_s) and self.t_end_s > self.t_start_s):
            raise ParameterError(f"LinkFault window [{self.t_start_s}, {self.t_end_s}) s is empty or not finite")
        if self.axis not in (0, 1, 2):
            raise ParameterError(f"LinkFault.axis={self.axis!r}; valid: 0, 1, 2")

    def active(self, t_s: float) -> bool:
        return self.t_start_s <= t_s < self.t_end_s


class LinkFaultInjector:
    """Applies a schedule of :class:`LinkFault` to samples, one call per delivered sample."""

    def __init__(self, faults: tuple[LinkFault, ...] | list[LinkFault]) -> None:
        self.faults = tuple(faults)
        for f in self.faults:
            if not isinstance(f, LinkFault):
                raise ParameterError(f"LinkFaultInjector needs LinkFault entries; got {type(f).__name__}")
        self._previous: SensorSample | None = None

    def apply(self, sample: SensorSample) -> SensorSample:
        """The sample as the controller receives it (``sample.t_s`` is the true time the windows refer to)."""
        t = sample.t_s
        active = [f for f in self.faults if f.active(t)]
        if any(f.kind == "duplicate" for f in active) and self._previous is not None:
            return self._previous
        out = sample
        for f in active:
            if f.kind in ("set", "add"):
                out = _corrupt(out, f)
        for f in active:
            if f.kind == "stamp_offset":
                out = _shift_stamps(out, f.value)
        self._previous = out
        return out


def _corrupt(s: SensorSample, f: LinkFault) -> SensorSample:
    if f.target in ("gyro", "accel"):
        imu = s.imu
        if imu is None:
            return s
        vec = np.array(imu.gyro_rad_per_s if f.target == "gyro" else imu.accel_m_per_s2, dtype=float)
        vec[f.axis] = f.value if f.kind == "set" else vec[f.axis] + f.value
        new_imu = (
            dataclasses.replace(imu, gyro_rad_per_s=vec)
            if f.target == "gyro"
            else dataclasses.replace(imu, accel_m_per_s2=vec)
        )
        return dataclasses.replace(s, imu=new_imu)
    ir = getattr(s, f.target)
    if ir is None:
        return s
    code = int(round(f.value)) if f.kind == "set" else int(ir.adc_code + round(f.value))
    return dataclasses.replace(s, **{f.target: dataclasses.replace(ir, adc_code=code)})


def _shift_stamps(s: SensorSample, dt: float) -> SensorSample:
    def shift_ir(ir: IrSample | None) -> IrSample | None:
        return None if ir is None else dataclasses.replace(ir, t_s=ir.t_s + dt)

    imu: ImuSample | None = None if s.imu is None else dataclasses.replace(s.imu, t_s=s.imu.t_s + dt)
    enc = None if s.encoders is None else dataclasses.replace(s.encoders, t_s=s.encoders.t_s + dt)
    return SensorSample(
        t_s=s.t_s + dt, imu=imu, ir_front=shift_ir(s.ir_front), ir_rear=shift_ir(s.ir_rear), encoders=enc
    )


class FaultyLinkBackend:
    """A backend whose samples pass through a :class:`LinkFaultInjector` on their way to the controller.

    Everything else (the truth, pushes, the control period, closing) is the wrapped backend's.
    """

    def __init__(self, backend: Any, faults: tuple[LinkFault, ...] | list[LinkFault]) -> None:
        self._backend = backend
        self._faults = tuple(faults)
        self._injector = LinkFaultInjector(self._faults)

    def reset(self, seed: int | None = None) -> SensorSample:
        self._injector = LinkFaultInjector(self._faults)
        return self._injector.apply(self._backend.reset(seed))

    def step(self, command: MotorCommand) -> SensorSample:
        return self._injector.apply(self._backend.step(command))

    def __getattr__(self, name: str) -> Any:
        return getattr(self._backend, name)
