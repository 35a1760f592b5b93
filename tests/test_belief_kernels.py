"""The belief model's compiled pitch model (control/belief_kernels.py) against its readable reference
(BeliefModel.pitch_model_reference: numpy products and np.linalg.lstsq), on the states of a closed-loop run
(flight and stance ticks) and on perturbed ones: equal to rounding."""

from __future__ import annotations

import numpy as np
import pytest

from kangaroo_pin.control.belief import BeliefModel
from kangaroo_pin.control.belief_kernels import rolling_velocity
from kangaroo_pin.control.controller import Controller, ControllerConfig
from kangaroo_pin.sim.backend_sim import SimBackend, SimConfig

FIELDS = ("g0", "g_t", "g_h", "a0", "k_tt", "k_th")


@pytest.fixture(scope="module")
def calls() -> list[tuple]:
    """(belief, q, v, torques, stance, spring) of every pitch-model call of 1.2 s of a closed-loop run."""
    backend = SimBackend(SimConfig(keep_truth_log=False))
    ctl = Controller(ControllerConfig(mode="closed-loop"))
    belief = ctl.belief
    seen: list[tuple] = []
    fast = belief.pitch_model

    def record(q, v, torques, stance, spring):
        seen.append((q.copy(), v.copy(), torques, stance, spring))
        return fast(q, v, torques, stance, spring)

    belief.pitch_model = record  # type: ignore[method-assign]
    s = backend.reset(0)
    for _ in range(600):
        s = backend.step(ctl.step(s))
    return [(belief, *c) for c in seen]


def _both(belief: BeliefModel, q, v, torques, stance, spring):
    v_fast, v_ref = v.copy(), v.copy()
    fast = BeliefModel.pitch_model(belief, q, v_fast, torques, stance, spring)
    ref = belief.pitch_model_reference(q, v_ref, torques, stance, spring)
    return fast, ref, v_fast, v_ref


def _worst(calls: list[tuple]) -> tuple[float, float, int]:
    worst_model = worst_v = 0.0
    n_stance = 0
    for belief, q, v, torques, stance, spring in calls:
        fast, ref, v_fast, v_ref = _both(belief, q, v, torques, stance, spring)
        n_stance += stance
        for f in FIELDS:
            a, b = getattr(fast, f), getattr(ref, f)
            worst_model = max(worst_model, abs(a - b) / max(1.0, abs(b)))
        worst_v = max(worst_v, float(np.max(np.abs(v_fast - v_ref))))
    return worst_model, worst_v, n_stance


def test_kernels_equal_the_reference_on_a_closed_loop_run(calls: list[tuple]) -> None:
    worst_model, worst_v, n_stance = _worst(calls)
    assert len(calls) > 300 and 50 < n_stance < len(calls) - 50  # flight and stance ticks both seen
    assert worst_model < 1e-12  # relative (absolute below 1) [rad/s^2, rad/s^2 per N m]
    assert worst_v < 1e-12  # the rolling velocity's forward speed [m/s] and spring rates [rad/s]


def test_kernels_equal_the_reference_on_perturbed_states(calls: list[tuple]) -> None:
    rng = np.random.default_rng(18)
    perturbed = []
    for belief, q, v, torques, stance, spring in calls[::7]:
        q2 = q + rng.normal(0.0, 0.05, q.shape)
        v2 = v + rng.normal(0.0, 0.5, v.shape)
        t2 = tuple(t + float(rng.normal(0.0, 2.0)) for t in torques)
        perturbed.append((belief, q2, v2, t2, stance, spring + float(rng.normal(0.0, 0.05))))
    worst_model, worst_v, _ = _worst(perturbed)
    assert worst_model < 1e-12
    assert worst_v < 1e-12


def test_rolling_velocity_refuses_rows_that_do_not_fix_the_unknowns() -> None:
    J = np.zeros((4, 8))
    J[:, 3] = 1.0  # no row sees the forward velocity or the springs
    v = np.arange(8.0)
    assert not rolling_velocity(J, v, 4, 6)
    assert np.array_equal(v, np.arange(8.0))
