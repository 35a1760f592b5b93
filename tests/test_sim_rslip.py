"""The plant reduced to the R-SLIP (legs and tail ~massless, pitch locked, full-circle rim, free hips) reproduces
one stance of kangaroo_pin.rslip.stride: stance time and lift-off angle within 2 %."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

import kangaroo_pin.rslip as rslip  # noqa: E402
from kangaroo_pin.sim.initial import touchdown_state
from kangaroo_pin.sim.plant import Plant
from kangaroo_pin.sim.reference import rslip_equivalent
from kangaroo_pin.sim.stance import run_stance

CONDITIONS = [(1.5, 44.0, 58.0), (1.5, 30.0, 70.0), (2.0, 50.0, 62.0)]


@pytest.fixture(scope="module")
def light(tmp_path_factory):
    return rslip_equivalent(0.01, dt_s=2.5e-4, directory=tmp_path_factory.mktemp("light"))


def _sim_stance(robot, cfg, speed, alpha, beta):
    plant = Plant(robot, cfg)
    t0 = 0.002
    q, v = touchdown_state(robot, speed, alpha, beta, time_before_s=t0)
    plant.set_state(q, v)
    return run_stance(plant, touchdown_time_s=t0)


@pytest.mark.parametrize("speed,alpha_deg,beta_deg", CONDITIONS)
def test_stance_matches_rslip(light, speed, alpha_deg, beta_deg):
    robot, cfg = light
    alpha, beta = math.radians(alpha_deg), math.radians(beta_deg)
    ref = rslip.stride(speed, alpha, beta, robot.params.rslip(), history=False)
    assert math.isfinite(ref.stance_time_s) and math.isfinite(ref.liftoff_angle_rad)
    res = _sim_stance(robot, cfg, speed, alpha, beta)
    assert res.stance_time_s == pytest.approx(ref.stance_time_s, rel=0.02)
    assert res.liftoff_angle_rad == pytest.approx(ref.liftoff_angle_rad, rel=0.02)
    # the pitch lock held and the contact stuck (the R-SLIP rolls without slip)
    assert abs(res.liftoff_q[2]) < 1e-6
    assert res.slip_steps == 0
    # and the hip leaves with the template's velocity
    vx, vz = ref.liftoff_velocity_m_per_s
    assert res.liftoff_v[0] == pytest.approx(vx, abs=0.02 * speed)
    assert res.liftoff_v[1] == pytest.approx(vz, abs=0.02 * speed)


def test_comparison_can_fail(light):
    """The same comparison with the springs made stiffer (not the R-SLIP's) misses the 2 % band."""
    robot, cfg = light
    stiff = replace(robot, params=replace(robot.params, spring_stiffness_nm_per_rad=1.3 * 16.2))
    speed, alpha, beta = 1.5, math.radians(44.0), math.radians(58.0)
    ref = rslip.stride(speed, alpha, beta, robot.params.rslip(), history=False)
    res = _sim_stance(stiff, cfg, speed, alpha, beta)
    assert abs(res.stance_time_s / ref.stance_time_s - 1.0) > 0.02
