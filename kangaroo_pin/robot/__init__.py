"""The robot's contract: what the onboard software (estimation, control) and any backend (simulation, hardware,
log replay) agree on, and nothing else.

* :mod:`~kangaroo_pin.robot.samples`: sensor samples in, motor commands out.
* :mod:`~kangaroo_pin.robot.backend`: the :class:`Backend` protocol a robot implements.
* :mod:`~kangaroo_pin.robot.drives`: the drives' datasheet figures and their rotor armature.
* :mod:`~kangaroo_pin.robot.sensor_specs`, :mod:`~kangaroo_pin.robot.ir_sensor`: the sensors' specifications and
  calibration (ranges, the IR curve and ADC, encoder counts); :mod:`~kangaroo_pin.robot.sensor_geometry`: where the
  sensors sit, read from the URDF.
* :mod:`~kangaroo_pin.robot.conventions`: joint names, gravity, the paper's angles and touchdown condition.

This package imports neither the simulation nor the onboard stack; both import it.
"""

from kangaroo_pin.robot.backend import Backend
from kangaroo_pin.robot.conventions import (
    ACTUATED_JOINTS,
    GRAVITY_M_PER_S2,
    HIP_JOINTS,
    IR_SENSORS,
    PAPER_TOUCHDOWN,
    SPRING_JOINTS,
    STANDARD_GRAVITY_M_PER_S2,
    TAIL_JOINT,
    GaitCondition,
)
from kangaroo_pin.robot.drives import HIP_MOTOR, TAIL_MOTOR, MotorParams, rotor_armature
from kangaroo_pin.robot.ir_sensor import AdcConfig, IrConfig
from kangaroo_pin.robot.samples import (
    EncoderSample,
    ImuSample,
    IrSample,
    MotorCommand,
    SensorSample,
)
from kangaroo_pin.robot.sensor_specs import EncoderConfig, ImuConfig, SensorSpecs

__all__ = [
    "Backend",
    "MotorCommand",
    "SensorSample",
    "ImuSample",
    "IrSample",
    "EncoderSample",
    "MotorParams",
    "HIP_MOTOR",
    "TAIL_MOTOR",
    "rotor_armature",
    "ImuConfig",
    "EncoderConfig",
    "IrConfig",
    "AdcConfig",
    "SensorSpecs",
    "ACTUATED_JOINTS",
    "HIP_JOINTS",
    "SPRING_JOINTS",
    "TAIL_JOINT",
    "IR_SENSORS",
    "GRAVITY_M_PER_S2",
    "STANDARD_GRAVITY_M_PER_S2",
    "GaitCondition",
    "PAPER_TOUCHDOWN",
]
