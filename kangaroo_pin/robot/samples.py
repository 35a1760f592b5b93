"""What crosses the plant/controller boundary: sensor samples in, motor commands out (as on the sbRIO).

These value types are the whole interface between the robot (simulated or real) and everything above it.
Times are in seconds on the robot's clock; a sensor field is ``None`` on a tick where that sensor produced
no new reading (each sensor runs at its own rate).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class MotorCommand:
    """Motor terminal voltages for one control period [V], held constant (zero-order hold) until the next."""

    hip_left_v: float = 0.0
    hip_right_v: float = 0.0
    tail_v: float = 0.0

    def as_array(self) -> np.ndarray:
        return np.array([self.hip_left_v, self.hip_right_v, self.tail_v])

    @classmethod
    def from_array(cls, volts: np.ndarray) -> MotorCommand:
        v = np.asarray(volts, dtype=float)
        return cls(float(v[0]), float(v[1]), float(v[2]))


@dataclass(frozen=True)
class ImuSample:
    """One 6-axis IMU reading in the IMU frame (x forward, y left, z up on the body).

    Attributes:
        t_s: time the reading was taken [s].
        gyro_rad_per_s: angular rate (3,) [rad/s]; pitch rate is the y component.
        accel_m_per_s2: specific force (3,) [m/s^2] (reads +g on z at rest, ~0 in free fall).
    """

    t_s: float
    gyro_rad_per_s: np.ndarray
    accel_m_per_s2: np.ndarray


@dataclass(frozen=True)
class IrSample:
    """One infrared range sensor reading as the ADC delivers it.

    Attributes:
        t_s: time the controller received it [s] (the sensor's latency is before this; see the sensor config).
        adc_code: 12-bit ADC code (0..4095) of the sensor's analog output.
        sensor: ``"ir_front"`` or ``"ir_rear"`` (frame names in the URDF).
    """

    t_s: float
    adc_code: int
    sensor: str


@dataclass(frozen=True)
class EncoderSample:
    """Joint encoder angles [rad] of the actuated joints, as the motor controllers count them."""

    t_s: float
    hip_left_rad: float
    hip_right_rad: float
    tail_rad: float


@dataclass(frozen=True)
class SwitchSample:
    """The homing switches' states, latched with the encoders (True: triggered).

    Attributes:
        t_s: time the states were latched [s].
        hall_left, hall_right: the hall sensor of each leg (absolute leg orientation).
        tail_photo: the photo interrupter at the tail's motion boundary.
    """

    t_s: float
    hall_left: bool
    hall_right: bool
    tail_photo: bool

    def state(self, name: str) -> bool:
        """The state of switch ``name`` (``"hall_left"``, ``"hall_right"`` or ``"tail_photo"``)."""
        return bool(getattr(self, name))


@dataclass(frozen=True)
class SensorSample:
    """Everything the controller sees on one 500 Hz tick.

    ``switches`` is None where the robot (or its simulation, or protocol version 1) reports no homing switches.
    """

    t_s: float
    imu: ImuSample | None
    ir_front: IrSample | None
    ir_rear: IrSample | None
    encoders: EncoderSample | None
    switches: SwitchSample | None = None
