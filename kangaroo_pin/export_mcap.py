"""A run log as an MCAP file, for the tools roboticists already use (Foxglove, PlotJuggler, ROS 2 bag tools).

One topic per signal, JSON messages with JSON schemas in standard layouts: Foxglove's own schemas where Foxglove has
one (``foxglove.FrameTransform`` for the body's pose, ``foxglove.Log`` for the events), the layouts of the ROS
messages otherwise (``sensor_msgs/Imu``, ``sensor_msgs/Range``, ``sensor_msgs/JointState``), and flat JSON objects
of the log's own fields (units in the names) for the estimate, the commands and the QP. Times are the run's clock
(the log's ``t_s``) as nanoseconds since the epoch, so a run starts at 1970-01-01T00:00:00.

Topics (only those the log has data for):

==========================  ==========================  ==========================================================
topic                       schema                      from
==========================  ==========================  ==========================================================
``/tf``                     foxglove.FrameTransform     truth: ``world`` -> ``base_link`` (x, z, pitch about +y)
``/estimate/tf``            foxglove.FrameTransform     estimate: ``world`` -> ``base_link_estimated`` (the
                                                        estimated pitch at the true position)
``/imu``                    sensor_msgs/Imu             sensors: gyro, specific force (no orientation: cov -1)
``/ir_front``, ``/ir_rear`` sensor_msgs/Range           sensors: the ADC code's distance (IR curve), and the code
``/joint_states``           sensor_msgs/JointState      sensors: the encoders (hip left, hip right, tail)
``/truth/joint_states``     sensor_msgs/JointState      truth: every joint's angle and rate
``/truth``                  kangaroo.Truth              truth: pitch, COM, energy, stance
``/estimate``               kangaroo.Estimate           estimate: the EKF's pitch, rate, height, ... and health
``/command``                kangaroo.Command            command: volts, references, torques, phase
``/command/joint_states``   sensor_msgs/JointState      command: references (position), torques (effort)
``/qp``                     kangaroo.Qp                 qp: the pitch QP's result
``/events``                 foxglove.Log                events: kind and detail
==========================  ==========================  ==========================================================

Non-finite numbers are written as ``null`` (JSON has no NaN).
"""

from __future__ import annotations

import heapq
import json
import math
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
from mcap.writer import Writer

from kangaroo_pin import __version__
from kangaroo_pin.estimation.config import PitchEkfConfig
from kangaroo_pin.experiment.config import experiment_config_from_log_dict
from kangaroo_pin.experiment.sensor_record import READINGS, STAMP_COLUMNS
from kangaroo_pin.robot.conventions import ACTUATED_JOINTS, IR_SENSORS
from kangaroo_pin.robot.ir_sensor import ir_distance_from_code
from kangaroo_pin.robot.sensor_specs import SensorSpecs
from kangaroo_pin.runlog import RunLog

__all__ = ["export_mcap", "SCHEMAS", "TOPICS"]

_TIME = {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}}
_VEC3 = {"type": "object", "properties": {k: {"type": "number"} for k in "xyz"}}
_QUAT = {"type": "object", "properties": {k: {"type": "number"} for k in "xyzw"}}
_HEADER = {"type": "object", "properties": {"stamp": _TIME, "frame_id": {"type": "string"}}}
_NUMBERS = {"type": "array", "items": {"type": "number"}}


def _object(**properties: Any) -> dict[str, Any]:
    return {"type": "object", "properties": properties}


SCHEMAS: dict[str, dict[str, Any]] = {
    "foxglove.FrameTransform": _object(
        timestamp=_TIME,
        parent_frame_id={"type": "string"},
        child_frame_id={"type": "string"},
        translation=_VEC3,
        rotation=_QUAT,
    ),
    "foxglove.Log": _object(
        timestamp=_TIME,
        level={"type": "integer"},
        message={"type": "string"},
        name={"type": "string"},
        file={"type": "string"},
        line={"type": "integer"},
    ),
    "sensor_msgs/Imu": _object(
        header=_HEADER,
        orientation=_QUAT,
        orientation_covariance=_NUMBERS,
        angular_velocity=_VEC3,
        angular_velocity_covariance=_NUMBERS,
        linear_acceleration=_VEC3,
        linear_acceleration_covariance=_NUMBERS,
    ),
    "sensor_msgs/Range": _object(
        header=_HEADER,
        radiation_type={"type": "integer"},
        field_of_view={"type": "number"},
        min_range={"type": "number"},
        max_range={"type": "number"},
        range={"type": "number"},
        adc_code={"type": "integer"},
    ),
    "sensor_msgs/JointState": _object(
        header=_HEADER,
        name={"type": "array", "items": {"type": "string"}},
        position=_NUMBERS,
        velocity=_NUMBERS,
        effort=_NUMBERS,
    ),
}
"""The JSON schemas of the standard layouts (Foxglove's and the ROS messages' fields)."""


def _finite(x: Any) -> Any:
    """A JSON-safe number: None for NaN and infinities, Python types for numpy's."""
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    f = float(x)
    return f if math.isfinite(f) else None


def _stamp(t_s: float) -> dict[str, int]:
    ns = int(round(t_s * 1e9))
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _vec3(v: np.ndarray) -> dict[str, Any]:
    return {"x": _finite(v[0]), "y": _finite(v[1]), "z": _finite(v[2])}


def _flat(channel: dict[str, np.ndarray], k: int) -> dict[str, Any]:
    """Row ``k`` of a channel as a flat JSON object (arrays as lists, strings as they are)."""
    out: dict[str, Any] = {}
    for name, values in channel.items():
        v = values[k]
        if isinstance(v, str):
            out[name] = v
        elif np.ndim(v):
            out[name] = [_finite(x) for x in np.ravel(v)]
        else:
            out[name] = _finite(v)
    return out


# ---------------------------------------------------------------- one message per row, per topic
Messages = Iterator[tuple[float, dict[str, Any]]]


def _transform(t: float, child: str, x_m: float, z_m: float, pitch_rad: float) -> dict[str, Any]:
    """A foxglove.FrameTransform ``world`` -> ``child``: translation (x, 0, z) [m], a rotation about +y [rad]."""
    half = 0.5 * pitch_rad
    return {
        "timestamp": _stamp(t),
        "parent_frame_id": "world",
        "child_frame_id": child,
        "translation": {"x": _finite(x_m), "y": 0.0, "z": _finite(z_m)},
        "rotation": {"x": 0.0, "y": _finite(math.sin(half)), "z": 0.0, "w": _finite(math.cos(half))},
    }


def _tf(truth: dict[str, np.ndarray]) -> Messages:
    for t, q in zip(truth["t_s"], truth["q"]):
        yield float(t), _transform(float(t), "base_link", float(q[0]), float(q[1]), float(q[2]))


def _estimate_tf(est: dict[str, np.ndarray], truth: dict[str, np.ndarray]) -> Messages:
    """The estimated attitude as ``world`` -> ``base_link_estimated``, placed at the true position of that time (the
    EKF estimates no x): beside ``base_link`` in a 3D panel, the estimate's pitch error shows as a tilt."""
    k_truth = np.clip(np.searchsorted(truth["t_s"], est["t_s"], side="right") - 1, 0, len(truth["t_s"]) - 1)
    for t, pitch, k in zip(est["t_s"], est["pitch_rad"], k_truth):
        q = truth["q"][k]
        yield float(t), _transform(float(t), "base_link_estimated", float(q[0]), float(q[1]), float(pitch))


def _command_joints(cmd: dict[str, np.ndarray]) -> Messages:
    """The commands as a JointState of the actuated joints: the references as ``position`` [rad], the torques as
    ``effort`` [N m] (the hips share their reference and their mean torque)."""
    for k, t in enumerate(cmd["t_s"]):
        hip, tail = float(cmd["hip_ref_rad"][k]), float(cmd["tail_ref_rad"][k])
        hip_nm, tail_nm = float(cmd["hip_torque_nm"][k]), float(cmd["tail_torque_nm"][k])
        yield (
            float(t),
            {
                "header": {"stamp": _stamp(float(t)), "frame_id": ""},
                "name": list(ACTUATED_JOINTS),
                "position": [_finite(hip), _finite(hip), _finite(tail)],
                "velocity": [],
                "effort": [_finite(hip_nm), _finite(hip_nm), _finite(tail_nm)],
            },
        )


def _present(s: dict[str, np.ndarray], reading: str) -> np.ndarray:
    """The rows of the sensors channel that hold a ``reading`` (``imu``, ``ir_front``, ``ir_rear``, ``encoders``)."""
    return np.asarray(s["present"][:, READINGS.index(reading)], dtype=bool)


def _reading_t_s(s: dict[str, np.ndarray], reading: str, k: Any) -> float:
    """The stamp of row ``k``'s ``reading`` [s]."""
    return float(s["stamps_s"][k][STAMP_COLUMNS.index(reading)])


def _imu(s: dict[str, np.ndarray]) -> Messages:
    for k in np.flatnonzero(_present(s, "imu")):
        t = float(s["t_s"][k])
        yield (
            t,
            {
                "header": {"stamp": _stamp(_reading_t_s(s, "imu", k)), "frame_id": "imu"},
                "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
                "orientation_covariance": [-1.0] + [0.0] * 8,  # the ROS convention for "no orientation"
                "angular_velocity": _vec3(s["gyro_rad_per_s"][k]),
                "angular_velocity_covariance": [0.0] * 9,
                "linear_acceleration": _vec3(s["accel_m_per_s2"][k]),
                "linear_acceleration_covariance": [0.0] * 9,
            },
        )


def _ranges(s: dict[str, np.ndarray], name: str, specs: SensorSpecs) -> Messages:
    ir, adc = specs.ir, specs.adc
    column = IR_SENSORS.index(name)
    for k in np.flatnonzero(_present(s, name)):
        code = int(s["ir_adc_code"][k][column])
        yield (
            float(s["t_s"][k]),
            {
                "header": {"stamp": _stamp(_reading_t_s(s, name, k)), "frame_id": name},
                "radiation_type": 1,  # INFRARED
                "field_of_view": 0.0,
                "min_range": ir.range_min_m,
                "max_range": ir.range_max_m,
                "range": _finite(ir_distance_from_code(code, ir, adc)),
                "adc_code": code,
            },
        )


def _encoders(s: dict[str, np.ndarray]) -> Messages:
    names = list(ACTUATED_JOINTS)
    for k in np.flatnonzero(_present(s, "encoders")):
        yield (
            float(s["t_s"][k]),
            {
                "header": {"stamp": _stamp(_reading_t_s(s, "encoders", k)), "frame_id": ""},
                "name": names,
                "position": [_finite(x) for x in s["encoders_rad"][k]],
                "velocity": [],
                "effort": [],
            },
        )


def _truth_joints(truth: dict[str, np.ndarray], names: list[str]) -> Messages:
    for k, t in enumerate(truth["t_s"]):
        yield (
            float(t),
            {
                "header": {"stamp": _stamp(float(t)), "frame_id": ""},
                "name": names,
                "position": [float(x) for x in truth["q"][k][3:]],
                "velocity": [float(x) for x in truth["v"][k][3:]],
                "effort": [],
            },
        )


def _rows(channel: dict[str, np.ndarray], keep: tuple[str, ...] | None = None) -> Messages:
    fields = {k: v for k, v in channel.items() if keep is None or k in keep}
    for k, t in enumerate(channel["t_s"]):
        yield float(t), _flat(fields, k)


def _events(ev: dict[str, np.ndarray]) -> Messages:
    values = ev["value"] if "value" in ev else np.full(len(ev["t_s"]), np.nan)
    for t, kind, detail, value in zip(ev["t_s"], ev["kind"], ev["detail"], values):
        level = 4 if kind == "failure" else 2  # foxglove.Log levels: 2 INFO, 4 ERROR
        message = f"{kind}: {detail}" if detail else str(kind)
        if math.isfinite(value):
            message += f" (value {value:.6g})"
        yield (
            float(t),
            {
                "timestamp": _stamp(float(t)),
                "level": level,
                "message": message,
                "name": "kangaroo",
                "file": "",
                "line": 0,
            },
        )


TOPICS: tuple[str, ...] = (
    "/tf",
    "/estimate/tf",
    "/imu",
    "/ir_front",
    "/ir_rear",
    "/joint_states",
    "/truth/joint_states",
    "/truth",
    "/estimate",
    "/command",
    "/command/joint_states",
    "/qp",
    "/events",
)
"""Every topic an export may hold, in the order it writes them."""


def _sensor_specs(run: RunLog) -> SensorSpecs:
    """The IR curve and ADC the run's estimator used (the defaults for a log whose config cannot be read)."""
    try:
        cfg, _ = experiment_config_from_log_dict(run.config, run.format_version)
        return cfg.controller.ekf.sensors
    except Exception:  # an old or foreign config: the datasheet defaults convert the codes as well
        return PitchEkfConfig().sensors


def _topics(run: RunLog) -> list[tuple[str, str, Callable[[], Messages]]]:
    """(topic, schema name, message generator) for what the log holds."""
    ch = run.channels
    out: list[tuple[str, str, Callable[[], Messages]]] = []
    truth, s = ch.get("truth"), ch.get("sensors")
    est, cmd = ch.get("estimate"), ch.get("command")
    if truth is not None and "q" in truth:
        out.append(("/tf", "foxglove.FrameTransform", lambda: _tf(truth)))
        if est is not None and "pitch_rad" in est and len(truth["t_s"]):
            out.append(("/estimate/tf", "foxglove.FrameTransform", lambda: _estimate_tf(est, truth)))
    if s is not None:
        specs = _sensor_specs(run)
        out.append(("/imu", "sensor_msgs/Imu", lambda: _imu(s)))
        for name in IR_SENSORS:
            out.append((f"/{name}", "sensor_msgs/Range", lambda name=name: _ranges(s, name, specs)))  # type: ignore[misc]
        out.append(("/joint_states", "sensor_msgs/JointState", lambda: _encoders(s)))
    if truth is not None and "q" in truth and "v" in truth:
        names = list(run.provenance.get("joint_names") or [])
        if len(names) == truth["q"].shape[1] - 3:
            out.append(("/truth/joint_states", "sensor_msgs/JointState", lambda: _truth_joints(truth, names)))
        out.append(("/truth", "kangaroo.Truth", lambda: _rows(truth, _TRUTH_FIELDS)))
    for name, schema in (("estimate", "kangaroo.Estimate"), ("command", "kangaroo.Command"), ("qp", "kangaroo.Qp")):
        if name in ch:
            out.append((f"/{name}", schema, lambda c=ch[name]: _rows(c)))  # type: ignore[misc]
        if name == "command" and cmd is not None and {"hip_ref_rad", "tail_ref_rad", "hip_torque_nm"} <= set(cmd):
            out.append(("/command/joint_states", "sensor_msgs/JointState", lambda: _command_joints(cmd)))
    if "events" in ch:
        out.append(("/events", "foxglove.Log", lambda: _events(ch["events"])))
    return out


_TRUTH_FIELDS: tuple[str, ...] = ("t_s", "pitch_rad", "com_m", "contact_active", "in_stance", "energy_j")
"""The truth fields of the ``/truth`` topic (the pose is on ``/tf``, the joints on ``/truth/joint_states``)."""


def _own_schema(run: RunLog, channel: str) -> dict[str, Any]:
    """A flat JSON schema of a log channel's fields, with each field's unit as its description."""
    props: dict[str, Any] = {}
    for name, values in run.channels.get(channel, {}).items():
        if channel == "truth" and name not in _TRUTH_FIELDS:
            continue
        kind = "string" if values.dtype.kind in "OUS" else "boolean" if values.dtype.kind == "b" else "number"
        entry: dict[str, Any] = {"type": kind} if values.ndim == 1 else {"type": "array", "items": {"type": kind}}
        unit = run.unit(channel, name)
        if unit:
            entry["description"] = f"unit: {unit}"
        props[name] = entry
    return {"type": "object", "properties": props}


def export_mcap(run: RunLog, out: str | Path) -> dict[str, int]:
    """Write ``run`` (read with its channels) to the MCAP file ``out``; returns the messages written per topic.

    The messages of all topics are written in time order (a stable merge by ``t_s``); the log's config,
    summary and provenance go in MCAP metadata records (``config``, ``summary``, ``provenance``: JSON strings).
    """
    topics = _topics(run)
    counts: dict[str, int] = {}
    with open(out, "wb") as f:
        writer = Writer(f)
        writer.start(profile="", library=f"kangaroo-pin {__version__}")
        ids: dict[str, int] = {}
        for topic, schema_name, _ in topics:
            schema = SCHEMAS.get(schema_name) or _own_schema(run, schema_name.split(".")[1].lower())
            sid = writer.register_schema(name=schema_name, encoding="jsonschema", data=json.dumps(schema).encode())
            ids[topic] = writer.register_channel(topic=topic, message_encoding="json", schema_id=sid)
            counts[topic] = 0
        streams = [_tagged(i, topic, gen()) for i, (topic, _, gen) in enumerate(topics)]
        for t, _, topic, msg in _merge(streams):
            ns = int(round(t * 1e9))
            writer.add_message(ids[topic], log_time=ns, publish_time=ns, data=json.dumps(msg).encode())
            counts[topic] += 1
        for key, value in (("config", run.config), ("summary", run.summary), ("provenance", run.provenance)):
            writer.add_metadata(key, {"json": json.dumps(_json_safe(value), allow_nan=False, default=str)})
        writer.finish()
    return counts


def _tagged(index: int, topic: str, messages: Messages) -> Iterator[tuple[float, int, str, dict[str, Any]]]:
    """A topic's messages as (time, topic index, topic, message)."""
    for t, msg in messages:
        yield t, index, topic, msg


def _merge(streams: list[Iterator[tuple[float, int, str, dict[str, Any]]]]) -> Iterator[tuple[float, int, str, Any]]:
    """The streams' items in (time, stream) order (each stream is in time order)."""
    yield from heapq.merge(*streams, key=lambda item: (item[0], item[1]))


def _json_safe(obj: Any) -> Any:
    """``obj`` with non-finite floats as None (strict JSON)."""
    if isinstance(obj, dict):
        return {str(k): _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj
