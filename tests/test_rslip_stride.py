"""R-SLIP strides: lift-off event, agreement with an independent scipy integration, failures, input checks."""

from __future__ import annotations

import math

import numpy as np
import pytest
import sympy as sp  # noqa: E402
from scipy.integrate import solve_ivp

from kangaroo_pin.errors import KangarooError, ParameterError, StrideFailure
from kangaroo_pin.params import RSlipParams
from kangaroo_pin.rslip import FailureCause, StrideResult, stride, touchdown_state
from kangaroo_pin.rslip import integrator as integ
from kangaroo_pin.rslip.stride import param_vector

D = math.radians
P = RSlipParams()


@pytest.fixture(scope="module")
def reference_rhs():
    """Right-hand side from Lagrange's equations derived by sympy, solved with numpy (independent of dynamics.py)."""
    th, ph, thd, phd = sp.symbols("theta phi thetadot phidot", real=True)
    m, r, l, k, g, phi0 = P.mass_kg, P.rim_radius_m, P.l_bar_m, P.stiffness_nm_per_rad, P.gravity_m_per_s2, P.phi0_rad
    x = r * (ph - th) - r * sp.cos(ph - th) + l * sp.cos(th)
    y = r + r * sp.sin(ph - th) + l * sp.sin(th)
    q, qd = [th, ph], [thd, phd]
    xd = sum(sp.diff(x, a) * b for a, b in zip(q, qd))
    yd = sum(sp.diff(y, a) * b for a, b in zip(q, qd))
    lag = sp.Rational(1, 2) * m * (xd**2 + yd**2) - sp.Rational(1, 2) * k * (phi0 - ph) ** 2 - m * g * y
    mm = sp.Matrix(2, 2, lambda i, j: sp.diff(lag, qd[i], qd[j]))
    cc = sp.Matrix([sp.diff(lag, q[i]) - sum(sp.diff(lag, qd[i], q[j]) * qd[j] for j in range(2)) for i in range(2)])
    fm = sp.lambdify((th, ph, thd, phd), mm.tolist(), "math")
    fc = sp.lambdify((th, ph, thd, phd), cc.tolist(), "math")

    def rhs(t, s):
        a = np.linalg.solve(np.array(fm(*s), dtype=float), np.array(fc(*s), dtype=float).ravel())
        return [s[2], s[3], a[0], a[1]]

    return rhs


def _reference_stride(rhs, v, alpha, beta, rtol=1e-13):
    """Stance by DOP853 with event location, flight in closed form, all written independently here."""
    y0 = touchdown_state(v, alpha, beta)
    r, l, phi0, g = P.rim_radius_m, P.l_bar_m, P.phi0_rad, P.gravity_m_per_s2

    def ev(t, s):
        return s[1] - phi0

    ev.terminal = True
    ev.direction = 1.0  # the spring compresses (phi < phi0) and lift-off is phi coming back up through phi0
    sol = solve_ivp(rhs, (0.0, 1.0), y0, method="DOP853", rtol=rtol, atol=1e-14, events=ev)
    t_lo = float(sol.t_events[0][0])
    th, ph, thd, phd = sol.y_events[0][0]
    th0 = y0[0]
    x = r * (ph - phi0 - th + th0) - r * math.cos(ph - th) + l * math.cos(th)
    z = r + r * math.sin(ph - th) + l * math.sin(th)
    # velocity by a numerical derivative of Eq. (1) along the solution direction
    eps = 1e-7
    xp = (
        r * (ph + eps * phd - phi0 - th - eps * thd + th0)
        - r * math.cos(ph - th + eps * (phd - thd))
        + l * math.cos(th + eps * thd)
    )
    xm = (
        r * (ph - eps * phd - phi0 - th + eps * thd + th0)
        - r * math.cos(ph - th - eps * (phd - thd))
        + l * math.cos(th - eps * thd)
    )
    zp = r + r * math.sin(ph - th + eps * (phd - thd)) + l * math.sin(th + eps * thd)
    zm = r + r * math.sin(ph - th - eps * (phd - thd)) + l * math.sin(th - eps * thd)
    vx, vz = (xp - xm) / (2 * eps), (zp - zm) / (2 * eps)
    z_td = r * (1 + math.sin(beta))
    vz_td = -math.sqrt(vz * vz + 2 * g * (z - z_td))
    t_f = (vz - vz_td) / g
    return {"t_lo": t_lo, "phi_lo": ph, "t_f": t_f, "alpha_next": math.atan2(-vz_td, vx), "x": x, "z": z}


def test_liftoff_event_located_to_1e9_s(reference_rhs):
    ref = _reference_stride(reference_rhs, 1.5, D(44), D(58))
    res = stride(1.5, D(44), D(58), history=True)
    assert res.ok
    assert abs(res.stance_time_s - ref["t_lo"]) < 1e-9
    # and the event really is the spring back at rest
    assert res.phi_rad[-1] == pytest.approx(P.phi0_rad, abs=1e-9)
    assert res.t_s[-1] == res.stance_time_s


@pytest.mark.parametrize("v,alpha_deg,beta_deg", [(1.5, 44.0, 58.0), (1.8, 30.0, 53.0), (2.5, 20.0, 45.0)])
def test_stride_agrees_with_independent_scipy_integration(reference_rhs, v, alpha_deg, beta_deg):
    ref = _reference_stride(reference_rhs, v, D(alpha_deg), D(beta_deg))
    res = stride(v, D(alpha_deg), D(beta_deg), history=False)
    assert res.ok
    assert res.stance_time_s == pytest.approx(ref["t_lo"], rel=1e-8)
    assert res.flight_time_s == pytest.approx(ref["t_f"], rel=1e-6)
    assert res.next_alpha_rad == pytest.approx(ref["alpha_next"], abs=1e-7)
    assert res.next_speed_m_per_s == pytest.approx(v, rel=1e-8)


def test_step_refinement_changes_the_stance_time_below_1e10():
    a = stride(1.5, D(44), D(58), history=False)
    for step in (a.stance_time_s / 300, 0.1):  # 100x finer; and a 0.1 s step, which the energy check refines
        b = stride(1.5, D(44), D(58), history=False, step_s=step)
        assert abs(a.stance_time_s - b.stance_time_s) < 1e-10 * a.stance_time_s
        assert abs(a.next_alpha_rad - b.next_alpha_rad) < 1e-10


def test_default_condition_figures():
    """Our computed figures for the paper's condition (regression; see docs/rslip.md)."""
    res = stride(1.5, D(44), D(58))
    assert isinstance(res, StrideResult) and res.ok
    assert res.stance_time_s == pytest.approx(0.143955, abs=2e-6)
    assert res.flight_time_s == pytest.approx(0.201074, abs=2e-6)
    assert res.period_s == pytest.approx(res.stance_time_s + res.flight_time_s)
    assert math.degrees(res.liftoff_angle_rad) == pytest.approx(79.116, abs=2e-3)
    assert math.degrees(res.next_alpha_rad) == pytest.approx(44.582, abs=2e-3)
    assert res.apex_height_m > P.rim_radius_m * (1 + math.sin(D(58)))
    assert res.min_ground_force_n >= 0.0
    assert res.mean_forward_speed_m_per_s == pytest.approx(res.stride_length_m / res.period_s)


def test_histories_are_consistent():
    res = stride(1.5, D(44), D(58), history_points=200)
    assert res.t_s.shape == (201,) and res.theta_rad.shape == (201,)
    np.testing.assert_allclose(np.diff(res.t_s), res.stance_time_s / 200, rtol=1e-9)
    r, beta = P.rim_radius_m, D(58)
    assert res.com_x_m[0] == pytest.approx(-r * math.cos(beta))
    assert res.com_z_m[0] == pytest.approx(r * (1 + math.sin(beta)))
    # flight starts where stance ended and ends at the touchdown height
    assert res.flight_com_x_m[0] == pytest.approx(res.com_x_m[-1])
    assert res.flight_com_z_m[0] == pytest.approx(res.com_z_m[-1])
    assert res.flight_com_z_m[-1] == pytest.approx(r * (1 + math.sin(beta)), abs=1e-12)
    assert res.flight_com_z_m.max() == pytest.approx(res.apex_height_m, abs=1e-4)
    lean = stride(1.5, D(44), D(58), history=False)
    assert lean.t_s is None and lean.flight_com_x_m is None
    assert lean.stance_time_s == res.stance_time_s


@pytest.mark.parametrize(
    "kwargs,cause",
    [
        (
            {"v": 2.0, "a": 85.0, "b": 65.0, "params": RSlipParams(stiffness_nm_per_rad=2.0)},
            FailureCause.MASS_HITS_GROUND,
        ),  # a very soft spring, steep and fast: the hip is driven into the ground
        ({"v": 0.5, "a": 80.0, "b": 58.0}, FailureCause.MOTION_REVERSED),  # slow, steep: falls back
        ({"v": 1.5, "a": 44.0, "b": 58.0, "max_stance_time_s": 0.05}, FailureCause.NO_LIFTOFF),
        (
            {"v": 1.5, "a": 44.0, "b": 58.0, "params": RSlipParams(stiffness_nm_per_rad=16.2)},
            FailureCause.NEXT_TOUCHDOWN_NOT_REACHED,
        ),  # one leg's stiffness: too weak a rebound
        ({"v": 0.5, "a": 5.0, "b": 75.0}, FailureCause.NEXT_TOUCHDOWN_NOT_REACHED),  # high hip, flat: never back up
        ({"v": 1.5, "a": 25.0, "b": 5.0}, FailureCause.LEG_SINGULAR),  # low hip: contact, joint and hip line up
        (
            {"v": 1.0, "a": 44.0, "b": 58.0, "params": RSlipParams(stiffness_nm_per_rad=2.0)},
            FailureCause.LEG_SINGULAR,
        ),  # a very soft spring collapses into the dead point
        ({"v": 1.5, "a": 44.0, "b": 58.0, "step_s": 5e-7}, FailureCause.INTEGRATION_INACCURATE),  # step budget spent
    ],
)
def test_each_failure_cause(kwargs, cause):
    kw = dict(kwargs)
    v, a, b = kw.pop("v"), kw.pop("a"), kw.pop("b")
    res = stride(v, D(a), D(b), history=False, **kw)
    assert res.cause is cause
    assert not res.ok
    assert math.isnan(res.next_alpha_rad) and math.isnan(res.period_s)
    with pytest.raises(StrideFailure) as info:
        stride(v, D(a), D(b), history=False, raise_on_failure=True, **kw)
    assert info.value.cause is cause
    assert cause.value in str(info.value)


def test_ground_pull_detected_when_the_spring_extends():
    """With the spring compressed F_z = z K (phi0 - phi) / (r l (cos th + sin ph)) > 0; a touchdown always
    compresses it. A constructed state with the spring extending must be caught as a pulling contact."""
    beta = D(58)
    y0 = touchdown_state(1.5, D(44), beta)
    y0[3] = -y0[3]  # phi_dot > 0: the spring opens up
    out = integ.stance_kernel(y0, param_vector(P, beta), 5e-3, 1.0)
    assert out[integ.OUT_STATUS] == integ.PULLING
    normal = integ.stance_kernel(touchdown_state(1.5, D(44), beta), param_vector(P, beta), 5e-3, 1.0)
    assert normal[integ.OUT_STATUS] == integ.OK and normal[integ.OUT_MIN_FZ] >= 0.0


@pytest.mark.parametrize(
    "v,a,b,needle",
    [
        (0.0, 44.0, 58.0, "(0.0, 100.0] m/s"),
        (-1.0, 44.0, 58.0, "(0.0, 100.0] m/s"),
        (1.5, 0.0, 58.0, "(0, 90) deg"),
        (1.5, 90.0, 58.0, "(0, 90) deg"),
        (1.5, -5.0, 58.0, "(0, 90) deg"),
        (1.5, 44.0, 90.0, "arc cannot touch down"),
        (1.5, 44.0, 120.0, "(0, 90) deg"),
        (1.5, 44.0, 0.0, "(0, 90) deg"),
        (float("nan"), 44.0, 58.0, "valid range"),
    ],
)
def test_invalid_inputs_raise_with_the_valid_range(v, a, b, needle):
    with pytest.raises(ParameterError) as info:
        stride(v, D(a), D(b))
    assert needle in str(info.value)
    assert isinstance(info.value, KangarooError)


def test_beta_range_follows_zeta():
    """With zeta > 90 deg the spring joint sits low and small landing angles put the contact before it."""
    wide = RSlipParams(zeta_rad=D(120.0))
    with pytest.raises(ParameterError, match=r"\(30, 90\) deg"):
        stride(1.5, D(44), D(20), wide)
