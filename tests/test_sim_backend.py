"""SimBackend: the Backend interface, reproducibility for a seed, zero-order hold, and the sensors' true
quantities computed from Pinocchio (gyro, specific force incl. impacts, IR ranges, joint angles)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kangaroo_pin.errors import ParameterError
from kangaroo_pin.model import load_robot
from kangaroo_pin.robot.backend import Backend
from kangaroo_pin.robot.samples import MotorCommand, SensorSample
from kangaroo_pin.sim.backend_sim import SimBackend, SimConfig
from kangaroo_pin.sim.initial import DropCondition, TouchdownCondition
from kangaroo_pin.sim.plant import PlantConfig


class RecordingSensors:
    """Stand-in suite: records the truth it is given and returns empty samples."""

    def __init__(self, config, rng):
        self.truths = []

    def sample(self, truth):
        self.truths.append(truth)
        return SensorSample(t_s=truth.t_s, imu=None, ir_front=None, ir_rear=None, encoders=None)


@pytest.fixture(scope="module")
def robot():
    return load_robot()


def _flatten(sample: SensorSample) -> list[float]:
    out = [sample.t_s]
    if sample.imu is not None:
        out += list(sample.imu.gyro_rad_per_s) + list(sample.imu.accel_m_per_s2)
    for ir in (sample.ir_front, sample.ir_rear):
        out += [ir.adc_code] if ir is not None else [-1]
    if sample.encoders is not None:
        e = sample.encoders
        out += [e.hip_left_rad, e.hip_right_rad, e.tail_rad]
    return out


def _episode(robot, seed, n=100):
    backend = SimBackend(robot=robot)
    out = [_flatten(backend.reset(seed))]
    for _ in range(n):
        out.append(_flatten(backend.step(MotorCommand(hip_left_v=3.0, hip_right_v=3.0, tail_v=-2.0))))
    return out, backend


def test_is_a_backend_with_the_robot_rate(robot):
    backend = SimBackend(robot=robot)
    assert isinstance(backend, Backend)
    assert backend.control_period_s == pytest.approx(0.002)
    s0 = backend.reset(seed=1)
    s1 = backend.step(MotorCommand())
    assert s0.t_s == 0.0 and s1.t_s == pytest.approx(0.002)
    assert backend.plant.steps == 4  # 2 ms / 0.5 ms physics steps


def test_reproducible_for_a_seed(robot):
    a, ba = _episode(robot, seed=42)
    b, bb = _episode(robot, seed=42)
    c, _ = _episode(robot, seed=43)
    assert a == b
    assert np.array_equal(ba.truth.q, bb.truth.q)
    assert a != c  # sensor noise differs ...
    assert np.array_equal(ba.truth.q, _episode(robot, seed=43)[1].truth.q)  # ... the physics does not


def test_zero_order_hold(robot):
    backend = SimBackend(robot=robot, sensor_suite_factory=RecordingSensors)
    backend.reset(seed=0)
    cmd = MotorCommand(hip_left_v=5.0, hip_right_v=-5.0, tail_v=1.0)
    backend.step(cmd)
    assert np.array_equal(backend.plant.volts, cmd.as_array())
    assert np.array_equal(backend.truth.voltages_v, cmd.as_array())
    with pytest.raises(ParameterError, match="whole multiple"):
        SimConfig(plant=PlantConfig(dt_s=0.0007))  # the control period must be a whole number of steps


def test_sensor_truth_in_flight_and_at_impact(robot):
    cfg = SimConfig(plant=PlantConfig(motors_enabled=False), initial=TouchdownCondition(time_before_s=0.05))
    backend = SimBackend(cfg, robot=robot, sensor_suite_factory=RecordingSensors)
    backend.reset(seed=0)
    suite = backend._suite
    g = robot.params.gravity_m_per_s2
    assert suite.truths[0].specific_force_true_m_per_s2 == pytest.approx([0.0, 0.0, g], abs=1e-9)  # first tick
    for _ in range(20):  # 40 ms of ballistic flight: free fall reads zero specific force
        backend.step(MotorCommand())
        tr = suite.truths[-1]
        assert np.abs(tr.specific_force_true_m_per_s2).max() < 1e-6
        assert tr.gyro_true_rad_per_s == pytest.approx([0.0, backend.plant.v[2], 0.0], abs=1e-12)
        assert tr.joint_angles_rad["tail"] == backend.plant.q[robot.q_index("tail")]
        # level body: the IR beams point straight down from the body's bottom face
        bottom = backend.plant.q[1] - 0.5 * robot.params.body_height_m
        assert tr.ir_range_true_m["ir_front"] == pytest.approx(bottom, abs=1e-9)
    peak = 0.0
    for _ in range(60):  # touchdown and stance: the impact shows up in the accelerometer
        backend.step(MotorCommand())
        peak = max(peak, float(np.linalg.norm(suite.truths[-1].specific_force_true_m_per_s2)))
    assert peak > 2.0 * g


def test_ir_range_at_pitch_and_out_of_range(robot):
    pitch = 0.2
    cfg = SimConfig(initial=DropCondition(height_m=0.3, pitch_rad=pitch), ir_max_range_m=2.0)
    backend = SimBackend(cfg, robot=robot, sensor_suite_factory=RecordingSensors)
    backend.reset(seed=0)
    tr = backend._suite.truths[0]
    P = backend.plant.frame_placement("ir_rear")
    assert tr.ir_range_true_m["ir_rear"] == pytest.approx(P.translation[2] / math.cos(pitch), rel=1e-9)
    high = SimBackend(
        SimConfig(initial=DropCondition(height_m=3.0)), robot=robot, sensor_suite_factory=RecordingSensors
    )
    high.reset(seed=0)
    assert math.isinf(high._suite.truths[0].ir_range_true_m["ir_front"])


def test_real_sensor_suite_produces_readings(robot):
    backend = SimBackend(robot=robot)
    samples = [backend.reset(seed=5)] + [backend.step(MotorCommand()) for _ in range(30)]
    assert any(s.imu is not None for s in samples)
    assert any(s.ir_front is not None for s in samples)
    enc = [s.encoders for s in samples if s.encoders is not None]
    assert enc and abs(enc[-1].tail_rad - backend.plant.q[robot.q_index("tail")]) < 1e-3


def test_truth_state_is_the_plants_state(robot):
    backend = SimBackend(robot=robot, sensor_suite_factory=RecordingSensors)
    backend.reset(seed=0)
    for _ in range(40):  # into the stance: a leg's arc is on the ground
        backend.step(MotorCommand())
    s = backend.truth_state()
    plant = backend.plant
    assert s.t_s == plant.t and np.array_equal(s.q, plant.q) and np.array_equal(s.v, plant.v)
    assert (s.x_m, s.z_m, s.pitch_rad, s.vx_m_per_s) == (plant.q[0], plant.q[1], plant.q[2], plant.v[0])
    assert np.array_equal(s.contact_active, plant.contact_active) and s.contact_active[:2].any()
    assert backend.contact_names == (
        "arc_left",
        "arc_right",
        "body_front_bottom",
        "body_rear_bottom",
        "body_front_top",
        "body_rear_top",
        "tail_tip",
    )
    s.q[0] += 1.0  # a copy: the plant is not changed through it
    assert plant.q[0] != s.q[0]
    d = backend.truth_detail()
    full = backend.truth
    assert np.array_equal(d.com_m, full.com_m) and np.array_equal(d.contact_points_m, full.contact_points_m)
    assert d.energy_j == full.energy_j


def test_apply_impulse_changes_the_momentum_by_the_impulse(robot):
    """A push at the IMU changes the whole robot's linear momentum (x, z) by exactly the impulse (free base)."""
    import pinocchio as pin

    cfg = SimConfig(initial=DropCondition(height_m=0.5))
    backend = SimBackend(cfg, robot=robot, sensor_suite_factory=RecordingSensors)
    backend.reset(seed=0)
    plant = backend.plant
    m, d = plant.model, plant.data

    def momentum():
        pin.centerOfMass(m, d, plant.q, plant.v)
        return robot.total_mass_kg * np.array(d.vcom[0])

    before = momentum()
    p = np.array([0.4, 0.0, -0.3])
    backend.apply_impulse(p)
    assert momentum() - before == pytest.approx(p, abs=1e-9)
    with pytest.raises(ParameterError, match="finite 3-vector"):
        backend.apply_impulse(np.array([np.nan, 0.0, 0.0]))
