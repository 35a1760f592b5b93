"""The plant's merged clear steps (``PlantConfig.merge_clear_steps``, :meth:`Plant.advance`): a control period that
the clearance skip certainly covers is one RK4 step of its length. Held against the independent integration of the
flight test (scipy DOP853 on CRBA + RNEA) at the tolerance that fourth-order RK4 at 2 ms gives, and against the
unmerged plant: the same clock, the same steps' count, contact steps unchanged."""

from __future__ import annotations

import numpy as np
import pytest
from test_sim_flight import T_FLIGHT, _flight_state, _reference  # tests/ is on sys.path (rootdir conftest)

from kangaroo_pin.model import load_robot
from kangaroo_pin.robot.conventions import PAPER_TOUCHDOWN
from kangaroo_pin.sim.initial import touchdown_state
from kangaroo_pin.sim.plant import Plant, PlantConfig


@pytest.fixture(scope="module")
def robot():
    return load_robot()


def _flight_errors(robot, merge: bool) -> tuple[float, float, Plant]:
    plant = Plant(robot, PlantConfig(motors_enabled=False, merge_clear_steps=merge))
    q0, v0 = _flight_state(robot)
    plant.set_state(q0, v0)
    ref = _reference(plant, q0, v0, T_FLIGHT)
    q_err = 0.0
    while plant.t < T_FLIGHT - 1e-12:
        plant.advance(4)
        q_err = max(q_err, float(np.abs(plant.q - ref.sol(plant.t)[: robot.nq]).max()))
    v_err = float(np.abs(plant.v - ref.sol(plant.t)[robot.nq :]).max())
    return q_err, v_err, plant


def test_merged_flight_matches_independent_integration(robot):
    q_err, v_err, plant = _flight_errors(robot, merge=True)
    q_err_fine, v_err_fine, fine = _flight_errors(robot, merge=False)
    # RK4 at 2 ms: about (2 ms / 0.5 ms)^4 = 256 times the 0.5 ms error (1.0e-7 rad, 1.2e-5 rad/s here); seen
    # 2.3e-5 rad and 2.8e-3 rad/s, both on the leg spring ringing at 190 rad/s (+-9.5 rad/s): 3e-4 of its swing
    assert q_err < 5e-5  # [m, rad]
    assert v_err < 5e-3  # [m/s, rad/s]
    assert q_err_fine < 1e-6 and 100.0 < q_err / q_err_fine < 400.0  # fourth order
    assert plant.steps == fine.steps and plant.t == fine.t  # the same clock: dt added step by step
    assert plant.smooth_steps == plant.steps  # every step counted as a smooth one


def test_merged_steps_keep_the_touchdown_and_the_stance(robot):
    """From 50 ms before touchdown through the stance and into the next flight: the merged plant touches down in
    the same tick as the unmerged one, has its contact steps in the same ticks, and ends within RK4's error."""
    v, a, b = PAPER_TOUCHDOWN.speed_m_per_s, PAPER_TOUCHDOWN.alpha_rad, PAPER_TOUCHDOWN.beta_rad
    q0, v0 = touchdown_state(robot, v, a, b, time_before_s=0.05)
    merged, plain = Plant(robot, PlantConfig()), Plant(robot, PlantConfig(merge_clear_steps=False))
    merged.set_state(q0, v0)
    plain.set_state(q0, v0)
    contact_ticks: dict[str, list[int]] = {"merged": [], "plain": []}
    merged_ticks = 0
    for k in range(150):  # 0.3 s: the end of the flight, the stance, the next flight
        smooth_before = merged.smooth_steps
        merged.advance(4)
        plain.advance(4)
        merged_ticks += merged.smooth_steps - smooth_before == 4 and not merged.last_step_contact
        for name, p in (("merged", merged), ("plain", plain)):
            if p.contact_active.any():
                contact_ticks[name].append(k)
    assert contact_ticks["merged"] == contact_ticks["plain"] and len(contact_ticks["plain"]) > 20
    assert merged_ticks > 50
    assert merged.t == plain.t and merged.steps == plain.steps
    np.testing.assert_allclose(merged.q, plain.q, atol=1e-4)  # [m, rad]: the later flight, merged
