"""The DC drives: torque-speed line, voltage saturation, current limit, the compiled kernel, the reflected rotor
inertia in Pinocchio's armature, and that the chosen drives can do the paper's jobs (leg at ~1.5 m/s, tail 90 deg
within a flight phase)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from kangaroo_pin.errors import ParameterError
from kangaroo_pin.model import load_robot
from kangaroo_pin.robot.drives import HIP_MOTOR, TAIL_MOTOR, MotorParams
from kangaroo_pin.sim.drive_kernels import drive_table, generalized_torques
from kangaroo_pin.sim.plant import Plant, PlantConfig

M = HIP_MOTOR


def test_datasheet_derived_figures():
    assert M.no_load_speed_rad_per_s == pytest.approx(24.0 / (25.9e-3 * 33.0))  # 28.1 rad/s at the joint
    assert M.peak_torque_nm == pytest.approx(0.70 * 33 * 25.9e-3 * 10.0)  # 5.98 N m
    assert M.reflected_inertia_kg_m2 == pytest.approx(33.5e-7 * 33**2)
    assert M.electrical_time_constant_s < 0.5e-3  # shorter than the physics step: neglected
    with pytest.raises(ParameterError):
        MotorParams(gear_efficiency=1.5)


def test_torque_speed_line_saturation_and_limits():
    w0 = M.no_load_speed_rad_per_s
    assert M.torque_nm(24.0, w0)[0] == pytest.approx(0.0, abs=1e-12)  # no-load speed
    assert M.torque_nm(24.0, 0.0) == pytest.approx((M.peak_torque_nm, 10.0))  # stall: current-limited
    assert M.torque_nm(48.0, 0.5 * w0) == M.torque_nm(24.0, 0.5 * w0)  # the supply saturates the command
    assert M.torque_nm(-24.0, -0.5 * w0)[0] == pytest.approx(-M.torque_nm(24.0, 0.5 * w0)[0])
    # on the unsaturated part of the line torque falls linearly with speed (back-EMF over R)
    t1, t2 = M.torque_nm(24.0, 0.8 * w0)[0], M.torque_nm(24.0, 0.9 * w0)[0]
    assert t1 - t2 == pytest.approx(M.short_circuit_damping_nms_per_rad() * 0.1 * w0)
    # at 0 V the shorted windings brake
    assert M.torque_nm(0.0, 1.0)[0] == pytest.approx(-M.short_circuit_damping_nms_per_rad())


@settings(max_examples=300, deadline=None)
@given(
    st.floats(-40, 40),
    st.floats(-60, 60),
    st.sampled_from([HIP_MOTOR, MotorParams(supply_voltage_v=12.0, current_limit_a=4.0)]),
)
def test_kernel_matches_reference(volts, rate, motor):
    """The compiled drive model equals MotorParams.torque_nm over voltages past the supply and rates past no-load."""
    drives = drive_table([motor], True, 0.0, 0.0)
    idx = np.array([[0], [0]], dtype=np.int64)
    tau = np.zeros(1)
    out = np.zeros((3, 2))
    generalized_torques(np.zeros(1), np.array([rate]), np.array([volts]), drives, idx, tau, out)
    ref_tau, ref_i = motor.torque_nm(volts, rate)
    assert tau[0] == pytest.approx(ref_tau, rel=1e-14, abs=1e-14)
    assert out[0, 0] == pytest.approx(ref_i, rel=1e-14, abs=1e-14)


@pytest.mark.parametrize(
    ("volts", "rate", "saturates"),
    [
        (40.0, 0.0, "current"),  # stall past the supply: both limits, the current's binds
        (-40.0, 0.0, "current"),
        (30.0, 28.0, "supply"),  # near no-load speed: the supply clips, the current stays below its limit
        (-30.0, -28.0, "supply"),
        (0.0, 200.0, "current"),  # back-driven fast at 0 V: braking current at its limit
    ],
)
def test_kernel_matches_reference_at_both_saturations(volts, rate, saturates):
    drives = drive_table([M, M, TAIL_MOTOR], True, 2.0, 0.1)
    idx = np.array([[0, 1, 2, 3], [0, 1, 2, 3]], dtype=np.int64)
    q, v = np.array([0.0, 0.0, 0.0, 0.3]), np.array([rate, -rate, 0.5 * rate, -1.0])
    u = np.array([volts, -volts, 0.5 * volts])
    tau, out = np.zeros(4), np.zeros((3, 3))
    generalized_torques(q, v, u, drives, idx, tau, out)
    for k, motor in enumerate((M, M, TAIL_MOTOR)):
        ref_tau, ref_i = motor.torque_nm(u[k], v[k])
        assert (tau[k], out[0, k]) == pytest.approx((ref_tau, ref_i), rel=1e-14, abs=1e-14)
    assert tau[3] == pytest.approx(-2.0 * 0.3 - 0.1 * -1.0)  # the spring row: -K q - b qdot
    current = abs(out[0, 0])
    if saturates == "current":
        assert current == pytest.approx(M.current_limit_a)
    else:
        assert abs(volts) > M.supply_voltage_v and current < M.current_limit_a
        clipped = math.copysign(M.supply_voltage_v, volts)
        assert current == pytest.approx(
            abs(clipped - M.torque_constant_nm_per_a * M.gear_ratio * rate) / M.terminal_resistance_ohm
        )
    # with the drivers disabled: no current, no torque, the springs still act
    off = drive_table([M, M, TAIL_MOTOR], False, 2.0, 0.1)
    generalized_torques(q, v, u, off, idx, tau, out)
    assert np.all(tau[:3] == 0.0) and np.all(out[0] == 0.0)


@pytest.fixture(scope="module")
def robot():
    return load_robot()


def test_rotor_inertia_is_pinocchio_armature(robot):
    plant = Plant(robot)
    for j, mp in (("hip_left", HIP_MOTOR), ("hip_right", HIP_MOTOR), ("tail", TAIL_MOTOR)):
        assert plant.model.armature[robot.v_index(j)] == pytest.approx(mp.reflected_inertia_kg_m2)
    assert plant.model.armature[robot.v_index("spring_left")] == 0.0
    assert Plant(robot, PlantConfig(reflect_rotor_inertia=False)).model.armature.max() == 0.0
    assert robot.model.armature.max() == 0.0  # the shared model is not modified


def test_hip_drive_runs_the_leg_at_the_practical_speed(robot):
    """Full voltage on a leg in the air: the rim's rolling speed r * w passes 1.5 m/s within 0.1 s."""
    plant = Plant(robot)
    plant.set_state(robot.nominal_configuration(z=5.0), np.zeros(robot.nv))
    plant.set_voltages(np.array([24.0, 24.0, 0.0]))
    r = robot.params.rim_radius_m
    iv = robot.v_index("hip_left")
    t_hit = None
    while plant.t < 0.1 and t_hit is None:
        plant.step()
        if r * abs(plant.v[iv] - plant.v[2]) >= 1.5:
            t_hit = plant.t
    assert t_hit is not None
    # and the drive still has torque to spare there: at 15 rad/s it is current-limited
    assert HIP_MOTOR.torque_nm(24.0, 15.0)[0] == pytest.approx(HIP_MOTOR.peak_torque_nm)


def test_tail_swings_its_range_within_a_flight_phase(robot):
    plant = Plant(robot)
    lo, hi = robot.params.tail_lower_limit_rad, robot.params.tail_upper_limit_rad
    plant.set_state(robot.nominal_configuration(z=5.0, tail=lo + 0.03), np.zeros(robot.nv))
    plant.set_voltages(np.array([0.0, 0.0, 24.0]))
    it = robot.q_index("tail")
    while plant.q[it] < hi - 0.03 and plant.t < 0.5:
        plant.step()
    assert plant.t < 0.2  # the paper's flight phase lasts ~0.2 s
