"""R-SLIP return map: fixed points, eigenvalues, basins of attraction, the Fig. 3 map and its PNG."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kangaroo_pin.errors import ParameterError
from kangaroo_pin.rslip import (
    basin_of_attraction,
    eigenvalue_step_study,
    find_fixed_points,
    fixed_point_map,
    next_alpha,
    periodic_landing_angle,
    plot_fixed_point_map,
    return_map_eigenvalue,
    stride,
)

D = np.radians


def test_fixed_point_maps_onto_itself():
    fps = find_fixed_points(1.5, D(58))
    assert len(fps) == 1
    fp = fps[0]
    # an independent evaluation through the public stride()
    res = stride(1.5, fp.alpha_rad, D(58), history=False)
    assert abs(res.next_alpha_rad - fp.alpha_rad) < 1e-8
    assert res.next_speed_m_per_s == pytest.approx(1.5, rel=1e-8)
    assert math.degrees(fp.alpha_rad) == pytest.approx(41.793, abs=2e-3)  # our computed alpha* (docs/rslip.md)
    # unstable: the map's slope there exceeds one
    assert fp.eigenvalue == pytest.approx(1.2577, abs=1e-3)
    assert not fp.stable


def test_eigenvalue_is_converged_over_finite_difference_steps():
    fp = find_fixed_points(1.5, D(58))[0]
    study = dict(eigenvalue_step_study(1.5, fp.alpha_rad, D(58), steps_rad=(1e-3, 1e-4, 1e-5, 1e-6)))
    vals = np.array(list(study.values()))
    assert np.ptp(vals[1:]) < 1e-7  # converged plateau from 1e-4 to 1e-6 rad
    assert abs(study[1e-5] - fp.eigenvalue) < 1e-12
    # against a secant through two nearby points of the map
    a = fp.alpha_rad
    secant = (next_alpha(1.5, a + 1e-4, D(58)) - next_alpha(1.5, a - 1e-4, D(58))) / 2e-4
    assert secant == pytest.approx(fp.eigenvalue, rel=1e-6)


def test_stable_fixed_point_attracts_and_unstable_repels():
    stable = [f for f in find_fixed_points(2.5, D(45)) if f.stable]
    assert stable, "expected a stable fixed point at 2.5 m/s, beta = 45 deg"
    fp = stable[0]
    assert abs(fp.eigenvalue) < 1.0
    starts = fp.alpha_rad + D(np.array([-1.0, -0.3, 0.3, 1.0]))
    basin = basin_of_attraction(2.5, D(45), starts, n_strides=200, target_alpha_rad=fp.alpha_rad, tol_rad=1e-7)
    assert basin.converged.all()
    ufp = find_fixed_points(1.5, D(58))[0]
    away = basin_of_attraction(
        1.5, D(58), [ufp.alpha_rad + D(0.2), ufp.alpha_rad - D(0.2)], n_strides=30, target_alpha_rad=ufp.alpha_rad
    )
    assert not away.converged.any()
    assert (np.abs(away.final_alpha_rad - ufp.alpha_rad) > D(0.2)).all()


def test_fixed_points_found_match_a_dense_scan():
    """Every sign change of alpha_next - alpha on a fine grid is one of the fixed points found."""
    beta = D(53.5)
    fps = find_fixed_points(1.8, beta)
    grid = D(np.linspace(1.0, 89.0, 353))
    d = np.array([next_alpha(1.8, a, beta) for a in grid]) - grid
    ok = np.isfinite(d[:-1]) & np.isfinite(d[1:])
    crossings = grid[:-1][ok & (np.sign(d[:-1]) != np.sign(d[1:]))]
    assert len(crossings) == len(fps) == 2
    for c, f in zip(crossings, fps):
        assert abs(c - f.alpha_rad) < D(0.26)
    assert [f.stable for f in fps] == [True, False]


def test_fixed_points_input_checked():
    with pytest.raises(ParameterError, match="valid range"):
        find_fixed_points(-1.0, D(58))
    with pytest.raises(ParameterError, match="arc cannot touch down"):
        find_fixed_points(1.5, D(95))


def test_map_and_png(tmp_path):
    pts = fixed_point_map([1.5, 2.5], D(np.array([45.0, 58.0])))
    assert {p.speed_m_per_s for p in pts} == {1.5, 2.5}
    assert any(p.stable for p in pts) and any(not p.stable for p in pts)
    out = plot_fixed_point_map(pts, tmp_path / "fig3.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_return_map_eigenvalue_nan_on_failure():
    assert math.isnan(return_map_eigenvalue(0.5, D(80), D(58)))


def test_the_periodic_landing_angle_makes_alpha_a_fixed_point():
    """The template's periodic gait at another speed: the landing angle at which alpha maps onto itself. The
    paper's condition (1.5 m/s, 44 deg, 58 deg) is nearly periodic; at 1.2 and 2.0 m/s the same alpha needs
    landing angles 5 and 8 deg away, and a range that holds none is an error naming the range."""
    alpha = math.radians(44.0)
    betas = {}
    for speed in (1.2, 1.5, 2.0):
        beta = periodic_landing_angle(speed, alpha)
        assert abs(next_alpha(speed, alpha, beta) - alpha) < 1e-9
        betas[speed] = math.degrees(beta)
    assert abs(betas[1.5] - 58.0) < 0.5
    assert betas[1.2] > betas[1.5] + 4.0 and betas[2.0] < betas[1.5] - 7.0  # slower: steeper; faster: flatter
    with pytest.raises(ParameterError, match="no landing angle in 30.0..35.0 deg"):
        periodic_landing_angle(1.5, alpha, beta_max_rad=math.radians(35.0))
