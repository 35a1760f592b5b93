"""The randomized plant: the draw (from the seed, within the documented ranges, recorded in the log), the plant it
builds (robot model, drives, ground, sensor mounting), each field on its own with its range checked, and the
truth-side sensor mounting of the backend."""

from __future__ import annotations

import math
from dataclasses import fields, replace

import numpy as np
import pinocchio as pin
import pytest

from kangaroo_pin.cli import build_parser
from kangaroo_pin.commands.run import experiment_config_from_args
from kangaroo_pin.config_io import apply_overrides, from_dict, to_dict
from kangaroo_pin.errors import ConfigError, ParameterError
from kangaroo_pin.experiment import ExperimentConfig, PlantSetup, build_experiment, run_experiment
from kangaroo_pin.experiment.config import PLANT_SETUP_RANGES
from kangaroo_pin.experiment.randomize import RANDOMIZED_RANGES, draw_plant, randomized_config
from kangaroo_pin.experiment.setup import plant_config, plant_params, plant_robot, sensor_mounting, terrain
from kangaroo_pin.model import load_robot
from kangaroo_pin.params import RobotParams
from kangaroo_pin.robot.drives import HIP_MOTOR
from kangaroo_pin.robot.samples import MotorCommand
from kangaroo_pin.runlog import read_run_log
from kangaroo_pin.sim.backend_sim import SensorMounting, SimBackend, SimConfig
from kangaroo_pin.sim.initial import DropCondition
from kangaroo_pin.sim.plant import ground_stiffness_n_per_m
from kangaroo_pin.sim.terrain import FlatGround, SumOfSinesGround


# ---------------------------------------------------------------- the draw
def test_draws_are_the_seeds_and_cover_their_ranges():
    draws = [draw_plant(seed) for seed in range(300)]
    assert draw_plant(7) == draws[7] and draws[7] != draws[8]
    for r in RANDOMIZED_RANGES:
        x = np.array([getattr(p, r.field) for p, _ in draws])
        assert np.all((x >= r.low) & (x <= r.high)), r.field
        width = r.high - r.low
        assert x.min() < r.low + 0.03 * width and x.max() > r.high - 0.03 * width, r.field  # uniform over it
    impulses = np.array([d.push_impulse_ns for _, d in draws])
    assert impulses.min() < 0.05 and impulses.max() > 0.95 and impulses.max() <= 1.0
    assert all(d.pushes and d.sensor_faults for _, d in draws)


def test_randomized_ranges_are_the_issues_list_and_inside_the_valid_ranges():
    got = {r.field: (round(r.low * r.shown, 6), round(r.high * r.shown, 6)) for r in RANDOMIZED_RANGES}
    assert got["body_mass_scale"] == (0.85, 1.15) and got["leg_stiffness_scale"] == (0.8, 1.2)
    assert got["body_com_offset_x_m"] == (-10.0, 10.0) and got["tail_mass_scale"] == (0.9, 1.1)
    assert got["spring_damping_scale"] == (0.5, 3.0) and got["gear_efficiency"] == (0.6, 0.8)
    assert got["motor_resistance_scale"] == (0.85, 1.15) and got["motor_torque_constant_scale"] == (0.9, 1.1)
    assert got["friction_coefficient"] == (0.5, 1.0) and got["terrain_amplitude_m"] == (0.0, 10.0)
    assert got["terrain_slope_rad"] == (-3.0, 3.0) and got["ground_sinkage_m"] == (0.0, 15.0)
    assert got["imu_misalignment_rad"] == (-1.0, 1.0) and got["ir_rear_offset_z_m"] == (-5.0, 5.0)
    assert got["sensor_latency_s"] == (0.0, 4.0)
    valid = {name: (lo, hi) for name, lo, hi, _ in PLANT_SETUP_RANGES}
    assert set(valid) == {f.name for f in fields(PlantSetup)}
    for r in RANDOMIZED_RANGES:
        assert valid[r.field][0] <= r.low < r.high <= valid[r.field][1], r.field


def test_build_experiment_runs_the_draw_and_the_controller_keeps_its_model():
    cfg = ExperimentConfig(seed=5, strides=2, randomize=True)
    exp = build_experiment(cfg)
    plant, dist = draw_plant(5)
    assert exp.config.plant == plant and exp.config.disturbances == dist and exp.config.randomize
    assert exp.config.controller == cfg.controller
    assert exp.pushes is not None and exp.pushes.impulse_ns == dist.push_impulse_ns
    backend = exp.backend
    assert isinstance(backend, SimBackend)
    base = RobotParams()
    assert backend.robot.params.body_mass_kg == pytest.approx(base.body_mass_kg * plant.body_mass_scale)
    assert backend.plant.config.friction_coefficient == plant.friction_coefficient
    assert backend.config.mounting == sensor_mounting(plant)
    assert randomized_config(exp.config) == exp.config  # the stored draw draws itself again


def test_the_log_records_the_draw(tmp_path):
    result = run_experiment(ExperimentConfig(seed=3, strides=1, randomize=True), tmp_path / "run", progress=False)
    assert result.strides_completed <= 1
    stored = from_dict(ExperimentConfig, read_run_log(tmp_path / "run").config)
    assert (stored.plant, stored.disturbances) == draw_plant(3) and stored.randomize


def test_cli_flag_and_a_sweep_field_set_it():
    args = build_parser().parse_args(["run", "--randomize", "--seed", "4"])
    assert experiment_config_from_args(args).randomize
    assert apply_overrides(ExperimentConfig(), {"randomize": True}).randomize
    assert not experiment_config_from_args(build_parser().parse_args(["run"])).randomize


# ---------------------------------------------------------------- each field on its own
@pytest.mark.parametrize(
    ("name", "bad"),
    [
        ("gear_efficiency", 0.2),
        ("friction_coefficient", 0.05),
        ("ground_sinkage_m", 0.06),
        ("terrain_slope_rad", 0.2),
        ("sensor_latency_s", -0.001),
        ("ir_front_offset_z_m", 0.03),
        ("body_com_offset_x_m", 0.1),
        ("spring_damping_scale", 11.0),
    ],
)
def test_each_field_checks_its_range(name, bad):
    with pytest.raises(ParameterError, match=f"{name} = .* outside its valid range"):
        PlantSetup(**{name: bad})
    with pytest.raises(ConfigError, match=f"plant: {name}"):
        apply_overrides(ExperimentConfig(), {f"plant.{name}": bad})


def test_default_setup_is_the_shipped_plant():
    setup = PlantSetup()
    assert plant_params(setup) == RobotParams()
    assert plant_robot(setup).urdf_path == load_robot().urdf_path
    cfg = plant_config(setup)
    assert cfg.hip_motor is HIP_MOTOR and cfg.ground_sinkage_m == 0.0 and cfg.friction_coefficient == 0.8
    assert isinstance(terrain(setup, 0), FlatGround)
    assert sensor_mounting(setup).is_nominal
    assert from_dict(ExperimentConfig, to_dict(ExperimentConfig())) == ExperimentConfig()


def test_mass_com_and_tail_go_through_the_robot_model():
    """Body mass, body COM offset and tail mass change the Pinocchio model's inertias (from the URDF), nothing
    else: the whole robot's mass and COM move by exactly what the changes put there."""
    setup = PlantSetup(body_mass_scale=1.1, body_com_offset_x_m=0.01, body_com_offset_z_m=-0.005, tail_mass_scale=0.9)
    nominal, plant = load_robot(), plant_robot(setup)
    q = nominal.nominal_configuration(z=0.3)
    base = RobotParams()
    m0, m1 = pin.computeTotalMass(nominal.model), pin.computeTotalMass(plant.model)
    assert m1 - m0 == pytest.approx(0.1 * base.body_mass_kg - 0.1 * base.tail_mass_kg, abs=1e-9)
    body0 = nominal.model.inertias[1]
    body1 = plant.model.inertias[1]
    assert body1.mass == pytest.approx(1.1 * body0.mass)
    assert np.array(body1.lever) - np.array(body0.lever) == pytest.approx([0.01, 0.0, -0.005], abs=1e-9)
    tail = nominal.joint_id("tail")
    assert plant.model.inertias[tail].mass == pytest.approx(0.9 * nominal.model.inertias[tail].mass)
    d0, d1 = nominal.model.createData(), plant.model.createData()
    c0 = pin.centerOfMass(nominal.model, d0, q)
    c1 = pin.centerOfMass(plant.model, d1, q)
    assert not np.allclose(c0, c1)
    for joint in ("hip_left", "spring_left"):
        assert plant.model.inertias[nominal.joint_id(joint)] == nominal.model.inertias[nominal.joint_id(joint)]


def test_drives_friction_and_ground_reach_the_plant():
    setup = PlantSetup(
        motor_resistance_scale=1.1,
        motor_torque_constant_scale=0.95,
        gear_efficiency=0.65,
        friction_coefficient=0.6,
        ground_sinkage_m=0.01,
        ground_damping_ratio=0.3,
        terrain_slope_rad=math.radians(2.0),
        spring_damping_scale=3.0,
        leg_stiffness_scale=0.8,
    )
    cfg = plant_config(setup)
    for motor in (cfg.hip_motor, cfg.tail_motor):
        assert motor.terminal_resistance_ohm == pytest.approx(1.1 * HIP_MOTOR.terminal_resistance_ohm)
        assert motor.torque_constant_nm_per_a == pytest.approx(0.95 * HIP_MOTOR.torque_constant_nm_per_a)
        assert motor.gear_efficiency == 0.65
    assert (cfg.friction_coefficient, cfg.ground_sinkage_m, cfg.ground_damping_ratio) == (0.6, 0.01, 0.3)
    ground = terrain(setup, 0)
    assert isinstance(ground, SumOfSinesGround) and ground.slope_rad == setup.terrain_slope_rad
    assert ground.slope(5.0) == pytest.approx(math.tan(math.radians(2.0)))  # amplitude 0: the incline alone
    p = plant_params(setup)
    assert p.spring_damping_nms_per_rad == pytest.approx(3.0 * RobotParams().spring_damping_nms_per_rad)
    assert p.spring_stiffness_nm_per_rad == pytest.approx(0.8 * RobotParams().spring_stiffness_nm_per_rad)
    exp = build_experiment(ExperimentConfig(plant=setup))
    plant = exp.backend.plant  # type: ignore[attr-defined]
    assert plant.step_scalars.ground_stiffness_n_per_m == ground_stiffness_n_per_m(plant.model, cfg) > 0


# ---------------------------------------------------------------- the backend's sensor mounting (truth side)
def _ticks(mounting: SensorMounting, n: int = 40) -> list:
    backend = SimBackend(SimConfig(initial=DropCondition(height_m=0.05), mounting=mounting, keep_truth_log=False))
    backend.reset(seed=0)
    out = [backend.sensor_truth]  # the reset's reading: at rest, acceleration 0
    for _ in range(n):
        backend.step(MotorCommand(hip_left_v=3.0, hip_right_v=3.0, tail_v=-2.0))
        out.append(backend.sensor_truth)
    return out


def test_misaligned_imu_reads_in_its_rotated_axes():
    a = math.radians(1.0)
    nominal, mounted = _ticks(SensorMounting()), _ticks(SensorMounting(imu_pitch_misalignment_rad=a))
    R = np.array([[math.cos(a), 0.0, math.sin(a)], [0.0, 1.0, 0.0], [-math.sin(a), 0.0, math.cos(a)]])
    for t0, t1 in zip(nominal, mounted):
        assert t1.gyro_true_rad_per_s == pytest.approx(R.T @ t0.gyro_true_rad_per_s, abs=1e-12)
        assert t1.specific_force_true_m_per_s2 == pytest.approx(R.T @ t0.specific_force_true_m_per_s2, abs=1e-9)
        assert t1.ir_range_true_m == t0.ir_range_true_m
    f = mounted[0].specific_force_true_m_per_s2  # at rest before the drop: gravity seen 1 deg off the z axis
    assert math.atan2(-f[0], f[2]) == pytest.approx(a, abs=1e-12)


def test_displaced_ir_sensor_casts_its_beam_from_there():
    """Raised 5 mm (body z) on a level body, a downward-looking beam reads 5 mm / cos(tilt) longer."""
    dz = 0.005
    nominal = _ticks(SensorMounting(), 2)
    mounted = _ticks(SensorMounting(ir_offsets_m=(("ir_front", 0.0, dz),)), 2)
    robot = load_robot()
    q = DropCondition(height_m=0.05).state(robot)[0]
    plant_data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, plant_data, q)
    beam = plant_data.oMf[robot.frame_id("ir_front")].rotation[:, 0]
    t0, t1 = nominal[0], mounted[0]
    assert beam[2] < -0.5  # looking down
    assert t1.ir_range_true_m["ir_front"] - t0.ir_range_true_m["ir_front"] == pytest.approx(dz / -beam[2], rel=0.05)
    assert t1.ir_range_true_m["ir_rear"] == t0.ir_range_true_m["ir_rear"]


@pytest.mark.parametrize("ticks", [1, 2])
def test_latency_hands_the_readings_of_that_long_ago(ticks):
    """An extra latency of whole control periods: the IMU and IR readings are those of as many ticks before (the
    reset's its own; until the episode is that old, its first tick's), the joint angles and the time current."""
    nominal = _ticks(SensorMounting())
    delayed = _ticks(SensorMounting(latency_s=0.002 * ticks))
    for k in range(len(nominal)):
        j = 0 if k == 0 else max(k - ticks, 1)
        assert np.array_equal(delayed[k].gyro_true_rad_per_s, nominal[j].gyro_true_rad_per_s)
        assert np.array_equal(delayed[k].specific_force_true_m_per_s2, nominal[j].specific_force_true_m_per_s2)
        assert delayed[k].ir_range_true_m == nominal[j].ir_range_true_m
        assert delayed[k].joint_angles_rad == nominal[k].joint_angles_rad and delayed[k].t_s == nominal[k].t_s
    assert abs(delayed[1].specific_force_true_m_per_s2[2]) < 3.0  # falling: near 0 g, not the reset's 9.81 m/s^2


def test_half_a_period_of_latency_reads_between_the_ticks():
    nominal = _ticks(SensorMounting())
    delayed = _ticks(SensorMounting(latency_s=0.001))
    g0 = np.array([t.gyro_true_rad_per_s[1] for t in nominal])
    g1 = np.array([t.gyro_true_rad_per_s[1] for t in delayed])
    k = np.arange(5, len(g0))
    lo, hi = np.minimum(g0[k - 1], g0[k]), np.maximum(g0[k - 1], g0[k])
    spread = np.abs(g0[k] - g0[k - 1])
    assert np.mean((g1[k] >= lo - 0.05 * spread) & (g1[k] <= hi + 0.05 * spread)) > 0.9
    assert not np.array_equal(g1[k], g0[k]) and not np.array_equal(g1[k], g0[k - 1])


def test_mounting_checks_its_ranges():
    with pytest.raises(ParameterError, match="ir_offsets_m names 'ir_side'"):
        SensorMounting(ir_offsets_m=(("ir_side", 0.0, 0.0),))
    with pytest.raises(ParameterError, match="latency_s"):
        SensorMounting(latency_s=0.1)
    assert replace(SensorMounting(), latency_s=0.001).latency_s == 0.001
