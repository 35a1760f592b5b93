"""The ``sensors`` channel of a run log: every sensor sample the controller received, as a fixed set of fields, and
back.

A :class:`~kangaroo_pin.robot.samples.SensorSample` holds optional readings (a sensor without a new reading on a
tick gives ``None``); a log channel needs the same fields on every row. Each reading becomes a ``*_present`` flag,
its own stamp and its values; an absent reading is stored as ``present = False``, NaN stamps and values, and ADC
code -1. :func:`sensor_samples` rebuilds the samples exactly (the same floats and codes), so a replay of the channel
gives the onboard software the very inputs it had in the run.

Fields (units in the names; seven, so that logging every tick stays cheap):

``t_s`` (the runner's clock), ``stamps_s`` (5,) (the sample's own stamp, which a link fault may have corrupted, and
each reading's: columns ``sample, imu, ir_front, ir_rear, encoders``), ``present`` (4,) (``imu, ir_front,
ir_rear, encoders``), ``gyro_rad_per_s`` (3,) and ``accel_m_per_s2`` (3,) (IMU frame ``x, y, z``),
``ir_adc_code`` (2,) (``ir_front, ir_rear``; 12-bit codes), ``encoders_rad`` (3,) (``hip_left, hip_right, tail``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from kangaroo_pin.robot.samples import EncoderSample, ImuSample, IrSample, SensorSample

__all__ = ["SENSORS_CHANNEL", "sensor_record", "sensor_samples", "SENSOR_FIELD_INFO", "STAMP_COLUMNS", "READINGS"]

SENSORS_CHANNEL: str = "sensors"
STAMP_COLUMNS: tuple[str, ...] = ("sample", "imu", "ir_front", "ir_rear", "encoders")
READINGS: tuple[str, ...] = ("imu", "ir_front", "ir_rear", "encoders")
_NAN3 = np.full(3, math.nan)
_XYZ = ["x", "y", "z"]
SENSOR_FIELD_INFO: dict[str, dict[str, Any]] = {
    "t_s": {"description": "the runner's clock at the tick the controller received the sample"},
    "stamps_s": {
        "columns": list(STAMP_COLUMNS),
        "description": "the sample's own stamp (SensorSample.t_s, as received) and each reading's (NaN: none)",
    },
    "present": {"columns": list(READINGS), "description": "the sample holds a new reading of that sensor"},
    "gyro_rad_per_s": {"columns": _XYZ, "description": "angular rate in the IMU frame (x forward, y left, z up)"},
    "accel_m_per_s2": {"columns": _XYZ, "description": "specific force in the IMU frame"},
    "ir_adc_code": {
        "unit": "",
        "columns": ["ir_front", "ir_rear"],
        "description": "12-bit ADC codes of the IR sensors (-1: no reading)",
    },
    "encoders_rad": {"columns": ["hip_left", "hip_right", "tail"], "description": "actuated joints' encoder angles"},
}
"""Units, column names and descriptions of the channel's fields (RunLogWriter.describe)."""


def sensor_record(t_s: float, sample: SensorSample) -> dict[str, Any]:
    """The ``sensors`` row of ``sample``, received at the runner's time ``t_s`` [s]."""
    imu, front, rear, enc = sample.imu, sample.ir_front, sample.ir_rear, sample.encoders
    nan = math.nan
    return {
        "t_s": t_s,
        "stamps_s": np.array(
            (
                sample.t_s,
                imu.t_s if imu is not None else nan,
                front.t_s if front is not None else nan,
                rear.t_s if rear is not None else nan,
                enc.t_s if enc is not None else nan,
            ),
            dtype=np.float64,
        ),
        "present": np.array((imu is not None, front is not None, rear is not None, enc is not None)),
        "gyro_rad_per_s": np.array(imu.gyro_rad_per_s, dtype=np.float64) if imu is not None else _NAN3,
        "accel_m_per_s2": np.array(imu.accel_m_per_s2, dtype=np.float64) if imu is not None else _NAN3,
        "ir_adc_code": np.array(
            (front.adc_code if front is not None else -1, rear.adc_code if rear is not None else -1), dtype=np.int64
        ),
        "encoders_rad": (
            np.array((enc.hip_left_rad, enc.hip_right_rad, enc.tail_rad), dtype=np.float64)
            if enc is not None
            else _NAN3
        ),
    }


def sensor_samples(channel: Mapping[str, np.ndarray]) -> list[SensorSample]:
    """The samples a ``sensors`` channel (``RunLog.channel("sensors")``) holds, in order, as the controller got them."""
    c = channel
    stamps, present, codes = c["stamps_s"], c["present"], c["ir_adc_code"]
    out = []
    for k in range(len(c["t_s"])):
        t_sample, t_imu, t_front, t_rear, t_enc = (float(x) for x in stamps[k])
        has_imu, has_front, has_rear, has_enc = (bool(x) for x in present[k])
        imu = ImuSample(t_imu, c["gyro_rad_per_s"][k].copy(), c["accel_m_per_s2"][k].copy()) if has_imu else None
        enc = None
        if has_enc:
            left, right, tail = (float(x) for x in c["encoders_rad"][k])
            enc = EncoderSample(t_enc, left, right, tail)
        front = IrSample(t_front, int(codes[k][0]), "ir_front") if has_front else None
        rear = IrSample(t_rear, int(codes[k][1]), "ir_rear") if has_rear else None
        out.append(SensorSample(t_sample, imu, front, rear, enc))
    return out
