"""``kangaroo export RUN --mcap OUT``: one topic per signal in standard schemas, read back with the mcap reader."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from kangaroo_pin.cli import main
from kangaroo_pin.experiment import ExperimentConfig, run_experiment
from kangaroo_pin.robot.ir_sensor import ir_distance_from_code
from kangaroo_pin.robot.sensor_specs import SensorSpecs
from kangaroo_pin.runlog import read_run_log

V2_FIXTURE = Path(__file__).parent / "data" / "runlog_v2.h5"


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("export") / "run"
    run_experiment(ExperimentConfig(strides=1, seed=2), out, progress=False)
    return out


def _read(path: Path) -> tuple[dict[str, list[tuple[int, dict]]], dict[str, str], dict[str, dict[str, str]]]:
    """Messages per topic as (log time [ns], decoded JSON), the schema name per topic, the metadata records."""
    topics: dict[str, list[tuple[int, dict]]] = {}
    schemas: dict[str, str] = {}
    with path.open("rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            assert schema is not None and schema.encoding == "jsonschema" and channel.message_encoding == "json"
            json.loads(schema.data)
            schemas[channel.topic] = schema.name
            topics.setdefault(channel.topic, []).append((message.log_time, json.loads(message.data)))
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    return topics, schemas, metadata


def test_the_export_reads_back_one_topic_per_signal(
    run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run.mcap"
    assert main(["export", str(run_dir), "--mcap", str(out), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["schema"] == "kangaroo.export/2" and report["size_bytes"] == out.stat().st_size
    topics, schemas, metadata = _read(out)
    run = read_run_log(run_dir)
    s, truth = run.channel("sensors"), run.channel("truth")
    assert schemas["/tf"] == "foxglove.FrameTransform" and schemas["/events"] == "foxglove.Log"
    assert schemas["/imu"] == "sensor_msgs/Imu" and schemas["/ir_front"] == "sensor_msgs/Range"
    assert schemas["/joint_states"] == schemas["/truth/joint_states"] == "sensor_msgs/JointState"
    counts = {t: len(m) for t, m in topics.items()}
    assert counts == report["n_messages_by_topic"]
    assert counts["/tf"] == counts["/truth"] == counts["/estimate"] == len(truth["t_s"])
    present = run.table("sensors")
    assert counts["/imu"] == int(present["present_imu"].sum())
    assert counts["/ir_front"] == int(present["present_ir_front"].sum())
    assert counts["/events"] == len(run.events()) and counts["/qp"] == len(run.channel("qp")["t_s"])
    # the pose: world -> base_link at the true x, z and a rotation of the true pitch about +y
    k = len(truth["t_s"]) // 2
    t_ns, tf = topics["/tf"][k]
    assert t_ns == round(truth["t_s"][k] * 1e9)
    assert (tf["parent_frame_id"], tf["child_frame_id"]) == ("world", "base_link")
    assert tf["translation"]["x"] == truth["q"][k][0] and tf["translation"]["z"] == truth["q"][k][1]
    r = tf["rotation"]
    assert 2 * math.atan2(r["y"], r["w"]) == pytest.approx(truth["q"][k][2], abs=1e-12) and r["x"] == r["z"] == 0.0
    # the raw samples: the IMU's values, the IR codes and their distances on the sensor's curve
    i = np.flatnonzero(present["present_imu"])[5]
    imu = topics["/imu"][5][1]
    assert imu["angular_velocity"]["y"] == s["gyro_rad_per_s"][i][1] and imu["orientation_covariance"][0] == -1.0
    j = np.flatnonzero(present["present_ir_front"])[3]
    ir = topics["/ir_front"][3][1]
    specs = SensorSpecs()
    assert ir["adc_code"] == s["ir_adc_code"][j][0] == present["ir_adc_code_ir_front"][j]
    assert ir["range"] == pytest.approx(ir_distance_from_code(int(ir["adc_code"]), specs.ir, specs.adc), rel=1e-12)
    assert topics["/joint_states"][0][1]["name"] == ["hip_left", "hip_right", "tail"]
    assert topics["/truth/joint_states"][0][1]["name"][0] == "hip_left"
    assert topics["/estimate"][k][1]["pitch_rad"] == run.channel("estimate")["pitch_rad"][k]
    # the estimate and the commands in standard schemas too: the estimated attitude at the true position, the
    # references and torques as a JointState of the actuated joints
    est, cmd = run.channel("estimate"), run.channel("command")
    assert schemas["/estimate/tf"] == "foxglove.FrameTransform"
    assert schemas["/command/joint_states"] == "sensor_msgs/JointState"
    assert counts["/estimate/tf"] == len(est["t_s"]) and counts["/command/joint_states"] == len(cmd["t_s"])
    etf = topics["/estimate/tf"][k][1]
    assert etf["child_frame_id"] == "base_link_estimated" and etf["translation"] == tf["translation"]
    er = etf["rotation"]
    assert 2 * math.atan2(er["y"], er["w"]) == pytest.approx(est["pitch_rad"][k], abs=1e-12)
    cj = topics["/command/joint_states"][k][1]
    assert cj["name"] == ["hip_left", "hip_right", "tail"]
    assert cj["position"] == [cmd["hip_ref_rad"][k], cmd["hip_ref_rad"][k], cmd["tail_ref_rad"][k]]
    assert cj["effort"] == [cmd["hip_torque_nm"][k], cmd["hip_torque_nm"][k], cmd["tail_torque_nm"][k]]
    assert any(m["level"] == 2 and m["message"].startswith("touchdown") for _, m in topics["/events"])
    # the run's config, summary and provenance as metadata
    assert json.loads(metadata["summary"]["json"])["strides_completed"] == run.summary["strides_completed"]  # type: ignore[index]
    assert json.loads(metadata["config"]["json"]) == run.config


def test_an_older_log_exports_what_it_has(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "old.mcap"
    assert main(["export", str(V2_FIXTURE), "--mcap", str(out)]) == 0
    assert "messages on" in capsys.readouterr().out
    topics, _, _ = _read(out)
    assert {"/tf", "/truth", "/estimate", "/command", "/events"} <= set(topics) and "/imu" not in topics
    times = [t for t, _ in topics["/tf"]]
    assert times == sorted(times) and len(times) == 21


def test_export_refuses_what_it_should(run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "x.mcap"
    out.write_bytes(b"")
    assert main(["export", str(run_dir), "--mcap", str(out)]) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert main(["export", str(run_dir), "--mcap", str(tmp_path / "x.json")]) == 2
    assert "must end in .mcap" in capsys.readouterr().err
    assert main(["export", str(run_dir), "--mcap", str(out), "--overwrite"]) == 0
    assert out.stat().st_size > 1000 and sorted(p.name for p in tmp_path.iterdir()) == ["x.mcap"]
