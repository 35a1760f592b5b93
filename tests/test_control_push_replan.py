"""The in-flight re-plan after a push: the flight's velocity step from the accelerometer, the re-planned
touchdown and landing angle, the leg swing's shift, and the controller's use of them (control/push_replan.py,
control/flight_velocity.py)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from kangaroo_pin.control.config import ControllerConfig
from kangaroo_pin.control.database import load_default_database
from kangaroo_pin.control.flight_velocity import FlightVelocityIntegrator
from kangaroo_pin.control.gait import GaitStabilizer, time_to_touchdown_s, touchdown_vertical_speed
from kangaroo_pin.control.phase import FLIGHT
from kangaroo_pin.control.push_replan import (
    RAMP_PEAK_ACCELERATION,
    FlightPlan,
    PushReplanConfig,
    SwingShift,
    deadbeat_landing_angle,
    limited_shift_rad,
    replanned_touchdown,
    speed_sensitivity,
)
from kangaroo_pin.errors import ParameterError
from kangaroo_pin.experiment import ExperimentConfig
from kangaroo_pin.experiment.runner import build_experiment, run
from kangaroo_pin.robot.conventions import PAPER_TOUCHDOWN

DT = 0.002
RANGE = 5.0 * 9.80665
MASS_KG = 5.4  # about the robot's


def _integrator(level: float = 15.0) -> FlightVelocityIntegrator:
    return FlightVelocityIntegrator(DT, RANGE, level)


def _reading(world_ax: float, world_az: float, pitch: float) -> tuple[float, float]:
    """The IMU-frame (f_x, f_z) of a world-frame specific force (a_x, a_z) at pitch p (inverse of the module's
    rotation)."""
    c, s = math.cos(pitch), math.sin(pitch)
    return c * world_ax - s * world_az, s * world_ax + c * world_az


@pytest.mark.parametrize("pitch_deg", [0.0, -7.0, 12.0])
@pytest.mark.parametrize("angle_deg", [0.0, 30.0, 150.0, -60.0])
def test_a_push_of_known_impulse_gives_its_velocity_step(pitch_deg: float, angle_deg: float) -> None:
    """A 0.5 N s push on 5.4 kg within one tick (46 m/s^2, below the range) comes out as its step within 1e-9 m/s,
    at any pitch; the internal motion around it (0.7 g, a leg swing's reaction) adds nothing."""
    p, a = math.radians(pitch_deg), math.radians(angle_deg)
    dv = 0.5 / MASS_KG
    ax, az = dv / DT * math.cos(a), dv / DT * math.sin(a)
    integ = _integrator()
    rng = np.random.default_rng(1)
    for k in range(80):
        wx, wz = rng.uniform(-7.0, 7.0, size=2) * (1.0 / math.sqrt(2.0))
        if k == 40:
            wx, wz = ax, az
        fx, fz = _reading(wx, wz, p)
        integ.add(p, fx, fz)
    ch = integ.change
    assert ch.samples == 1 and ch.saturated_samples == 0
    assert ch.dvx_m_per_s == pytest.approx(dv * math.cos(a), abs=1e-9)
    assert ch.dvz_m_per_s == pytest.approx(dv * math.sin(a), abs=1e-9)
    assert ch.magnitude_m_per_s == pytest.approx(dv, abs=1e-9)


def test_no_push_gives_no_step() -> None:
    """A flight of the joints' reaction alone (up to 0.7 g, the springs' ring after lift-off) integrates nothing:
    the drift it would give unfiltered (+-0.05 m/s) is not a push."""
    integ = _integrator()
    t = np.arange(100) * DT
    for tk in t:
        integ.add(0.05, 6.5 * math.sin(40.0 * tk), -4.0 * math.cos(25.0 * tk), 0.1)
    assert integ.change.magnitude_m_per_s == 0.0
    assert integ.change.samples == 0


def test_a_saturated_reading_gives_a_bounded_step() -> None:
    """A 1 N s forward push (0.185 m/s, 93 m/s^2 over the tick) read at the accelerometer's range: the step seen is
    the range times the tick (a lower bound, 0.098 m/s: about half), flagged as saturated."""
    true_dv = 1.0 / MASS_KG
    integ = _integrator()
    reading = min(true_dv / DT, RANGE)  # the sensor clips at its range
    integ.add(0.0, reading, 0.0)
    ch = integ.change
    assert ch.saturated_samples == 1
    assert ch.dvx_m_per_s == pytest.approx(RANGE * DT, rel=1e-12)
    assert 0.45 * true_dv < ch.dvx_m_per_s < true_dv


def test_start_forgets_and_non_finite_is_skipped() -> None:
    integ = _integrator()
    integ.add(0.0, 40.0, 0.0)
    integ.add(math.nan, 40.0, 0.0)
    integ.add(0.0, math.inf, 0.0)
    assert integ.change.samples == 1
    integ.start()
    assert integ.change.magnitude_m_per_s == 0.0 and integ.change.samples == 0


@pytest.mark.parametrize(
    "field, value",
    [
        ("departure_m_per_s", 0.0),
        ("departure_m_per_s", 3.0),
        ("impulse_level_m_per_s2", 0.5),
        ("impulse_level_m_per_s2", 60.0),
        ("min_flight_left_s", 0.0),
        ("max_swing_torque_nm", 0.0),
    ],
)
def test_config_ranges(field: str, value: float) -> None:
    with pytest.raises(ParameterError, match=field):
        PushReplanConfig(**{field: value})


def test_the_re_plan_is_on_by_default_and_in_the_controller_config() -> None:
    assert ControllerConfig().replan == PushReplanConfig()
    assert PushReplanConfig().enabled
    with pytest.raises(ParameterError, match="replan"):
        ControllerConfig(replan=1.0)  # type: ignore[arg-type]


class _Profile:
    """A leg flight reference: a constant-rate swing."""

    def state(self, t: float) -> tuple[float, float, float]:
        return 0.3 - 2.0 * t, -2.0, 0.0


def test_swing_shift_is_smooth_and_keeps_the_touchdown_rate() -> None:
    """The ramp starts and ends at rest on top of the base profile: the angle, rate and acceleration are the base's
    at its start, the whole shift with the base's rate at its end, and its peak acceleration 5.77 shift / T^2."""
    base = _Profile()
    sh = SwingShift(base, -0.1, 0.05, 0.08)
    assert sh.end_s == pytest.approx(0.13)
    assert sh.state(0.05) == pytest.approx(base.state(0.05), abs=1e-12)
    q, qd, qdd = sh.state(0.13)
    assert (q, qd, qdd) == pytest.approx((base.state(0.13)[0] - 0.1, -2.0, 0.0), abs=1e-12)
    assert sh.state(0.5)[0] == pytest.approx(base.state(0.5)[0] - 0.1)
    t = np.linspace(0.05, 0.13, 2001)
    states = np.array([sh.state(float(x)) for x in t])
    assert np.max(np.abs(states[:, 2])) == pytest.approx(RAMP_PEAK_ACCELERATION * 0.1 / 0.08**2, rel=1e-3)
    # the rate is the angle's derivative (the ramp's formulas agree with each other)
    assert np.allclose(np.gradient(states[:, 0], t), states[:, 1], atol=2e-3)
    assert np.allclose(np.gradient(states[:, 1], t), states[:, 2], atol=0.5)


def test_the_shift_is_limited_by_the_drive_torque() -> None:
    inertia, torque = 0.0069, 2.0
    lim = limited_shift_rad(1.0, 0.05, inertia, torque)
    assert inertia * RAMP_PEAK_ACCELERATION * lim / 0.05**2 == pytest.approx(torque)
    assert limited_shift_rad(-1.0, 0.05, inertia, torque) == pytest.approx(-lim)
    assert limited_shift_rad(0.01, 0.2, inertia, torque) == 0.01  # within the limit: unchanged
    assert limited_shift_rad(0.1, 0.0, inertia, torque) == 0.0


def test_ballistic_touchdown_helpers() -> None:
    g = 9.81
    assert touchdown_vertical_speed(0.3, 1.0, 0.2, g) == pytest.approx(math.sqrt(1.0 + 2 * g * 0.1))
    t = time_to_touchdown_s(0.3, 1.0, 0.2, g)
    assert t is not None and 0.3 + 1.0 * t - 0.5 * g * t * t == pytest.approx(0.2)
    assert touchdown_vertical_speed(math.nan, 1.0, 0.2, g) is None
    assert time_to_touchdown_s(0.1, 0.1, 0.5, g) is None  # never reaches it


@pytest.fixture(scope="module")
def law() -> tuple[GaitStabilizer, float]:
    c = PAPER_TOUCHDOWN
    params = load_default_database().rslip_params
    st = GaitStabilizer.from_rslip(c.speed_m_per_s, c.alpha_rad, c.beta_rad, params)
    return st, speed_sensitivity(st, params)


def test_the_template_map_lands_flatter_when_faster(law: tuple[GaitStabilizer, float]) -> None:
    """sigma < 0: a faster touchdown at the same angles lifts off flatter, so the deadbeat landing angle falls with
    the speed, at about the slope of the template's periodic landing angles (58.3 deg at 1.5 m/s, 53.3 at 1.8)."""
    st, sigma = law
    assert -0.8 < sigma < -0.3
    slope = math.degrees(-sigma / st.rho)  # deg of beta per m/s
    assert -25.0 < slope < -10.0
    a = st.alpha_c_rad
    assert deadbeat_landing_angle(st, sigma, st.speed_m_per_s, a) == pytest.approx(st.landing_angle(a), abs=1e-12)
    assert deadbeat_landing_angle(st, sigma, st.speed_m_per_s + 0.1, a) < st.landing_angle(a)


def test_no_step_re_plans_the_same_landing(law: tuple[GaitStabilizer, float]) -> None:
    """With no horizontal step and the planned vertical speed, the re-plan is the lift-off's choice."""
    st, sigma = law
    alpha = math.radians(46.0)
    plan = FlightPlan.from_condition(st.speed_m_per_s, alpha, 0.02)
    new = replanned_touchdown(st, sigma, plan, 0.0, plan.touchdown_vz_m_per_s)
    assert new.alpha_rad == pytest.approx(alpha, abs=1e-12)
    assert new.speed_m_per_s == pytest.approx(st.speed_m_per_s, abs=1e-12)
    assert new.beta_rad == pytest.approx(st.landing_angle(alpha) + 0.02, abs=1e-12)
    assert new.plan.touchdown_vx_m_per_s == pytest.approx(plan.touchdown_vx_m_per_s, abs=1e-12)
    assert new.plan.touchdown_vz_m_per_s == plan.touchdown_vz_m_per_s
    assert new.plan.speed_term_rad == plan.speed_term_rad


def test_a_forward_push_lands_flatter_on_a_shallower_leg(law: tuple[GaitStabilizer, float]) -> None:
    """A 0.5 m/s forward step (the three pushes of one flight) on a 44 deg plan: the touchdown 1.83 m/s at 36 deg,
    and a landing angle below the lift-off's (the speed loop's proportional part and the deadbeat both brake)."""
    st, sigma = law
    plan = FlightPlan.from_condition(1.5, math.radians(44.0), 0.0)
    new = replanned_touchdown(st, sigma, plan, 0.5, plan.touchdown_vz_m_per_s)
    assert math.degrees(new.alpha_rad) == pytest.approx(math.degrees(math.atan2(1.042, 1.079 + 0.5)), abs=0.1)
    assert new.speed_m_per_s == pytest.approx(math.hypot(1.079 + 0.5, 1.042), abs=0.01)
    assert new.beta_rad < st.landing_angle(math.radians(44.0)) - math.radians(5.0)
    assert new.plan.speed_term_rad == pytest.approx(-st.config.speed_feedback_rad_per_m_per_s * 0.5)
    backward = replanned_touchdown(st, sigma, plan, -0.3, plan.touchdown_vz_m_per_s)
    assert backward.beta_rad > st.landing_angle(math.radians(44.0))


class _OnePushInFlight:
    """A push schedule: one forward push of ``impulse_ns`` 40 ms into the controller's 4th flight."""

    def __init__(self, exp: object, impulse_ns: float) -> None:
        self.exp, self.impulse_ns, self.done = exp, impulse_ns, False

    def due(self, t_s: float) -> tuple[np.ndarray, float] | None:
        ctl = self.exp.controller  # type: ignore[attr-defined]
        t0 = ctl._flight_t0
        if self.done or ctl.liftoffs < 4 or ctl.phase.phase != FLIGHT or t0 is None or t_s - t0 < 0.04:
            return None
        self.done = True
        return np.array([self.impulse_ns, 0.0, 0.0]), 0.0


def _run(enabled: bool, push_ns: float | None, strides: int = 8) -> tuple[object, object]:
    cfg = ExperimentConfig(strides=strides, seed=3)
    cfg = replace(cfg, controller=replace(cfg.controller, replan=PushReplanConfig(enabled=enabled)))
    exp = build_experiment(cfg)
    if push_ns is not None:
        exp.pushes = _OnePushInFlight(exp, push_ns)  # type: ignore[assignment]
    return exp, run(exp, None, progress=False)


def test_the_controller_re_plans_a_pushed_flight_only() -> None:
    """Closed loop on the simulation: without a push the re-plan never acts (the run is the same as with it off);
    a 0.5 N s forward push 40 ms into a flight re-plans that landing once, with a step within 10 % of the push's
    0.5 N s / 5.4 kg, onto a shallower leg."""
    exp_off, res_off = _run(False, None)
    exp_on, res_on = _run(True, None)
    assert exp_on.controller.replans == 0  # type: ignore[attr-defined]
    assert res_on.strides_completed == res_off.strides_completed  # type: ignore[attr-defined]
    assert res_on.pitch_rms_deg == res_off.pitch_rms_deg  # type: ignore[attr-defined]
    exp_p, res_p = _run(True, 0.5)
    ctl = exp_p.controller  # type: ignore[attr-defined]
    notes = [e.text for e in ctl.events if e.text.startswith("replan")]
    assert ctl.replans == 1 and len(notes) == 1
    dvx = float(notes[0].split("dv_x ")[1].split(" ")[0])
    assert dvx == pytest.approx(0.5 / MASS_KG, rel=0.1)
    before, after = (float(x) for x in notes[0].split("beta ")[1].split(" deg")[0].split(" -> "))
    assert after < before
    assert res_p.strides_completed == 8  # type: ignore[attr-defined]
