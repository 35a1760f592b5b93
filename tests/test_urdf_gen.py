"""The shipped URDF is what the parameters generate, and its geometry and inertias are physical."""

from __future__ import annotations

import numpy as np
import pytest

from kangaroo_pin.mass_properties import box_inertia, strip_arc_mass_properties
from kangaroo_pin.model import default_urdf_path
from kangaroo_pin.params import RobotParams
from kangaroo_pin.urdf_gen import urdf_text, write_urdf


def test_shipped_urdf_is_current():
    assert default_urdf_path().read_text() == urdf_text(), (
        "urdf/kangaroo.urdf is out of date with kangaroo_pin.params; run `kangaroo model urdf`"
    )


def test_changed_parameters_change_the_file(tmp_path):
    from kangaroo_pin import load_robot

    p = RobotParams(tail_mass_kg=0.5)
    path = write_urdf(tmp_path / "k.urdf", p)
    robot = load_robot(urdf_path=path, params=p)
    assert robot.total_mass_kg == pytest.approx(4.606 + 0.423 + 0.5)


def test_strip_arc_inertia_matches_thin_ring_closed_form():
    # a full thin ring of radius r, mass m, about its centre: I_axis = m r^2, in-plane axes m r^2 / 2
    m, r = 0.3, 0.1
    mp = strip_arc_mass_properties(m, 0.0, 2 * np.pi, (0.0, 0.0), r, width=1e-6, thickness=1e-6)
    assert np.allclose(mp.com, 0, atol=1e-12)
    assert mp.inertia[1, 1] == pytest.approx(m * r * r, rel=1e-6)  # axis y is normal to the x-z plane
    assert mp.inertia[0, 0] == pytest.approx(m * r * r / 2, rel=1e-4)
    # half-ring centroid at 2r/pi from the centre
    half = strip_arc_mass_properties(m, 0.0, np.pi, (0.0, 0.0), r, width=1e-6, thickness=1e-6)
    assert half.com[2] == pytest.approx(2 * r / np.pi, rel=1e-6)


def test_box_inertia_closed_form():
    I = box_inertia(12.0, (1.0, 2.0, 3.0))
    assert np.allclose(np.diag(I), [13.0, 10.0, 5.0])


def test_parameters_are_validated():
    from kangaroo_pin.errors import ParameterError

    with pytest.raises(ParameterError, match="tail_mass_kg"):
        RobotParams(tail_mass_kg=-1.0)
    with pytest.raises(ParameterError, match="r_l_m"):
        RobotParams(r_l_m=0.5)
    with pytest.raises(ParameterError, match="tail_nominal_rad"):
        RobotParams(tail_nominal_rad=2.0)
