"""The plant's fused RK4 kernels (one work table, three compiled calls around the four ABA) against the readable
per-quantity kernels they replace (``Plant._step_rk4_reference``): bit for bit, step by step, on flight states with
the drives powered, the springs ringing and the drives in and out of their current limits."""

from __future__ import annotations

import numpy as np
import pytest

from kangaroo_pin.model import load_robot
from kangaroo_pin.sim import rk4_kernels as _rk
from kangaroo_pin.sim.plant import Plant, PlantConfig


@pytest.fixture(scope="module")
def robot():
    return load_robot()


def _flight_state(robot, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    q = robot.nominal_configuration(z=2.0, pitch=rng.uniform(-0.3, 0.3), hip=rng.uniform(-0.8, 0.2))
    q[robot.q_index("spring_left")] = rng.uniform(-0.1, 0.1)
    q[robot.q_index("spring_right")] = rng.uniform(-0.1, 0.1)
    q[robot.q_index("tail")] = rng.uniform(0.3, 1.2)
    v = rng.normal(0.0, 2.0, robot.nv)
    return q, v


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_fused_rk4_equals_the_reference_bit_for_bit(robot, seed):
    rng = np.random.default_rng(seed)
    fused, ref = Plant(robot, PlantConfig()), Plant(robot, PlantConfig())
    q, v = _flight_state(robot, rng)
    fused.set_state(q, v)
    ref.set_state(q, v)
    for k in range(200):
        if k % 20 == 0:  # new voltages: in and out of the supply's and the drivers' limits
            volts = rng.uniform(-30.0, 30.0, 3)
            fused.set_voltages(volts)
            ref.set_voltages(volts)
        fused._step_rk4()
        ref._step_rk4_reference()
        assert np.array_equal(fused.q, ref.q) and np.array_equal(fused.v, ref.v), k
        assert np.array_equal(fused._drive_out, ref._drive_out)
        assert np.array_equal(fused._tau, ref._tau)
        assert fused.work_drives_j == ref.work_drives_j and fused.work_damping_j == ref.work_damping_j
    assert fused.smooth_steps == ref.smooth_steps == 200
    assert np.linalg.norm(fused.v - v) > 1.0  # the state moved


def test_the_work_table_holds_the_plants_voltages_and_drives(robot):
    plant = Plant(robot, PlantConfig())
    plant.set_voltages(np.array([1.0, -2.0, 3.0]))
    assert plant._work[_rk.VOLTS, :3].tolist() == [1.0, -2.0, 3.0]
    assert np.shares_memory(plant._drives, plant._work) and np.shares_memory(plant._tau, plant._work)
    assert plant._work.shape == _rk.work_table_shape(robot.nv, 3)
