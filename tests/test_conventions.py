"""The shared conventions: angle conversions agree with each other and with the model and the template."""

from __future__ import annotations

import math

import pytest

from kangaroo_pin.errors import ParameterError
from kangaroo_pin.params import RobotParams
from kangaroo_pin.robot.conventions import (
    PAPER_TOUCHDOWN,
    GaitCondition,
    hip_angle_for_landing_angle,
    landing_angle_for_hip_angle,
    rslip_theta0_rad,
)
from kangaroo_pin.rslip.dynamics import com_position


@pytest.mark.parametrize("beta_deg", [20.0, 45.0, 58.0, 80.0])
@pytest.mark.parametrize("pitch_deg", [-10.0, 0.0, 7.5])
def test_hip_and_landing_angle_are_inverse(beta_deg, pitch_deg):
    beta, pitch = math.radians(beta_deg), math.radians(pitch_deg)
    hip = hip_angle_for_landing_angle(beta, pitch)
    assert landing_angle_for_hip_angle(hip, pitch) == pytest.approx(beta, abs=1e-15)


def test_hip_angle_puts_the_hip_behind_the_rim_centre_at_beta():
    # hip angle about +y: a leg pointing straight down (hip -> rim centre along -z) is q_hip = 0, so the hip sits
    # at beta above the horizontal behind the centre when the leg is turned by -(pi/2 - beta)
    beta = math.radians(58.0)
    q = hip_angle_for_landing_angle(beta)
    # the rim centre seen from the hip: straight down rotated by q about +y: (x, z) = (-sin q, -cos q) * L
    cx, cz = -math.sin(q), -math.cos(q)
    # from the centre back to the hip: (-cx, -cz); its angle above the horizontal, pointing backwards (-x)
    assert -cx < 0 and -cz > 0
    assert math.atan2(-cz, cx) == pytest.approx(beta, abs=1e-12)


@pytest.mark.parametrize("beta_deg", [40.0, 58.0, 75.0])
def test_theta0_puts_the_template_com_at_the_landing_angle(beta_deg):
    # Eq. (1) of the template at touchdown (spring at rest): the segment rim centre -> COM must make the landing
    # angle beta with the horizontal, the COM behind and above the centre (which sits at (0, r))
    p = RobotParams().rslip()
    beta = math.radians(beta_deg)
    theta0 = rslip_theta0_rad(beta, p.zeta_rad)
    x, z = com_position(theta0, p.phi0_rad, p.rim_radius_m, p.l_bar_m, p.phi0_rad, theta0)
    assert x < 0 and z > p.rim_radius_m
    assert math.atan2(z - p.rim_radius_m, -x) == pytest.approx(beta, abs=1e-12)


def test_gait_condition_from_degrees_and_its_checks():
    c = GaitCondition.from_degrees(1.5, 44.0, 58.0)
    assert c == PAPER_TOUCHDOWN
    with pytest.raises(ParameterError, match="beta_rad"):
        GaitCondition(1.5, 0.7, math.nan)
