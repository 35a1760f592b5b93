"""The pitch QP: its model is the robot's dynamics, it respects the tail's limits, and it says when it failed."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import HealthCheck, given, settings
from pitch_qp_cases import (  # tests/ is on sys.path (rootdir conftest)
    QP_STATES,
    TAIL_LIMITS_RAD,
    flight_arguments,
    model_of,
    solve_arguments_of,
)

from kangaroo_pin import load_robot
from kangaroo_pin.control.pitch_qp import (
    PitchModel,
    PitchQp,
    PitchQpConfig,
    build_problem,
    constrained_operator,
    pitch_model,
)

TAIL_LIMITS = TAIL_LIMITS_RAD


@pytest.fixture(scope="module")
def robot():
    return load_robot()


def _indices(robot):
    return robot.pitch_q_index, robot.v_index("tail"), (robot.v_index("hip_left"), robot.v_index("hip_right"))


def test_flight_model_conserves_centroidal_angular_momentum(robot):
    """In flight the model's accelerations keep dh_G/dt angular = 0 for any torques (gravity has no moment)."""
    m, d = robot.model, robot.create_data()
    ip, it, ih = _indices(robot)
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = robot.nominal_configuration(
            z=0.4, pitch=rng.uniform(-0.3, 0.3), hip=rng.uniform(-0.6, 0.4), tail=rng.uniform(0.1, 1.4)
        )
        v = rng.normal(size=robot.nv)
        tau = np.zeros(robot.nv)
        tau[[ih[0], ih[1], it]] = rng.uniform(-3, 3, 3)
        model = pitch_model(m, d, q, v, tau, ip=ip, it=it, ih=ih)
        qdd = pin.aba(m, d, q, v, tau)
        assert model.g0 == pytest.approx(qdd[ip], abs=1e-9) and model.a0 == pytest.approx(qdd[it], abs=1e-9)
        dh = pin.computeCentroidalMomentumTimeVariation(m, d, q, v, qdd)
        assert abs(dh.angular[1]) < 1e-9  # pitch axis: conserved
        # a torque correction changes the pitch acceleration as the model says
        dtau = np.zeros(robot.nv)
        dtau[it] = 0.7
        qdd2 = pin.aba(m, d, q, v, tau + dtau)
        assert qdd2[ip] - qdd[ip] == pytest.approx(0.7 * model.g_t, rel=1e-9, abs=1e-12)


def test_stance_model_keeps_the_contact_points_still(robot):
    m, d = robot.model, robot.create_data()
    ip, it, ih = _indices(robot)
    q = robot.nominal_configuration(z=0.18, hip=-0.3)
    v = np.zeros(robot.nv)
    pin.computeJointJacobians(m, d, q)
    pin.updateFramePlacements(m, d)
    rows = []
    for side in ("left", "right"):
        J = pin.getFrameJacobian(m, d, robot.frame_id(f"arc_centre_{side}"), pin.LOCAL_WORLD_ALIGNED)
        rows += [J[0] - 0.1 * J[4], J[2]]
    J = np.array(rows)
    tau = np.zeros(robot.nv)
    tau[it] = 1.0
    model = pitch_model(m, d, q, v, tau, ip=ip, it=it, ih=ih, contact_jacobian=J)
    M_upper = pin.crba(m, d, q)  # Pinocchio fills the upper triangle
    Minv = np.linalg.inv(np.triu(M_upper) + np.triu(M_upper, 1).T)
    K = constrained_operator(Minv, J)
    assert np.allclose(J @ K, 0.0, atol=1e-6)  # any torque: the contact points do not accelerate
    assert model.g_t != 0.0 and model.g_h != 0.0


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(QP_STATES)
def test_qp_never_violates_the_tail_limits(s):
    qp = PitchQp(PitchQpConfig())
    c = qp.config
    res = qp.solve(model_of(s), **solve_arguments_of(s))
    assert res.solved, res.status
    dt_t, dt_h = res.x
    tol = 1e-4
    assert s["tau_lo"] - tol <= dt_t <= s["tau_hi"] + tol  # the tail drive's torque limits
    assert -s["hip"] - tol <= dt_h <= s["hip"] + tol
    acc = s["a0"] + s["k_tt"] * dt_t + s["k_th"] * dt_h
    Th = c.stop_horizon_s
    pos = s["tail"] + s["tail_rate"] * Th + 0.5 * Th * Th * acc
    lo, hi = TAIL_LIMITS[0] + c.stop_margin_rad, TAIL_LIMITS[1] - c.stop_margin_rad
    # the tail accelerations any admissible correction could give
    ends = [
        s["a0"] + s["k_tt"] * t + s["k_th"] * hh for t in (s["tau_lo"], s["tau_hi"]) for hh in (-s["hip"], s["hip"])
    ]
    y_lo, y_hi = min(ends), max(ends)
    reach = [s["tail"] + s["tail_rate"] * Th + 0.5 * Th * Th * a for a in (y_lo, y_hi)]
    if reach[1] >= lo and reach[0] <= hi:  # the stop margin can be kept: it is
        assert lo - 1e-6 <= pos <= hi + 1e-6
        assert res.stop_reachable
    else:  # it cannot: the QP brakes as hard as it may, away from the near stop
        assert not res.stop_reachable
        assert acc == pytest.approx(y_hi if reach[1] < lo else y_lo, abs=1e-9 * (1 + abs(acc)))
        assert res.status == "braking at the tail stop"
    v_next = s["tail_rate"] + 0.002 * acc
    vmax = c.tail_velocity_limit_rad_per_s
    h2 = 0.5 * Th * Th
    s_lo, s_hi = (lo - s["tail"] - s["tail_rate"] * Th) / h2, (hi - s["tail"] - s["tail_rate"] * Th) / h2
    s_lo, s_hi = max(s_lo, y_lo), min(s_hi, y_hi)
    v_lo, v_hi = (-vmax - s["tail_rate"]) / 0.002, (vmax - s["tail_rate"]) / 0.002
    if res.stop_reachable and v_lo <= s_hi and v_hi >= s_lo:  # compatible with the stop: the speed limit holds
        assert abs(v_next) <= vmax + 1e-6


def test_qp_tracks_the_pitch_target_when_nothing_binds():
    qp = PitchQp(PitchQpConfig(w_tail=1e-9))
    model = PitchModel(0.0, -10.0, 0.0, 0.0, 50.0, 0.0)
    res = qp.solve(model, **flight_arguments())
    assert res.solved and res.active == ("hip_torque",)
    assert res.pitch_acc_predicted_rad_per_s2 == pytest.approx(res.pitch_acc_target_rad_per_s2, rel=1e-3)
    assert res.pitch_acc_target_rad_per_s2 == pytest.approx(-150.0 * 0.02)


def test_qp_reports_bad_inputs_as_unsolved_and_counts_them():
    qp = PitchQp()
    model = PitchModel(float("nan"), -10.0, 0.0, 0.0, 50.0, 0.0)
    res = qp.solve(model, **flight_arguments(pitch_rad=0.0))
    assert not res.solved and "non-finite" in res.status and np.all(np.isnan(res.x))
    res = qp.solve(
        PitchModel(0.0, -10.0, 0.0, 0.0, 50.0, 0.0),
        **flight_arguments(pitch_rad=0.0, tail_torque_bounds_nm=(2.0, -2.0)),
    )
    assert not res.solved and "tail_torque" in res.status
    assert qp.failures == 2 and qp.solves == 2


# ---------------------------------------------------------------- building the problem apart from solving it
def _state(**over):
    return flight_arguments(
        **{
            "pitch_rate_rad_per_s": 0.1,
            "tail_torque_bounds_nm": (-5.0, 4.0),
            "hip_torque_bounds_nm": (-2.0, 3.0),
            "stance": False,
            **over,
        }
    )


def test_built_problem_is_the_cost_and_rows_of_the_pitch_model():
    """P, q and A's first row against the pitch model: the cost w_p (pitch_acc - target)^2 + w_t x0^2 + w_h x1^2
    expanded by hand, the acceleration row along (k_tt, k_th), the torque boxes as given."""
    cfg = PitchQpConfig()
    m = PitchModel(g0=3.0, g_t=-12.0, g_h=4.0, a0=20.0, k_tt=60.0, k_th=-8.0)
    p = build_problem(cfg, m, **_state())
    target = -(cfg.kp_per_s2 * 0.02 + cfg.kd_per_s * 0.1)
    assert p.pitch_acc_target_rad_per_s2 == pytest.approx(target)
    wp = cfg.w_pitch
    P = np.array(
        [
            [2 * (wp * m.g_t**2 + cfg.w_tail), 2 * wp * m.g_t * m.g_h],
            [2 * wp * m.g_t * m.g_h, 2 * (wp * m.g_h**2 + cfg.w_hip)],
        ]
    )
    qv = 2 * wp * (m.g0 - target) * np.array([m.g_t, m.g_h])
    assert np.allclose(p.P_upper, (P[0, 0], P[0, 1], P[1, 1]), rtol=1e-12)
    assert np.allclose(p.q, qv, rtol=1e-12)
    # 1/2 x'Px + q'x equals the cost up to a constant, at any x
    rng = np.random.default_rng(1)
    x = rng.normal(size=(5, 2))
    cost = wp * (m.g0 + x @ (m.g_t, m.g_h) - target) ** 2 + cfg.w_tail * x[:, 0] ** 2 + cfg.w_hip * x[:, 1] ** 2
    quad = 0.5 * np.einsum("ni,ij,nj->n", x, P, x) + x @ qv
    assert np.allclose(cost - quad, (cost - quad)[0], rtol=0, atol=1e-9)
    nk = math.hypot(m.k_tt, m.k_th)
    assert p.accel_row == pytest.approx((m.k_tt / nk, m.k_th / nk), rel=1e-12)
    assert p.lower[1:] == (-5.0, -2.0) and p.upper[1:] == (4.0, 3.0)
    assert p.lower[0] <= p.upper[0] and p.braking_x is None and not p.error
    # stance: the tail's weight is the stance one
    ps = build_problem(cfg, m, **_state(stance=True))
    assert ps.P_upper[0] == pytest.approx(2 * (wp * m.g_t**2 + cfg.w_tail_stance))


def test_built_acceleration_row_keeps_the_tail_off_its_stops():
    """The acceleration row's interval, mapped back to the tail's position over the stop horizon, lies inside
    the stops less the margin (and its velocity over the tick inside the velocity limit)."""
    cfg = PitchQpConfig()
    m = PitchModel(0.0, -10.0, 2.0, 5.0, 50.0, 3.0)
    for tail, rate in ((0.2, -3.0), (1.3, 4.0), (0.8, 0.0)):
        p = build_problem(cfg, m, **_state(tail_rad=tail, tail_rate_rad_per_s=rate))
        assert p.braking_x is None
        nk = math.hypot(m.k_tt, m.k_th)
        y = [m.a0 + nk * b for b in (p.lower[0], p.upper[0])]  # tail accelerations at the row's bounds
        Th = cfg.stop_horizon_s
        pos = [tail + rate * Th + 0.5 * Th * Th * a for a in y]
        assert TAIL_LIMITS[0] + cfg.stop_margin_rad - 1e-9 <= min(pos)
        assert max(pos) <= TAIL_LIMITS[1] - cfg.stop_margin_rad + 1e-9
        assert all(abs(rate + 0.002 * a) <= cfg.tail_velocity_limit_rad_per_s + 1e-9 for a in y)


def test_built_problem_brakes_or_reports_instead_of_solving():
    cfg = PitchQpConfig()
    m = PitchModel(0.0, -10.0, 0.0, 0.0, 50.0, 0.0)
    # racing into the upper stop: no admissible torque keeps the margin -> the braking corner, no QP
    p = build_problem(cfg, m, **_state(tail_rad=1.5, tail_rate_rad_per_s=20.0, hip_torque_bounds_nm=(0.0, 0.0)))
    assert p.braking_x == (-5.0, 0.0) and p.pinned == (False, True)
    qp = PitchQp(cfg)
    res = qp.solve_problem(p)
    assert res.solved and not res.stop_reachable and res.status == "braking at the tail stop"
    assert res.x.tolist() == [-5.0, 0.0]
    bad = build_problem(cfg, m, **_state(tail_torque_bounds_nm=(1.0, -1.0)))
    assert "tail_torque" in bad.error and bad.error_constraints == ("tail_torque",)
    assert "non-finite" in build_problem(cfg, m, **_state(tail_rad=math.nan)).error
    assert not qp.solve_problem(bad).solved and qp.failures == 1 and qp.solves == 2


def test_solve_is_build_then_solve_problem():
    m = PitchModel(3.0, -12.0, 4.0, 20.0, 60.0, -8.0)
    a, b = PitchQp(), PitchQp()
    for k in range(5):
        s = _state(pitch_rad=0.01 * k, stance=bool(k % 2))
        r1 = a.solve(m, **s)
        r2 = b.solve_problem(build_problem(b.config, m, **s))
        assert r1.solved and np.array_equal(r1.x, r2.x) and r1.active == r2.active


# ---------------------------------------------------------------- OSQP: the fast path and the public API
def test_osqp_internals_still_fit_the_fast_path():
    """PitchQp drives OSQP's compiled solver object (benchmarks/bench_qp_api.py: the public wrapper costs ~17 us a
    tick more). This fails when an OSQP release changes what that path relies on: the object and its methods,
    their keyword names, the info fields, the infinity constant; and the fast path must give the public API's
    solutions bit for bit."""
    import inspect

    import osqp

    from kangaroo_pin.control import pitch_qp

    qp = PitchQp()
    assert pitch_qp.fast_path_available(qp._solver), "OSQP()._solver lacks " + str(pitch_qp.FAST_PATH_ATTRIBUTES)
    assert qp._osqp_solve is pitch_qp._osqp_solve_private
    assert float(osqp.constant("OSQP_INFTY")) == pitch_qp.OSQP_INFINITY
    ext = qp._solver._solver
    for method, names in (("update_data_vec", ("q", "l", "u")), ("update_data_mat", ("P_x", "P_i", "A_x", "A_i"))):
        doc = getattr(ext, method).__doc__ or ""
        try:
            params = set(inspect.signature(getattr(ext, method)).parameters)
        except (TypeError, ValueError):  # a compiled function without a signature: its docstring names them
            params = {n for n in names if f" {n}: " in doc}
        assert set(names) <= params, (method, params, doc)
    for field in ("status_val", "status", "solve_time", "prim_res", "dual_res", "iter"):
        assert hasattr(ext.info, field), field
    # the same problems through both paths: bit-identical solutions
    fast, public = PitchQp(), PitchQp()
    public._osqp_solve = pitch_qp._osqp_solve_public
    rng = np.random.default_rng(2)
    for _ in range(50):
        m = PitchModel(*rng.uniform(-30, 30, 3), rng.uniform(-100, 100), rng.uniform(5, 100), rng.uniform(-20, 20))
        s = _state(pitch_rad=rng.uniform(-0.2, 0.2), tail_rad=rng.uniform(0.3, 1.2), stance=bool(rng.integers(2)))
        r1, r2 = fast.solve(m, **s), public.solve(m, **s)
        assert r1.solved == r2.solved and np.array_equal(r1.x, r2.x) and r1.iterations == r2.iterations
