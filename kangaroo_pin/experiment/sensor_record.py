"""The ``sensors`` channel of a run log: every sensor sample the controller received, as a fixed set of fields, and
back.

A :class:`~kangaroo_pin.robot.samples.SensorSample` holds optional readings (a sensor without a new reading on a
tick gives ``None``); a log channel needs the same fields on every row. Each reading becomes a ``*_present`` flag,
its own stamp and its values; an absent reading is stored as ``present = False``, NaN stamps and values, and ADC
code -1. :func:`sensor_samples` rebuilds the samples exactly (the same floats and codes), so a replay of the channel
gives the onboard software the very inputs it had in the run.

Fields (units in the names; ``t_s`` is the runner's clock, ``sample_t_s`` the sample's own stamp, which a link
fault may have corrupted):

``t_s, sample_t_s, imu_present, imu_t_s, gyro_rad_per_s (3,), accel_m_per_s2 (3,), ir_front_present,
ir_front_t_s, ir_front_adc_code, ir_rear_present, ir_rear_t_s, ir_rear_adc_code, encoders_present, encoders_t_s,
encoders_rad (3,)`` (encoder columns ``hip_left, hip_right, tail``; IMU columns ``x, y, z`` of the IMU frame).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from kangaroo_pin.robot.samples import EncoderSample, ImuSample, IrSample, SensorSample

__all__ = ["SENSORS_CHANNEL", "sensor_record", "sensor_samples", "SENSOR_FIELD_INFO"]

SENSORS_CHANNEL: str = "sensors"
_NAN3 = np.full(3, math.nan)
_XYZ = ["x", "y", "z"]
SENSOR_FIELD_INFO: dict[str, dict[str, Any]] = {
    "t_s": {"description": "the runner's clock at the tick the controller received the sample"},
    "sample_t_s": {"description": "the sample's own stamp (SensorSample.t_s), as received"},
    "gyro_rad_per_s": {"columns": _XYZ, "description": "angular rate in the IMU frame (x forward, y left, z up)"},
    "accel_m_per_s2": {"columns": _XYZ, "description": "specific force in the IMU frame"},
    "ir_front_adc_code": {"unit": "", "description": "12-bit ADC code of the front IR sensor (-1: no reading)"},
    "ir_rear_adc_code": {"unit": "", "description": "12-bit ADC code of the rear IR sensor (-1: no reading)"},
    "encoders_rad": {"columns": ["hip_left", "hip_right", "tail"], "description": "actuated joints' encoder angles"},
}
"""Units, column names and descriptions of the channel's fields (RunLogWriter.describe)."""


def sensor_record(t_s: float, sample: SensorSample) -> dict[str, Any]:
    """The ``sensors`` row of ``sample``, received at the runner's time ``t_s`` [s]."""
    imu, front, rear, enc = sample.imu, sample.ir_front, sample.ir_rear, sample.encoders
    nan = math.nan
    return {
        "t_s": t_s,
        "sample_t_s": float(sample.t_s),
        "imu_present": imu is not None,
        "imu_t_s": float(imu.t_s) if imu is not None else nan,
        "gyro_rad_per_s": np.array(imu.gyro_rad_per_s, dtype=np.float64) if imu is not None else _NAN3,
        "accel_m_per_s2": np.array(imu.accel_m_per_s2, dtype=np.float64) if imu is not None else _NAN3,
        "ir_front_present": front is not None,
        "ir_front_t_s": float(front.t_s) if front is not None else nan,
        "ir_front_adc_code": int(front.adc_code) if front is not None else -1,
        "ir_rear_present": rear is not None,
        "ir_rear_t_s": float(rear.t_s) if rear is not None else nan,
        "ir_rear_adc_code": int(rear.adc_code) if rear is not None else -1,
        "encoders_present": enc is not None,
        "encoders_t_s": float(enc.t_s) if enc is not None else nan,
        "encoders_rad": (
            np.array((enc.hip_left_rad, enc.hip_right_rad, enc.tail_rad), dtype=np.float64)
            if enc is not None
            else _NAN3
        ),
    }


def _ir(present: bool, t_s: float, code: int, sensor: str) -> IrSample | None:
    return IrSample(float(t_s), int(code), sensor) if present else None


def sensor_samples(channel: Mapping[str, np.ndarray]) -> list[SensorSample]:
    """The samples a ``sensors`` channel (``RunLog.channel("sensors")``) holds, in order, as the controller got them."""
    c = channel
    out = []
    for k in range(len(c["t_s"])):
        imu = (
            ImuSample(float(c["imu_t_s"][k]), c["gyro_rad_per_s"][k].copy(), c["accel_m_per_s2"][k].copy())
            if c["imu_present"][k]
            else None
        )
        enc = None
        if c["encoders_present"][k]:
            left, right, tail = (float(x) for x in c["encoders_rad"][k])
            enc = EncoderSample(float(c["encoders_t_s"][k]), left, right, tail)
        out.append(
            SensorSample(
                float(c["sample_t_s"][k]),
                imu,
                _ir(bool(c["ir_front_present"][k]), c["ir_front_t_s"][k], c["ir_front_adc_code"][k], "ir_front"),
                _ir(bool(c["ir_rear_present"][k]), c["ir_rear_t_s"][k], c["ir_rear_adc_code"][k], "ir_rear"),
                enc,
            )
        )
    return out
