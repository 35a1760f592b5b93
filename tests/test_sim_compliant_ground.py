"""The compliant ground (PlantConfig.ground_sinkage_m > 0): static sinkage, drop restitution against the
spring-damper law it implements, friction cone, the compiled kernels against the plain reference, and the rigid
ground unchanged when it is off."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp
from test_sim_contact import _compare_contact_steps  # tests/ is on sys.path (rootdir conftest, no package)

from kangaroo_pin.model import load_robot
from kangaroo_pin.sim import contact_kernels
from kangaroo_pin.sim.contact import ContactCandidates, reference_contact_step
from kangaroo_pin.sim.contact_kernels import POINT, StepScalars
from kangaroo_pin.sim.initial import drop_state, touchdown_state
from kangaroo_pin.sim.plant import Plant, PlantConfig, ground_damping_ns_per_m, ground_stiffness_n_per_m
from kangaroo_pin.sim.terrain import FlatGround, slope_ground

V, ALPHA, BETA = 1.5, math.radians(44.0), math.radians(58.0)
G = 9.81


@pytest.fixture(scope="module")
def robot():
    return load_robot()


@pytest.fixture(scope="module")
def damped(robot):
    """Leg springs with enough damping (0.5 N m s/rad) that a standing robot comes to rest within 2 s."""
    return replace(robot, params=replace(robot.params, spring_damping_nms_per_rad=0.5))


# ---------------------------------------------------------------- a point mass on the ground (the law itself)
def _point_mass(mass_kg: float) -> tuple[pin.Model, ContactCandidates]:
    model = pin.Model()
    jx = model.addJoint(0, pin.JointModelPX(), pin.SE3.Identity(), "x")
    jz = model.addJoint(jx, pin.JointModelPZ(), pin.SE3.Identity(), "z")
    model.appendBodyToJoint(jz, pin.Inertia(mass_kg, np.zeros(3), 1e-4 * np.eye(3)), pin.SE3.Identity())
    cands = ContactCandidates(("p",), (jz,), (POINT,), np.zeros((1, 3)), 0.1, 0.0, 1.0)
    return model, cands


def _scalars(stiffness: float, damping: float, dt: float = 5e-4, mu: float = 0.8) -> StepScalars:
    return StepScalars(
        rim_radius_m=0.1,
        psi_lo_rad=0.0,
        psi_hi_rad=1.0,
        dt_s=dt,
        contact_margin_m=0.002,
        tail_lower_rad=-1e6,
        tail_upper_rad=1e6,
        stop_margin_rad=0.02,
        tail_q_index=0,
        tail_v_index=0,
        erp=0.2,
        penetration_slop_m=1e-4,
        friction_coefficient=mu,
        max_solver_sweeps=200,
        solver_tolerance=1e-12,
        clearance_accel_bound_m_per_s2=0.0,
        clearance_tail_accel_bound_rad_per_s2=0.0,
        ground_stiffness_n_per_m=stiffness,
        ground_damping_ns_per_m=damping,
    )


def _kernel_step(
    mass: float, q: np.ndarray, v: np.ndarray, P: np.ndarray, g: float = G
) -> tuple[np.ndarray, np.ndarray]:
    """The compiled contact step of the point mass (rows n = z, t1 = x on flat ground)."""
    geom = np.array([[q[0], 0.0, q[1], 0.0, 0.0, 1.0, q[1], math.nan]])
    rows = np.zeros((3, 1, 2))
    rows[0, 0, 1] = 1.0
    rows[1, 0, 0] = 1.0
    q_out, v_out = np.zeros(2), np.zeros(2)
    contact_kernels.contact_step(
        np.eye(2) / mass,
        q,
        v,
        np.array([0.0, -g]),
        geom,
        rows,
        np.zeros(1, dtype=np.int64),
        1,
        np.zeros(3, dtype=np.int64),
        P,
        q_out,
        v_out,
        np.zeros((1, 3)),
        np.zeros(2),
    )
    return q_out, v_out


def _impact(mass: float, k: float, c: float, speed: float, t_end: float = 1.0) -> tuple[float, float]:
    """The point mass (no gravity) hits the ground at ``speed`` [m/s]: (rebound speed / impact speed, largest
    depth [m]); the kernel's step is checked against the reference's at every step."""
    model, cands = _point_mass(mass)
    model.gravity = pin.Motion.Zero()
    data = model.createData()
    sc = _scalars(k, c)
    P = sc.pack()
    q, v = np.array([0.0, 0.25 * speed * sc.dt_s]), np.array([0.0, -speed])
    deepest = 0.0
    for _ in range(int(t_end / sc.dt_s)):
        ref = reference_contact_step(model, data, q, v, np.zeros(2), cands, sc, FlatGround())
        qk, vk = _kernel_step(mass, q, v, P, g=0.0)
        assert np.allclose(qk, ref.q_next, rtol=0, atol=1e-12) and np.allclose(vk, ref.v_next, rtol=0, atol=1e-10)
        q, v = ref.q_next, ref.v_next
        deepest = min(deepest, q[1])
        if q[1] > 0.0 and v[1] > 0.0 and ref.impulses[0, 0] == 0.0:
            return v[1] / speed, -deepest
    return 0.0, -deepest  # it never came back above the surface


def _law_restitution(mass: float, k: float, c: float) -> float:
    """The same law, continuous and exact: m z'' = max(0, -k z - c z') below z = 0, from z' = -1 m/s; the speed
    when the force has fallen to zero (free motion from there on: it leaves the ground)."""

    def rhs(_t, y):
        return [y[1], max(0.0, -k * y[0] - c * y[1]) / mass]

    def released(_t, y):
        return -k * y[0] - c * y[1] if _t > 1e-6 else 1.0

    released.terminal, released.direction = True, -1.0
    sol = solve_ivp(rhs, (0.0, 1.0), [0.0, -1.0], events=released, rtol=1e-11, atol=1e-13, max_step=1e-4)
    return float(sol.y_events[0][0][1])


@pytest.mark.parametrize(("zeta", "e_law"), [(0.0, 1.0), (0.2, 0.572), (0.5, 0.298), (1.0, 0.135)])
def test_impact_restitution_follows_the_spring_damper_law(zeta, e_law):
    """A 5 kg mass hitting at 1 m/s a ground that yields 1 cm under its weight: the coefficient of restitution is
    the continuous spring-damper law's within 0.015 (the law's own, with the force released when k delta + c
    delta_dot falls to zero: 0.298 at zeta = 0.5, not the linear oscillator's 0.163); undamped the energy comes
    back (the step loses 1.2 % of the speed at omega dt = 0.016); kernel = reference at every step."""
    m, sink = 5.0, 0.01
    k = m * G / sink
    c = 2.0 * zeta * math.sqrt(k * m)
    e, depth = _impact(m, k, c, 1.0)
    assert _law_restitution(m, k, c) == pytest.approx(e_law, abs=1e-3)
    assert e == pytest.approx(e_law, abs=0.015)
    if zeta == 0.0:
        assert depth == pytest.approx(1.0 / math.sqrt(k / m), rel=0.01)  # v / omega


def test_point_mass_rests_at_its_static_sinkage():
    """At rest the mass sits m g / k deep (0.1 %), for any damping."""
    m, sink = 5.0, 0.012
    k = m * G / sink
    model, cands = _point_mass(m)
    data = model.createData()
    sc = _scalars(k, 2.0 * 0.7 * math.sqrt(k * m))
    q, v = np.array([0.0, 0.0]), np.zeros(2)
    for _ in range(4000):
        ref = reference_contact_step(model, data, q, v, np.zeros(2), cands, sc, FlatGround())
        q, v = ref.q_next, ref.v_next
    assert -q[1] == pytest.approx(sink, rel=1e-3)
    assert ref.impulses[0, 0] / sc.dt_s == pytest.approx(m * G, rel=1e-6)


# ---------------------------------------------------------------- the robot on the compliant ground
def _stand(robot, cfg: PlantConfig, t_end: float = 2.0) -> Plant:
    """The robot dropped onto its legs (pitch locked), hips and tail held at their start by a voltage PD."""
    plant = Plant(robot, cfg)
    q, v = drop_state(robot, 0.0)
    plant.set_state(q, v)
    idx = [robot.q_index(j) for j in ("hip_left", "hip_right", "tail")]
    ref = q[idx].copy()
    while plant.t < t_end:
        plant.set_voltages(np.clip(200.0 * (ref - plant.q[idx]) - 5.0 * plant.v[idx], -24.0, 24.0))
        for _ in range(4):
            plant.step()
    return plant


@pytest.mark.parametrize("sinkage", [0.005, 0.015])
def test_robot_standing_on_its_legs_sinks_the_setting(damped, sinkage):
    """Standing at rest on both legs the arcs sink the setting (0.5 %), carrying the whole weight; the body stands
    lower than on rigid ground by the same amount."""
    rigid = _stand(damped, PlantConfig(lock_pitch=True))
    soft = _stand(damped, PlantConfig(lock_pitch=True, ground_sinkage_m=sinkage))
    assert np.abs(soft.v).max() < 0.01  # at rest
    assert -soft.gaps[:2] == pytest.approx([sinkage, sinkage], rel=5e-3)
    assert np.all(soft.gaps[2:] > 0.05)  # nothing else touches
    weight = pin.computeTotalMass(soft.model) * G
    assert soft.contact_forces_world()[:2, 2].sum() == pytest.approx(weight, rel=5e-3)
    assert rigid.q[1] - soft.q[1] == pytest.approx(sinkage, rel=0.01)


def test_resting_on_any_support_the_depths_share_the_weight(robot):
    """The robot collapsed passively on its body corners and arcs: each contact's depth is its force / k, and the
    depths add up to twice the setting (the weight over one contact's stiffness)."""
    cfg = PlantConfig(lock_pitch=True, ground_sinkage_m=0.01)
    plant = Plant(robot, cfg)
    plant.set_state(*drop_state(robot, 0.0))
    while plant.t < 3.0:
        plant.step()
    k = ground_stiffness_n_per_m(plant.model, cfg)
    depth = np.maximum(-plant.gaps, 0.0)
    fz = plant.contact_forces_world()[:, 2]
    assert np.count_nonzero(fz > 1.0) >= 3
    assert fz == pytest.approx(k * depth, abs=0.05)
    assert depth.sum() == pytest.approx(2 * 0.01, rel=2e-3)


def test_ground_figures_from_the_setting(robot):
    cfg = PlantConfig(ground_sinkage_m=0.01, ground_damping_ratio=0.5)
    m = pin.computeTotalMass(robot.model)
    k = ground_stiffness_n_per_m(robot.model, cfg)
    assert k == pytest.approx(m * G / 0.02, rel=1e-3)
    assert ground_damping_ns_per_m(robot.model, cfg) == pytest.approx(0.5 * math.sqrt(2 * k * m))
    assert ground_stiffness_n_per_m(robot.model, PlantConfig()) == 0.0
    assert Plant(robot, PlantConfig()).step_scalars.ground_stiffness_n_per_m == 0.0


def _stance(robot, cfg: PlantConfig, t_end: float) -> np.ndarray:
    """(normal impulse, tangential impulse, material contact point's tangential speed) per contact step of the
    left arc in a passive stance from the paper's touchdown."""
    plant = Plant(robot, cfg)
    plant.set_state(*touchdown_state(robot, V, ALPHA, BETA, time_before_s=0.005))
    rows = []
    while plant.t < t_end:
        plant.step()
        lam = plant.contact_impulses[0]
        if lam[0] > 0 and plant.rim_psi[0] < 1.5 * math.pi - 1e-9:
            rows.append((lam[0], lam[1], float(plant._rows[1][0] @ plant.v)))
    return np.array(rows)


def test_no_slip_inside_the_friction_cone_and_slip_on_it(robot):
    """On the compliant ground the arc rolls without slip while the impulse is inside the cone (mu = 2: from the
    touchdown's tenth contact step on) and slides against the friction impulse on the cone (mu = 0.1)."""
    stick = _stance(robot, PlantConfig(motors_enabled=False, friction_coefficient=2.0, ground_sinkage_m=0.01), 0.1)
    assert len(stick) > 100
    inside = np.abs(stick[:, 1]) < 2.0 * stick[:, 0] * (1 - 1e-9)
    assert np.abs(stick[inside, 2]).max() < 1e-8  # inside the cone the contact point is at rest
    # the soft ground builds the normal force over a few steps: the touchdown's first steps slide on the cone
    assert inside[10:].all() and not inside[:3].all()
    slip = _stance(robot, PlantConfig(motors_enabled=False, friction_coefficient=0.1, ground_sinkage_m=0.01), 0.06)
    on_cone = np.abs(slip[:, 1]) >= 0.1 * slip[:, 0] * (1 - 1e-9)
    assert on_cone.mean() > 0.5
    assert np.all(slip[on_cone, 1] * slip[on_cone, 2] <= 1e-12)
    assert np.abs(slip[on_cone, 2]).max() > 0.05


def test_kernels_agree_with_the_reference_on_the_compliant_ground(robot):
    """Stance under drive voltages, then the tail at its stop on a slope, both on a 15 mm compliant ground."""
    cfg = PlantConfig(ground_sinkage_m=0.015, ground_damping_ratio=0.3)
    plant = Plant(robot, cfg)
    plant.set_state(*touchdown_state(robot, V, ALPHA, BETA))
    plant.set_voltages(np.array([6.0, 6.0, -3.0]))
    contacts, _ = _compare_contact_steps(plant, 300)
    assert contacts > 100
    plant = Plant(robot, cfg, terrain=slope_ground(math.radians(3.0)))
    plant.set_state(robot.nominal_configuration(z=0.3), np.zeros(robot.nv))
    plant.set_voltages(np.array([0.0, 0.0, 24.0]))
    contacts, stops = _compare_contact_steps(plant, 600)
    assert contacts > 50 and stops > 50
