"""The plant's fused RK4 kernels (one work table, three compiled calls around the four ABA) against the readable
per-quantity kernels they replace (``Plant._step_rk4_reference``): bit for bit, step by step, on flight states with
the drives powered, the springs ringing and the drives in and out of their current limits. And the contact step's
placements read from one strided view of Pinocchio's data.oMi (``placement_table``, ``pack_placement_table``)
against the packing from the placements' views, and its torques through the work table against the per-quantity
torque kernel: bit for bit over a touchdown and stance."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from kangaroo_pin.model import load_robot
from kangaroo_pin.robot.conventions import PAPER_TOUCHDOWN
from kangaroo_pin.sim import contact_kernels as _c
from kangaroo_pin.sim import rk4_kernels as _rk
from kangaroo_pin.sim.initial import touchdown_state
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


def test_the_placement_table_is_pinocchios_placements(robot):
    plant = Plant(robot, PlantConfig())
    T = plant._oMi_table
    assert T is not None  # this Pinocchio keeps data.oMi in one vector
    rng = np.random.default_rng(3)
    for _ in range(20):
        q, _v = _flight_state(robot, rng)
        pin.forwardKinematics(plant.model, plant.data, q)
        for k in range(plant.model.njoints):
            M = plant.data.oMi[k]
            assert np.array_equal(T[k, :9].reshape(3, 3, order="F"), M.rotation)
            assert np.array_equal(T[k, 9:], M.translation)
        H_table, H_views = np.zeros_like(plant._H), np.zeros_like(plant._H)
        _c.pack_placement_table(T, plant._bodies, H_table)
        _c.pack_placements(*plant._oMi_views, H_views)
        assert np.array_equal(H_table, H_views)


def test_contact_steps_through_the_table_and_the_work_table_are_the_views_steps(robot):
    """A touchdown and stance (contact steps: geometry from the placements, torques through the work table) the
    same bit for bit as with the placements packed from their views and the torques from the per-quantity
    kernel."""
    v, a, b = PAPER_TOUCHDOWN.speed_m_per_s, PAPER_TOUCHDOWN.alpha_rad, PAPER_TOUCHDOWN.beta_rad
    q0, v0 = touchdown_state(robot, v, a, b, time_before_s=0.01)
    fast, ref = Plant(robot, PlantConfig()), Plant(robot, PlantConfig())
    ref._oMi_table = None

    def ref_torques(q, v):
        ref._k_torques(q, v, ref.volts, ref._drives, ref._idx, ref._tau, ref._drive_out)
        return ref._tau

    ref._torques = ref_torques
    for p in (fast, ref):
        p.set_state(q0, v0)
        p.set_voltages(np.array([2.0, 2.0, -3.0]))
    contacts = 0
    for k in range(300):
        fast.step()
        ref.step()
        contacts += int(ref.last_step_contact)
        assert np.array_equal(fast.q, ref.q) and np.array_equal(fast.v, ref.v), k
        assert np.array_equal(fast.contact_impulses, ref.contact_impulses)
    assert contacts > 100
