"""The sensor truth read through persistent views of Pinocchio's frame placements (``SimBackend._imu_and_ir``)
against its reference with copies of every frame quantity (``_imu_and_ir_reference``): the same gyro, specific
force and IR ranges bit for bit, tick by tick over a closed-loop run's flight and stance, with a nominal and with a
misaligned, offset mounting."""

from __future__ import annotations

import numpy as np
import pytest

from kangaroo_pin.control.controller import Controller, ControllerConfig
from kangaroo_pin.sim.backend_sim import SensorMounting, SimBackend, SimConfig


@pytest.mark.parametrize(
    "mounting",
    [SensorMounting(), SensorMounting(imu_pitch_misalignment_rad=0.03, ir_offsets_m=(("ir_front", 0.01, -0.005),))],
)
def test_views_give_the_reference_truth_bit_for_bit(mounting):
    backend = SimBackend(SimConfig(keep_truth_log=False, mounting=mounting))
    ctl = Controller(ControllerConfig(mode="closed-loop"))
    sample = backend.reset(0)
    stance_ticks = 0
    for _ in range(400):
        sample = backend.step(ctl.step(sample))
        prev = backend._v_imu_prev.copy()
        g_ref, f_ref, r_ref = backend._imu_and_ir_reference()
        backend._v_imu_prev = prev
        g, f, r = backend._imu_and_ir()
        assert np.array_equal(g, g_ref) and np.array_equal(f, f_ref) and r == r_ref
        stance_ticks += bool(backend.plant.contact_active.any())
    assert 50 < stance_ticks < 350  # flight and stance both covered
