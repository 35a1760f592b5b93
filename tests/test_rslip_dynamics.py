"""R-SLIP stance dynamics: Eq. (2) re-derived, EOM against independent evaluations, energy conservation."""

from __future__ import annotations

import math

import numpy as np
import pytest
import sympy as sp  # noqa: E402

from kangaroo_pin.params import RSlipParams
from kangaroo_pin.rslip import dynamics as dyn
from kangaroo_pin.rslip import integrator as integ
from kangaroo_pin.rslip.stride import default_step_s, param_vector, touchdown_state

P = RSlipParams()
M_, R_, L_, K_, G_, PHI0_ = (
    P.mass_kg,
    P.rim_radius_m,
    P.l_bar_m,
    P.stiffness_nm_per_rad,
    P.gravity_m_per_s2,
    P.phi0_rad,
)


@pytest.fixture(scope="module")
def symbolic():
    """Eq. (1) and T, V, Lagrange's equations by sympy (velocity symbols shared by T and the derivatives)."""
    th, ph, thd, phd, m, r, l, k, g, phi0, th0 = sp.symbols(
        "theta phi thetadot phidot m r l K g phi0 theta0", real=True
    )
    x = r * (ph - phi0 - th + th0) - r * sp.cos(ph - th) + l * sp.cos(th)
    y = r + r * sp.sin(ph - th) + l * sp.sin(th)
    q = [th, ph]
    qd = [thd, phd]
    xd = sum(sp.diff(x, qi) * qdi for qi, qdi in zip(q, qd))
    yd = sum(sp.diff(y, qi) * qdi for qi, qdi in zip(q, qd))
    T = sp.Rational(1, 2) * m * (xd**2 + yd**2)
    V = sp.Rational(1, 2) * k * (phi0 - ph) ** 2 + m * g * y
    L = T - V
    # d/dt dL/dqd_i = sum_j d2L/dqd_i dqd_j qdd_j + sum_j d2L/dqd_i dq_j qd_j
    Mq = sp.Matrix(2, 2, lambda i, j: sp.diff(L, qd[i], qd[j]))
    c = sp.Matrix([sp.diff(L, q[i]) - sum(sp.diff(L, qd[i], q[j]) * qd[j] for j in range(2)) for i in range(2)])
    args = (th, ph, thd, phd, m, r, l, k, g, phi0)
    return {
        "sym": (th, ph, thd, phd, m, r, l, k, g, phi0, th0),
        "T": T,
        "V": V,
        "M": sp.lambdify(args, Mq, "numpy"),
        "c": sp.lambdify(args, c, "numpy"),
    }


def test_kinetic_energy_matches_printed_eq2(symbolic):
    th, ph, thd, phd, m, r, l, *_ = symbolic["sym"]
    t_paper = m * (
        r**2 * (1 + sp.sin(ph - th)) * (phd - thd) ** 2
        + r * l * (sp.cos(ph) - sp.sin(th)) * (phd * thd - thd**2)
        + sp.Rational(1, 2) * l**2 * thd**2
    )
    assert sp.simplify(sp.expand_trig(sp.expand(symbolic["T"] - t_paper))) == 0
    # and the check can fail: a typo (sin instead of cos) is caught
    t_typo = t_paper.subs(sp.cos(ph), sp.sin(ph))
    assert sp.simplify(sp.expand_trig(sp.expand(symbolic["T"] - t_typo))) != 0


def _random_states(n=20, seed=3):
    rng = np.random.default_rng(seed)
    return np.column_stack(
        [rng.uniform(0.6, 2.0, n), rng.uniform(0.3, 1.2, n), rng.uniform(-20, 20, n), rng.uniform(-30, 30, n)]
    )


def test_mass_matrix_and_rhs_match_sympy_lagrange(symbolic):
    for th, ph, thd, phd in _random_states():
        a = (th, ph, thd, phd, M_, R_, L_, K_, G_, PHI0_)
        m_ref = np.array(symbolic["M"](*a), dtype=float)
        c_ref = np.array(symbolic["c"](*a), dtype=float).ravel()
        np.testing.assert_allclose(dyn.mass_matrix(th, ph, M_, R_, L_), m_ref, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(
            dyn.generalised_rhs(th, ph, thd, phd, M_, R_, L_, K_, G_, PHI0_), c_ref, rtol=1e-10, atol=1e-10
        )
        qdd = np.array(dyn.accelerations(th, ph, thd, phd, M_, R_, L_, K_, G_, PHI0_))
        np.testing.assert_allclose(m_ref @ qdd, c_ref, rtol=1e-9, atol=1e-9)


def test_mass_matrix_is_m_jt_j_of_a_finite_difference_jacobian():
    """Independent of the analytic J: differentiate Eq. (1) numerically."""
    th0 = 1.2

    def pos(q):
        return np.array(dyn.com_position(q[0], q[1], R_, L_, PHI0_, th0))

    for th, ph, _, _ in _random_states(8):
        eps = 1e-6
        jfd = np.column_stack(
            [
                (pos([th + eps, ph]) - pos([th - eps, ph])) / (2 * eps),
                (pos([th, ph + eps]) - pos([th, ph - eps])) / (2 * eps),
            ]
        )
        np.testing.assert_allclose(dyn.jacobian(th, ph, R_, L_), jfd, rtol=1e-8, atol=1e-10)
        np.testing.assert_allclose(dyn.mass_matrix(th, ph, M_, R_, L_), M_ * jfd.T @ jfd, rtol=1e-7, atol=1e-9)
        assert dyn.jacobian_det(th, ph, R_, L_) == pytest.approx(np.linalg.det(jfd), rel=1e-7)


def test_ground_force_is_leg_force_and_points_up_in_compression():
    """F = m (a + g e_z) equals J^-T (0, tau); with the spring compressed it pushes (F_z > 0)."""
    for th, ph, thd, phd in _random_states(10):
        ph = min(ph, PHI0_ - 0.05)
        if math.cos(th) + math.sin(ph) < 0.05:
            continue
        thdd, phdd = dyn.accelerations(th, ph, thd, phd, M_, R_, L_, K_, G_, PHI0_)
        j = dyn.jacobian(th, ph, R_, L_)
        jx, jz = dyn._jdot_qdot(th, ph, thd, phd, R_, L_)
        a = j @ np.array([thdd, phdd]) + np.array([jx, jz])
        fx, fz = dyn.leg_force(th, ph, R_, L_, K_, PHI0_)
        np.testing.assert_allclose(M_ * (a + np.array([0.0, G_])), [fx, fz], rtol=1e-9, atol=1e-9)
        assert fz > 0.0


@pytest.mark.parametrize("alpha_deg,beta_deg", [(44.0, 58.0), (30.0, 50.0), (60.0, 65.0)])
def test_energy_conserved_over_a_stance(alpha_deg, beta_deg):
    beta = math.radians(beta_deg)
    y0 = touchdown_state(1.5, math.radians(alpha_deg), beta)
    p = param_vector(P, beta)
    out = integ.stance_kernel(y0, p, default_step_s(P), 1.0)
    assert out[integ.OUT_STATUS] == integ.OK
    e0 = dyn.energy(*y0, M_, R_, L_, K_, G_, PHI0_)
    hist = integ.stance_history(y0, p, out[integ.OUT_T], 300)
    e = np.array([dyn.energy(*s, M_, R_, L_, K_, G_, PHI0_) for s in hist])
    assert np.max(np.abs(e - e0)) / e0 < 1e-8
    # the located lift-off state itself (end of the compiled stance)
    e_lo = dyn.energy(
        out[integ.OUT_THETA], out[integ.OUT_PHI], out[integ.OUT_THD], out[integ.OUT_PHD], M_, R_, L_, K_, G_, PHI0_
    )
    assert abs(e_lo - e0) / e0 < 1e-8
    # the spring really was loaded: energy moved into it and back
    assert np.min(hist[:, 1]) < PHI0_ - 0.1


def test_touchdown_state_geometry():
    """beta fixes the hip at r (1 + sin beta), behind the rim centre by r cos beta; velocity is (V ca, -V sa)."""
    beta, alpha, v = math.radians(58.0), math.radians(44.0), 1.5
    th, ph, thd, phd = touchdown_state(v, alpha, beta)
    assert ph == pytest.approx(PHI0_)
    x, z = dyn.com_position(th, ph, R_, L_, PHI0_, th)
    assert x == pytest.approx(-R_ * math.cos(beta), abs=1e-14)
    assert z == pytest.approx(R_ * (1 + math.sin(beta)), abs=1e-14)
    vx, vz = dyn.com_velocity(th, ph, thd, phd, R_, L_)
    assert (vx, vz) == pytest.approx((v * math.cos(alpha), -v * math.sin(alpha)), abs=1e-13)


def test_the_stored_dop853_tableau_is_scipys_to_the_last_bit():
    """The integrator's tableau is stored (a process does not import scipy.integrate for it): scipy's exactly."""
    from scipy.integrate._ivp import dop853_coefficients as dop

    from kangaroo_pin.rslip import integrator

    n = dop.N_STAGES
    assert integrator.N_STAGES == n
    assert np.array_equal(integrator.RK8_A, np.asarray(dop.A[:n, :n], dtype=np.float64))
    assert np.array_equal(integrator.RK8_B, np.asarray(dop.B, dtype=np.float64))
    assert integrator.RK8_A.flags.c_contiguous and integrator.RK8_B.flags.c_contiguous
