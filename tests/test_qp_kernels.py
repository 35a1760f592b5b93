"""The pitch QP's exact solve (control/qp_kernels.py): the compiled kernel equals its readable reference (KKT
systems over the active sets) within 1e-12, both equal OSQP within OSQP's own tolerances, and the kernel's answer
meets the KKT conditions, on the problems of a closed-loop run and on random ones (every active set)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pitch_qp_cases import QP_STATES, model_of, solve_arguments_of  # tests/ is on sys.path (rootdir conftest)

from kangaroo_pin.control.controller import Controller, ControllerConfig
from kangaroo_pin.control.pitch_qp import (
    OSQP_EPS_ABS,
    OSQP_EPS_REL,
    OSQP_INFINITY,
    PitchModel,
    PitchQp,
    PitchQpConfig,
    PitchQpProblem,
    QpResult,
    build_problem,
)
from kangaroo_pin.control.qp_kernels import INFINITY, STATUS_SOLVED, solve_exact, solve_exact_reference
from kangaroo_pin.errors import ParameterError
from kangaroo_pin.sim.backend_sim import SimBackend, SimConfig


def _arrays(p: PitchQpProblem) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    P = np.array([[p.P_upper[0], p.P_upper[1]], [p.P_upper[1], p.P_upper[2]]])
    A = np.array([[p.accel_row[0], p.accel_row[1]], [1.0, 0.0], [0.0, 1.0]])
    return P, np.array(p.q), A, np.array(p.lower), np.array(p.upper)


def _kernel(p: PitchQpProblem) -> tuple[int, np.ndarray, np.ndarray, float, float]:
    st_, x0, x1, y0, y1, y2, prim, dual = solve_exact(*p.P_upper, *p.q, *p.accel_row, *p.lower, *p.upper)
    return st_, np.array([x0, x1]), np.array([y0, y1, y2]), prim, dual


def _osqp_tolerance(p: PitchQpProblem, x: np.ndarray, y: np.ndarray) -> float:
    """How far OSQP's answer may lie from the exact one [N m]: its termination criteria (eps_abs + eps_rel times
    the scale of the residual's terms, dual and primal) carried to x through P's smallest eigenvalue."""
    P, q, A, _, _ = _arrays(p)
    lam = np.linalg.eigvalsh(P)
    dual = OSQP_EPS_ABS + OSQP_EPS_REL * max(np.abs(P @ x).max(), np.abs(q).max(), np.abs(A.T @ y).max())
    prim = OSQP_EPS_ABS + OSQP_EPS_REL * np.abs(A @ x).max()
    return 4.0 * (dual / lam[0] + prim * (1.0 + lam[1] / lam[0]))


def _check_kkt(p: PitchQpProblem, x: np.ndarray, y: np.ndarray, prim: float, dual: float) -> None:
    """Primal feasibility, stationarity, the multipliers' signs and complementary slackness, to rounding."""
    P, q, A, lo, up = _arrays(p)
    ax = A @ x
    scale_b = 1.0 + np.maximum(np.abs(np.clip(lo, -1e3, 1e3)), np.abs(np.clip(up, -1e3, 1e3)))
    assert np.all(ax >= lo - 1e-9 * scale_b) and np.all(ax <= up + 1e-9 * scale_b)
    g = P @ x + q + A.T @ y
    scale = 1.0 + np.abs(q).max() + np.abs(P @ x).max() + np.abs(A.T @ y).max()
    assert np.abs(g).max() <= 1e-9 * scale and dual <= 1e-9 * scale and prim <= 1e-9 * scale_b.max()
    at = [abs(ax[i] - lo[i]) <= 1e-9 * scale_b[i] or abs(ax[i] - up[i]) <= 1e-9 * scale_b[i] for i in range(3)]
    if all(at):
        return  # a degenerate vertex (three bounds through x): its multipliers are not unique, nor their signs
    for i in range(3):
        at_lo, at_up = abs(ax[i] - lo[i]) <= 1e-9 * scale_b[i], abs(ax[i] - up[i]) <= 1e-9 * scale_b[i]
        if y[i] > 1e-9 * scale:
            assert at_up, (i, y, ax, up)
        if y[i] < -1e-9 * scale:
            assert at_lo, (i, y, ax, lo)


@pytest.fixture(scope="module")
def recorded() -> list[tuple[PitchQpProblem, QpResult]]:
    """(problem, OSQP's answer) of every QP of 1.2 s of a closed-loop run driven by OSQP."""
    cfg = ControllerConfig(mode="closed-loop")
    cfg = dataclasses.replace(cfg, qp=dataclasses.replace(cfg.qp, solver="osqp"))
    backend = SimBackend(SimConfig(keep_truth_log=False))
    ctl = Controller(cfg)
    seen: list[tuple[PitchQpProblem, QpResult]] = []
    solve = ctl.qp.solve_problem

    def record(p: PitchQpProblem) -> QpResult:
        r = solve(p)
        seen.append((p, r))
        return r

    ctl.qp.solve_problem = record  # type: ignore[method-assign]
    s = backend.reset(0)
    for _ in range(600):
        s = backend.step(ctl.step(s))
    return [(p, r) for p, r in seen if not p.error and p.braking_x is None]


def test_infinity_is_the_problems_infinity() -> None:
    assert INFINITY == OSQP_INFINITY


def test_kernel_equals_reference_and_osqp_on_a_closed_loop_run(recorded) -> None:
    assert len(recorded) > 500
    pinned = sum(p.pinned[0] or p.pinned[1] for p, _ in recorded)
    assert pinned > 100  # stance (tail pinned) and flight (hips pinned) ticks both seen
    for p, r in recorded:
        st_ref, x_ref, _ = solve_exact_reference(p.P_upper, p.q, p.accel_row, p.lower, p.upper)
        st_k, x, y, prim, dual = _kernel(p)
        assert st_ref == st_k == STATUS_SOLVED
        assert np.abs(x - x_ref).max() <= 1e-12 * max(1.0, np.abs(x_ref).max())
        _check_kkt(p, x, y, prim, dual)
        assert r.solved
        x_osqp = r.x - np.array(p.fixed_nm)
        assert np.abs(x_osqp - x).max() <= _osqp_tolerance(p, x, y)


def _random_problem(rng: np.random.Generator) -> PitchQpProblem:
    """A feasible problem of the QP's shape: P positive definite over six decades, a unit first row at any angle,
    bounds around a feasible point, some of them one-point (pinned), some absent."""
    L = rng.normal(size=(2, 2)) * rng.choice([0.1, 1.0, 10.0, 100.0])
    P = L @ L.T + np.diag(rng.uniform(0.01, 1.0, 2))
    q = rng.normal(size=2) * rng.choice([1.0, 10.0, 1000.0])
    angle = rng.uniform(0.0, 2.0 * math.pi)
    row = (math.cos(angle), math.sin(angle))
    A = np.array([[row[0], row[1]], [1.0, 0.0], [0.0, 1.0]])
    z = A @ (3.0 * rng.normal(size=2))
    lo = z - rng.exponential(2.0, 3) * (rng.random(3) < 0.8)
    up = z + rng.exponential(2.0, 3) * (rng.random(3) < 0.8)
    lo[rng.random(3) < 0.1] = -OSQP_INFINITY
    up[rng.random(3) < 0.1] = OSQP_INFINITY
    return PitchQpProblem(0.0, (P[0, 0], P[0, 1], P[1, 1]), (q[0], q[1]), row, tuple(lo), tuple(up))


def test_kernel_equals_reference_and_meets_kkt_on_random_problems() -> None:
    rng = np.random.default_rng(7)
    active_sets: set[tuple[int, ...]] = set()
    for _ in range(1500):
        p = _random_problem(rng)
        st_ref, x_ref, y_ref = solve_exact_reference(p.P_upper, p.q, p.accel_row, p.lower, p.upper)
        st_k, x, y, prim, dual = _kernel(p)
        assert st_ref == st_k == STATUS_SOLVED
        assert np.abs(x - x_ref).max() <= 1e-12 * max(1.0, np.abs(x_ref).max())
        _check_kkt(p, x, y, prim, dual)
        _check_kkt(p, x_ref, y_ref, 0.0, 0.0)
        active_sets.add(tuple(int(i) for i in np.flatnonzero(y)))
    assert active_sets == {(), (0,), (1,), (2,), (0, 1), (0, 2), (1, 2)}  # every kind of answer seen


def test_osqp_agrees_with_the_exact_solve_within_its_tolerance_on_random_problems() -> None:
    rng = np.random.default_rng(11)
    compared = 0
    for _ in range(300):
        p = _random_problem(rng)
        _, x, y, _, _ = _kernel(p)
        r = PitchQp(PitchQpConfig(solver="osqp")).solve_problem(p)
        if not r.solved:  # OSQP's ADMM sometimes stops at max_iter on the wider random problems
            continue
        compared += 1
        assert np.abs(r.x - x).max() <= _osqp_tolerance(p, x, y)
    assert compared > 250


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(QP_STATES)
def test_exact_and_osqp_solvers_give_the_same_answer_on_built_problems(s) -> None:
    """Through PitchQp on problems build_problem makes (pins, braking, the acceleration row): the same verdict,
    corrections within OSQP's tolerance, the same predicted pitch acceleration to that tolerance."""
    p = build_problem(PitchQpConfig(), model_of(s), **solve_arguments_of(s))
    exact = PitchQp(PitchQpConfig(solver="exact")).solve_problem(p)
    ref = PitchQp(PitchQpConfig(solver="osqp")).solve_problem(p)
    assert exact.solved and exact.iterations == 0
    if not ref.solved:
        return
    if p.braking_x is not None:
        assert np.array_equal(exact.x, ref.x)
        return
    _, x, y, _, _ = _kernel(p)
    tol = _osqp_tolerance(p, x, y)
    assert np.abs(exact.x - ref.x).max() <= tol
    assert exact.pitch_acc_predicted_rad_per_s2 == pytest.approx(
        ref.pitch_acc_predicted_rad_per_s2, abs=tol * (abs(p.pitch_row[1]) + abs(p.pitch_row[2])) + 1e-12
    )


def test_solver_is_checked() -> None:
    with pytest.raises(ParameterError, match="valid solvers: exact, osqp"):
        PitchQpConfig(solver="qpoases")
    assert PitchQpConfig().solver == "exact"


def _same_answer(fused: QpResult, ref: QpResult) -> None:
    """The fused call's answer is the readable path's: the same verdict, status and active set, the numbers
    within 1e-12."""
    assert (fused.solved, fused.status, fused.active, fused.stop_reachable) == (
        ref.solved,
        ref.status,
        ref.active,
        ref.stop_reachable,
    )
    assert fused.pitch_acc_target_rad_per_s2 == ref.pitch_acc_target_rad_per_s2
    if ref.solved:
        assert np.abs(fused.x - ref.x).max() <= 1e-12 * max(1.0, np.abs(ref.x).max())
        pred = ref.pitch_acc_predicted_rad_per_s2
        assert abs(fused.pitch_acc_predicted_rad_per_s2 - pred) <= 1e-12 * max(1.0, abs(pred))


@pytest.fixture(scope="module")
def recorded_calls() -> list[tuple[PitchModel, dict]]:
    """(model, keyword arguments) of every PitchQp.solve call of 1.2 s of a closed-loop run (the exact solver)."""
    backend = SimBackend(SimConfig(keep_truth_log=False))
    ctl = Controller(ControllerConfig(mode="closed-loop"))
    seen: list[tuple[PitchModel, dict]] = []
    solve = ctl.qp.solve

    def record(model: PitchModel, **kwargs) -> QpResult:
        seen.append((model, kwargs))
        return solve(model, **kwargs)

    ctl.qp.solve = record  # type: ignore[method-assign]
    s = backend.reset(1)
    for _ in range(600):
        s = backend.step(ctl.step(s))
    return seen


def test_fused_build_and_solve_equals_build_then_solve_on_a_closed_loop_run(recorded_calls) -> None:
    assert len(recorded_calls) > 500
    fused, ref = PitchQp(), PitchQp()
    for model, kwargs in recorded_calls:
        _same_answer(fused.solve(model, **kwargs), ref.solve_problem(build_problem(ref.config, model, **kwargs)))
    assert (fused.solves, fused.failures) == (ref.solves, ref.failures)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    QP_STATES,
    st.sampled_from([(0.0, 0.0), (0.0, 0.5 * math.pi), (0.3, 0.2)]),
    st.sampled_from([None, "nan", "bounds"]),
)
def test_fused_build_and_solve_equals_build_then_solve(s, hip_box, bad) -> None:
    """On built problems of every kind: pinned boxes, braking corners, inconsistent bounds and non-finite data."""
    model = model_of(s)
    kwargs = solve_arguments_of(s) | {
        "target_rad": 0.05,
        "hip_torque_bounds_nm": (hip_box[0] * -s["hip"], hip_box[1] * s["hip"]) if bad != "bounds" else (1.0, -1.0),
    }
    if bad == "nan":
        kwargs["tail_rad"] = math.nan
    fused, ref = PitchQp(), PitchQp()
    _same_answer(fused.solve(model, **kwargs), ref.solve_problem(build_problem(ref.config, model, **kwargs)))
    assert (fused.solves, fused.failures) == (ref.solves, ref.failures)
