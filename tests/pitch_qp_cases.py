"""Shared inputs of the pitch QP's tests: the random states the property tests draw, and one solve's arguments."""

from __future__ import annotations

import math
from typing import Any

from hypothesis import strategies as st

from kangaroo_pin.control.pitch_qp import PitchModel

TAIL_LIMITS_RAD = (0.0, 0.5 * math.pi)

# A pitch model and a robot state: the model's coefficients over their ranges in closed-loop runs (and wider), the
# tail anywhere between its stops, the drives' torque bounds around zero, in flight or in stance.
QP_STATES = st.fixed_dictionaries(
    {
        "g0": st.floats(-50, 50),
        "g_t": st.floats(-40, 40),
        "g_h": st.floats(-40, 40),
        "a0": st.floats(-300, 300),
        "k_tt": st.floats(5, 200),
        "k_th": st.floats(-50, 50),
        "pitch": st.floats(-0.6, 0.6),
        "pitch_rate": st.floats(-5, 5),
        "tail": st.floats(*TAIL_LIMITS_RAD),
        "tail_rate": st.floats(-20, 20),
        "tau_lo": st.floats(-6, 0),
        "tau_hi": st.floats(0, 6),
        "hip": st.floats(0, 4),
        "stance": st.booleans(),
    }
)


def model_of(s: dict[str, Any]) -> PitchModel:
    """The pitch model of a drawn state (:data:`QP_STATES`)."""
    return PitchModel(s["g0"], s["g_t"], s["g_h"], s["a0"], s["k_tt"], s["k_th"])


def solve_arguments_of(s: dict[str, Any]) -> dict[str, Any]:
    """The keyword arguments of ``PitchQp.solve`` / ``build_problem`` (after the model) for a drawn state."""
    return dict(
        pitch_rad=s["pitch"],
        pitch_rate_rad_per_s=s["pitch_rate"],
        target_rad=0.0,
        tail_rad=s["tail"],
        tail_rate_rad_per_s=s["tail_rate"],
        tail_limits_rad=TAIL_LIMITS_RAD,
        tail_torque_bounds_nm=(s["tau_lo"], s["tau_hi"]),
        hip_torque_bounds_nm=(-s["hip"], s["hip"]),
        control_period_s=0.002,
        stance=s["stance"],
    )


def flight_arguments(**overrides: Any) -> dict[str, Any]:
    """A flight solve's keyword arguments (after the model): the body 0.02 rad nose-up and at rest, the tail at
    0.8 rad and at rest, the tail drive's torque within +-6 N m and no hip torque; ``overrides`` replace any."""
    args: dict[str, Any] = dict(
        pitch_rad=0.02,
        pitch_rate_rad_per_s=0.0,
        target_rad=0.0,
        tail_rad=0.8,
        tail_rate_rad_per_s=0.0,
        tail_limits_rad=TAIL_LIMITS_RAD,
        tail_torque_bounds_nm=(-6.0, 6.0),
        hip_torque_bounds_nm=(0.0, 0.0),
        control_period_s=0.002,
    )
    args.update(overrides)
    return args
