"""Complete, self-describing run logs: the sensors channel, provenance, units and columns, compression, tables and
DataFrames, and logs of the previous format still read."""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import h5py
import numpy as np
import pytest

from kangaroo_pin.experiment import ExperimentConfig, run_experiment
from kangaroo_pin.experiment.config import PlantSetup, experiment_config_from_log_dict
from kangaroo_pin.experiment.sensor_record import sensor_record, sensor_samples
from kangaroo_pin.experiment.setup import terrain
from kangaroo_pin.model import default_urdf_path
from kangaroo_pin.robot.samples import EncoderSample, ImuSample, IrSample, SensorSample
from kangaroo_pin.runlog import FORMAT_VERSION, RunLogWriter, compress_log, read_run_log
from kangaroo_pin.runlog_columns import flat_columns, unit_from_name

V2_FIXTURE = Path(__file__).parent / "data" / "runlog_v2.h5"
"""A one-stride closed-loop run (seed 1, every 10th tick) written by the format-2 writer (commit f408b8c)."""


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("complete") / "run"
    cfg = ExperimentConfig(strides=2, seed=3, plant=PlantSetup(terrain_amplitude_m=0.004))
    run_experiment(cfg, out, progress=False)
    return out


def test_the_sensors_channel_holds_every_sample_the_controller_received(run_dir: Path) -> None:
    run = read_run_log(run_dir)
    s, truth = run.channel("sensors"), run.channel("truth")
    # one row per tick (log_every_ticks 1: the truth's rows are the states after each tick's step, 2 ms later)
    assert len(s["t_s"]) == len(truth["t_s"]) > 300
    np.testing.assert_allclose(truth["t_s"] - s["t_s"], 0.002, atol=1e-12)
    table = run.table("sensors")  # the columns by name: present_imu, stamps_s_ir_front, ir_adc_code_ir_rear, ...
    assert table["present_imu"].all() and table["present_encoders"].all()
    # the IR sensors run slower than the 500 Hz loop: readings on some ticks only, ADC codes in 12 bits
    for name in ("ir_front", "ir_rear"):
        present = table[f"present_{name}"]
        assert 0.05 < present.mean() < 0.9
        codes = table[f"ir_adc_code_{name}"]
        assert ((codes[present] >= 0) & (codes[present] <= 4095)).all() and (codes[~present] == -1).all()
        assert np.isnan(table[f"stamps_s_{name}"][~present]).all()
    # at rest on the first tick the accelerometer reads about +1 g on z
    assert s["accel_m_per_s2"][0, 2] == pytest.approx(9.81, abs=0.5)


def test_a_sensor_record_rebuilds_the_sample_exactly() -> None:
    full = SensorSample(
        0.124,
        ImuSample(0.1235, np.array([0.1, -0.2, 1e-300]), np.array([0.0, 9.81, math.nan])),
        IrSample(0.120, 2047, "ir_front"),
        IrSample(0.121, 0, "ir_rear"),
        EncoderSample(0.124, -0.55, -0.56, 0.78),
    )
    empty = SensorSample(math.nan, None, None, None, None)
    rows = [sensor_record(0.124, full), sensor_record(0.126, empty)]
    channel = {k: np.array([r[k] for r in rows]) for k in rows[0]}
    got = sensor_samples(channel)
    e = got[1]
    assert math.isnan(e.t_s) and (e.imu, e.ir_front, e.ir_rear, e.encoders) == (None, None, None, None)
    g = got[0]
    assert (g.t_s, g.ir_front, g.ir_rear, g.encoders) == (full.t_s, full.ir_front, full.ir_rear, full.encoders)
    assert g.imu is not None and g.imu.t_s == full.imu.t_s  # type: ignore[union-attr]
    np.testing.assert_array_equal(g.imu.gyro_rad_per_s, full.imu.gyro_rad_per_s)  # type: ignore[union-attr]
    np.testing.assert_array_equal(g.imu.accel_m_per_s2, full.imu.accel_m_per_s2)  # type: ignore[union-attr]


def test_the_log_says_what_the_run_was_made_with(run_dir: Path) -> None:
    run = read_run_log(run_dir, channels=False)
    assert run.format_version == FORMAT_VERSION == 3
    p = run.provenance
    assert p["software_version"] == run.software_version
    assert len(p["git_commit"]) in (0, 40)  # a git checkout's HEAD, or "" for an installed package
    shipped = hashlib.sha256(default_urdf_path().read_bytes()).hexdigest()
    assert p["urdf_sha256"] == p["controller_model"]["urdf_sha256"] == shipped
    assert {"python", "pin", "numpy", "h5py"} <= set(p["versions"])
    assert p["control_period_s"] == 0.002 and p["contact_names"][:2] == ["arc_left", "arc_right"]
    # the terrain's definition is the ground the run had: the same sines as the setup builds from the seed
    cfg, _ = experiment_config_from_log_dict(run.config, run.format_version)
    ground = terrain(cfg.plant, cfg.seed)
    t = p["terrain"]
    assert t["type"] == "SumOfSinesGround" and t["amplitude_m"] == pytest.approx(0.004 / 3)
    assert t["phases_rad"] == list(ground.phases_rad)  # type: ignore[attr-defined]
    with h5py.File(run.path, "r") as f:
        assert f.attrs["git_commit"] == p["git_commit"]


def test_fields_carry_units_and_column_names(run_dir: Path) -> None:
    run = read_run_log(run_dir)
    q = run.field_attrs["truth"]["q"]
    assert q["columns"][:3] == ["x_m", "z_m", "pitch_rad"] and q["column_units"][:3] == ["m", "m", "rad"]
    assert len(q["columns"]) == run.channel("truth")["q"].shape[1] == 8
    assert run.unit("truth", "pitch_rad") == "rad" and run.unit("estimate", "pitch_rate_rad_per_s") == "rad/s"
    assert run.unit("command", "volts") == "V" and run.unit("command", "hip_torque_nm") == "N m"
    assert run.unit("sensors", "ir_adc_code") == "" and run.unit("sensors", "accel_m_per_s2") == "m/s^2"
    table = run.table("truth")
    assert "q_pitch_rad" in table and "contact_points_m_arc_left_z" in table and "contact_active_tail_tip" in table
    np.testing.assert_array_equal(table["q_pitch_rad"], run.channel("truth")["q"][:, 2])
    points = run.channel("truth")["contact_points_m"]
    np.testing.assert_array_equal(table["contact_points_m_tail_tip_x"], points[:, 6, 0])


def test_to_dataframe_gives_one_column_per_element(run_dir: Path) -> None:
    run = read_run_log(run_dir)
    for name in ("truth", "sensors", "estimate", "command", "qp", "events"):
        df = run.to_dataframe(name)
        assert len(df) == len(run.channel(name)["t_s"]) and "t_s" in df.columns
    df = run.to_dataframe("sensors")
    assert list(df.columns[:3]) == ["t_s", "stamps_s_sample", "stamps_s_imu"]
    assert "encoders_rad_tail" in df.columns and df["gyro_rad_per_s_y"].dtype == np.float64
    assert {"touchdown", "liftoff", "detected_touchdown"} <= set(run.to_dataframe("events")["kind"])


def test_the_closed_log_is_compressed_and_reads_the_same(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    rows = [{"t_s": 0.002 * i, "q": np.round(rng.normal(size=8), 3), "flag": i % 7 == 0, "n": i} for i in range(3000)]
    paths = {}
    for level in (None, 4):
        paths[level] = tmp_path / f"{level}.h5"
        with RunLogWriter(paths[level], {"x": 1}, compression_level=level, chunk_rows=256) as w:
            for r in rows:
                w.append("truth", r)
            w.event(0.5, "touchdown", "truth")
    with h5py.File(paths[4], "r") as f:
        ds = f["channels/truth/q"]
        assert ds.compression == "gzip" and ds.shuffle and ds.shape == (3000, 8)
    assert paths[4].stat().st_size < 0.8 * paths[None].stat().st_size
    a, b = read_run_log(paths[None]), read_run_log(paths[4])
    for name in a.channels:
        for k in a.channels[name]:
            np.testing.assert_array_equal(a.channels[name][k], b.channels[name][k])
    assert (a.status, a.config) == (b.status, b.config) == ("complete", {"x": 1})
    # compressing again keeps the data; only the hidden temporary file is ever beside the log
    assert compress_log(paths[4], 9) and sorted(p.name for p in tmp_path.iterdir()) == ["4.h5", "None.h5"]
    np.testing.assert_array_equal(read_run_log(paths[4]).channels["truth"]["n"], np.arange(3000))


def test_a_format_2_log_still_reads() -> None:
    run = read_run_log(V2_FIXTURE)
    assert run.format_version == 2 and run.status == "complete" and run.provenance == {}
    cfg, note = experiment_config_from_log_dict(run.config, run.format_version)
    assert (cfg.seed, cfg.strides, cfg.log_every_ticks, note) == (1, 1, 10, "")
    assert run.summary is not None and run.summary["strides_completed"] == 1
    assert set(run.channels) == {"truth", "estimate", "command", "qp", "events"}  # no sensors channel then
    assert run.unit("truth", "pitch_rad") == "rad"  # from the name, where the old log has no attribute
    df = run.to_dataframe("truth")
    assert len(df) == 21 and "q_2" in df.columns  # old logs: array columns by index


def test_units_and_columns_from_names() -> None:
    assert [unit_from_name(n) for n in ("t_s", "pitch_rad", "tail_acc_rad_per_s2", "energy_j", "health")] == [
        "s",
        "rad",
        "rad/s^2",
        "J",
        "",
    ]
    names = flat_columns("p", (2, 3), {"columns": [["a", "b"], ["x", "y", "z"]]})
    assert names[:4] == ["p_a_x", "p_a_y", "p_a_z", "p_b_x"]
    assert flat_columns("v", (3,), {"columns": ["a", "b"]}) == ["v_0", "v_1", "v_2"]  # names that do not fit: indices


def test_events_carry_their_numbers_as_values(run_dir: Path) -> None:
    run = read_run_log(run_dir)
    detected = [(t, v) for t, kind, detail, v in run.event_values() if kind == "detected_touchdown"]
    assert detected and all(
        detail == "controller" for _, kind, detail, _ in run.event_values() if kind == "detected_touchdown"
    )
    for t, estimated in detected:  # a detection is confirmed after the moment it estimates, within a stance
        assert t - 0.15 < estimated <= t
    assert all(math.isnan(v) for _, kind, _, v in run.event_values() if kind == "touchdown")
    old = read_run_log(V2_FIXTURE)
    assert len(old.event_values()) == len(old.events()) and all(math.isnan(v) for *_, v in old.event_values())
