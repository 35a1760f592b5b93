"""Faults of the simulation itself: non-finite or runaway states stop the run with an error naming the time, the
state and the likely cause; what was logged up to then is kept."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from kangaroo_pin.errors import ParameterError, SimulationError
from kangaroo_pin.model import load_robot
from kangaroo_pin.robot.samples import MotorCommand, SensorSample
from kangaroo_pin.sim.backend_sim import SimBackend, SimConfig
from kangaroo_pin.sim.plant import Plant, PlantConfig, PlantDiverged
from kangaroo_pin.sim.terrain import HeightProfile


class IdealSensors:
    """Stand-in sensor suite (the real one is tested in its own module): passes the truth through."""

    def __init__(self, config, rng):
        self.rng = rng

    def sample(self, truth):
        return SensorSample(t_s=truth.t_s, imu=None, ir_front=None, ir_rear=None, encoders=None)


@pytest.fixture(scope="module")
def robot():
    return load_robot()


def test_runaway_from_a_too_stiff_spring_names_time_state_and_cause(robot):
    stiff = replace(robot, params=replace(robot.params, spring_stiffness_nm_per_rad=5e3))
    plant = Plant(stiff, PlantConfig(dt_s=1e-3))
    q = stiff.nominal_configuration(z=1.0)
    q[stiff.q_index("spring_left")] = 0.01
    plant.set_state(q, np.zeros(stiff.nv))
    with pytest.raises(SimulationError) as info:
        for _ in range(2000):
            plant.step()
    exc = info.value
    assert isinstance(exc, PlantDiverged)
    msg = str(exc)
    assert "runaway" in msg and "omega*dt" in msg and f"t = {exc.t_s:.6f} s" in msg
    assert "spring_left=" in msg and "pitch=" in msg
    assert np.all(np.isfinite(exc.q)) and 0.0 < exc.t_s < 2.0
    assert np.array_equal(plant.q, exc.q)  # the plant stays at the last good state


def test_the_same_spring_is_fine_at_a_small_enough_step(robot):
    stiff = replace(robot, params=replace(robot.params, spring_stiffness_nm_per_rad=1e3))
    plant = Plant(stiff, PlantConfig(dt_s=2.5e-4))
    q = stiff.nominal_configuration(z=1.0)
    q[stiff.q_index("spring_left")] = 0.01
    plant.set_state(q, np.zeros(stiff.nv))
    for _ in range(400):
        plant.step()
    assert np.all(np.isfinite(plant.q))


def test_non_finite_terrain_is_named(robot):
    ground = HeightProfile(lambda x: 0.0 if x < 0.0 else math.nan)
    plant = Plant(robot, PlantConfig(), ground)
    plant.set_state(robot.nominal_configuration(x=-1.0, z=0.5), np.array([3.0] + [0.0] * (robot.nv - 1)))
    with pytest.raises(SimulationError, match="terrain"):
        for _ in range(4000):
            plant.step()


def test_backend_keeps_the_log_and_refuses_to_continue(robot):
    stiff = replace(robot, params=replace(robot.params, spring_stiffness_nm_per_rad=5e3))
    seen = []
    backend = SimBackend(
        SimConfig(plant=PlantConfig(dt_s=1e-3)),
        robot=stiff,
        sensor_suite_factory=IdealSensors,
        truth_callback=seen.append,
    )
    backend.reset(seed=3)
    with pytest.raises(SimulationError) as info:
        for _ in range(500):
            backend.step(MotorCommand())
    n = len(backend.truth_log)
    assert n > 5 and len(seen) == n  # every tick before the failure is kept
    assert backend.truth_log[-1].t_s <= info.value.t_s + 1e-12
    assert all(np.all(np.isfinite(s.q)) for s in backend.truth_log)
    with pytest.raises(SimulationError, match="reset"):
        backend.step(MotorCommand())
    backend.reset(seed=3)  # a new episode works again
    assert len(backend.truth_log) == 1


def test_bad_commands_are_rejected(robot):
    backend = SimBackend(robot=robot, sensor_suite_factory=IdealSensors)
    with pytest.raises(SimulationError, match="reset"):
        backend.step(MotorCommand())
    backend.reset(seed=0)
    with pytest.raises(ParameterError):
        backend.step(MotorCommand(hip_left_v=math.nan))
    with pytest.raises(ParameterError):
        Plant(robot).set_voltages(np.array([0.0, math.inf, 0.0]))
    backend.close()
    with pytest.raises(SimulationError, match="closed"):
        backend.reset(seed=0)
