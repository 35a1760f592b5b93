"""The pitch EKF on simulated running from the plant (not only on synthetic signals).

The robot runs a few strides of the database playback in the Pinocchio simulation with the default sensor noise;
the EKF and both baselines see the same sensor samples; the truth comes from the plant. (The playback alone
falls after a few strides, so the data is the first 0.8 s: 2-3 strides of running with impacts and flights.)
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from kangaroo_pin.control.controller import Controller, ControllerConfig
from kangaroo_pin.estimation import ComplementaryFilter, MadgwickFilter, PitchEkf
from kangaroo_pin.sim.backend_sim import SimBackend, SimConfig


def _record(seed: int, seconds: float = 0.8):
    backend = SimBackend(SimConfig(keep_truth_log=False))
    ctl = Controller(ControllerConfig(mode="tail-feedforward"))
    s = backend.reset(seed)
    samples, pitch = [s], [float(backend.truth.q[2])]
    for _ in range(int(seconds / backend.control_period_s)):
        s = backend.step(ctl.step(s))
        samples.append(s)
        pitch.append(float(backend.truth.q[2]))
    return samples, np.array(pitch), ctl.robot


@pytest.mark.parametrize("seed", [0, 1])
def test_ekf_tracks_pitch_on_plant_running_and_beats_the_baselines(seed):
    samples, truth, robot = _record(seed)
    assert np.ptp(truth) > math.radians(5)  # the body really pitches: there is something to estimate
    errors = {}
    for name, est in (
        ("ekf", PitchEkf(model=robot)),
        ("complementary", ComplementaryFilter()),
        ("madgwick", MadgwickFilter()),
    ):
        e = np.array([est.update(s).pitch_rad for s in samples]) - truth
        errors[name] = float(np.sqrt(np.mean(e[100:] ** 2)))  # after 0.2 s
    ekf = errors["ekf"]
    assert ekf <= math.radians(0.5), errors
    assert 3 * ekf <= errors["complementary"] and 3 * ekf <= errors["madgwick"], errors
