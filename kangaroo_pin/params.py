"""Physical parameters of the kangaroo robot and its R-SLIP template, as frozen, validated dataclasses.

Defaults are Table I and Table II of Liu et al., "Design of a Kangaroo Robot with Dynamic Jogging Locomotion".
All values are SI (m, kg, s, rad, N·m/rad); names carry units where they are not obvious.

How the paper's symbols are read (Fig. 5 is not in the text; docs/model.md reads the geometry):

* ``r_b`` (0.017 m): distance from the hip axis to the body's COM, straight forward along body +x
  (delta_b = 0). With the tail at its nominal 45 deg and the legs vertical this puts the whole robot's COM
  6 mm behind the hip axis (the half-circle legs bulge backwards), where without the tail it would be 15 mm
  ahead: the tail placed "for weight distribution" balances the body (checked in the tests).
* ``r_th`` (0.120 m): horizontal distance from the hip axis back to the tail pivot (no vertical offset).
* ``r_tv`` (0.177 m): distance from the tail pivot to the tail's COM along the tail. Eq. (5)'s tail term
  ``g m_t (r_th + r_tv sin(phi + gamma))`` only has this form if r_tv is the rotating lever arm.
* ``r_l`` (0.090 m): distance from the hip axis to one leg's COM at rest. A uniform half-circle rim alone
  would put it at 0.119 m; the leg's hub at the hip carries the rest (``leg_hub_mass_fraction`` is solved so
  that the assembled leg's COM is exactly r_l from the hip; delta_l = 32.5 deg behind the leg's diameter then
  follows from the geometry).
* Table II (0.460 x 0.265 x 0.240 m) is the envelope of the whole standing robot ("Robot information"),
  not the body box: a 0.24 m tall body around the hip would hit the ground at mid-stance with 0.1 m legs.
  The body is a 0.460 m long box, as wide as the envelope less the two leg strips, and as tall as the
  envelope less the leg diameter standing under it (0.240 - 2 r, doubled about the hip: 0.080 m).
* ``K_t`` (16.2 N·m/rad) was measured on one fibreglass leg. Each of the robot's two spring joints carries
  it; the R-SLIP's single virtual leg stands for both legs in parallel and so has 2 K_t = 32.4 N·m/rad.
  The physics decides: with 16.2 N·m/rad and m = 5.4 kg the paper's stride at 1.5 m/s compresses the spring
  by about 51 deg and the mass never rebounds to touchdown height (the next touchdown is never reached),
  while with 32.4 N·m/rad the paper's chosen condition (1.5 m/s, alpha = 44 deg, beta = 58 deg) lies next to
  a fixed point of the stride map (alpha = 44 deg is a fixed point at beta = 58.3 deg).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from kangaroo_pin.errors import ParameterError, check_range
from kangaroo_pin.robot.conventions import GRAVITY_M_PER_S2

LEG_STIFFNESS_ONE_LEG_NM_PER_RAD: float = 16.2
"""K_t of Table I: torsional stiffness measured on one fibreglass leg [N·m/rad]."""


@dataclass(frozen=True)
class RSlipParams:
    """The R-SLIP template of Section II (Table I, upper part).

    Attributes:
        mass_kg: point mass m [kg].
        rim_radius_m: radius r of the rolling rim [m].
        zeta_rad: R-SLIP angle zeta: the rim arc replaced by the rigid chord (rod) [rad].
        stiffness_nm_per_rad: torsional stiffness of the single virtual leg [N·m/rad]
            (default 2 x 16.2: both physical legs in parallel, see the module docstring).
        gravity_m_per_s2: gravitational acceleration [m/s^2].
    """

    mass_kg: float = 5.400
    rim_radius_m: float = 0.100
    zeta_rad: float = math.radians(72.0)
    stiffness_nm_per_rad: float = 2.0 * LEG_STIFFNESS_ONE_LEG_NM_PER_RAD
    gravity_m_per_s2: float = GRAVITY_M_PER_S2

    def __post_init__(self) -> None:
        check_range("mass_kg", self.mass_kg, 0.0, 1e3, "kg", low_open=True)
        check_range("rim_radius_m", self.rim_radius_m, 0.0, 10.0, "m", low_open=True)
        check_range("zeta_rad", self.zeta_rad, 0.0, math.pi, "rad", low_open=True, high_open=True)
        check_range("stiffness_nm_per_rad", self.stiffness_nm_per_rad, 0.0, 1e6, "N·m/rad", low_open=True)
        check_range("gravity_m_per_s2", self.gravity_m_per_s2, 0.0, 100.0, "m/s^2", low_open=True)

    @property
    def l_bar_m(self) -> float:
        """Length of the rigid rod: the chord 2 r sin(zeta/2) [m] (0.1176 m for the defaults)."""
        return 2.0 * self.rim_radius_m * math.sin(self.zeta_rad / 2.0)

    @property
    def phi0_rad(self) -> float:
        """Rest angle phi_0 of the spring in Eq. (1): pi/2 - zeta/2 [rad].

        At rest the hip (the mass) lies on the rim circle: centre, spring joint and hip form an isosceles
        triangle with apex angle zeta at the centre, so the angle at the spring joint is pi/2 - zeta/2.
        """
        return 0.5 * math.pi - 0.5 * self.zeta_rad


@dataclass(frozen=True)
class RobotParams:
    """The physical robot (Table I lower part, Table II, Sections III-IV) and the readings of Fig. 5.

    Lengths in [m], masses in [kg], angles in [rad]. See the module docstring for how each symbol is read.
    """

    # Table I, tail dynamic model
    body_mass_kg: float = 4.606
    legs_mass_total_kg: float = 0.423  # both legs together
    tail_mass_kg: float = 0.371
    r_b_m: float = 0.017
    r_l_m: float = 0.090
    r_th_m: float = 0.120
    r_tv_m: float = 0.177
    # Table I, R-SLIP part (geometry of one leg)
    rim_radius_m: float = 0.100
    zeta_rad: float = math.radians(72.0)
    spring_stiffness_nm_per_rad: float = LEG_STIFFNESS_ONE_LEG_NM_PER_RAD  # each of the two spring joints
    spring_damping_nms_per_rad: float = 0.01  # small structural damping of the fibreglass [N·m·s/rad]
    spring_deflection_limit_rad: float = math.radians(100.0)  # |deflection| the structure can take
    # Table II: envelope of the standing robot
    envelope_length_m: float = 0.460
    envelope_width_m: float = 0.265
    envelope_height_m: float = 0.240
    # Our choices (documented in docs/model.md)
    leg_strip_width_m: float = 0.030  # lateral width of a fibreglass leg strip
    leg_strip_thickness_m: float = 0.006  # radial thickness of the strip
    tail_length_m: float = 2 * 0.177  # uniform rod whose COM sits at r_tv from the pivot
    tail_radius_m: float = 0.012
    tail_lower_limit_rad: float = 0.0  # horizontal, pointing backwards
    tail_upper_limit_rad: float = 0.5 * math.pi  # vertically up
    tail_nominal_rad: float = 0.25 * math.pi  # "oriented 45 deg up"
    hip_lower_limit_rad: float = -math.pi  # the hip motor turns continuously; we bound one turn each way
    hip_upper_limit_rad: float = math.pi
    hip_velocity_limit_rad_per_s: float = 30.0
    hip_effort_limit_nm: float = 6.0
    tail_velocity_limit_rad_per_s: float = 30.0
    tail_effort_limit_nm: float = 3.0
    ir_baseline_m: float = 0.360  # distance between the front and rear IR sensors along body x
    gravity_m_per_s2: float = GRAVITY_M_PER_S2

    def __post_init__(self) -> None:
        for name in ("body_mass_kg", "legs_mass_total_kg", "tail_mass_kg"):
            check_range(name, getattr(self, name), 0.0, 1e3, "kg", low_open=True)
        for name in (
            "r_th_m",
            "r_tv_m",
            "rim_radius_m",
            "envelope_length_m",
            "envelope_width_m",
            "envelope_height_m",
            "leg_strip_width_m",
            "leg_strip_thickness_m",
            "tail_length_m",
            "tail_radius_m",
            "ir_baseline_m",
        ):
            check_range(name, getattr(self, name), 0.0, 10.0, "m", low_open=True)
        check_range("r_b_m", self.r_b_m, 0.0, 1.0, "m")
        check_range("zeta_rad", self.zeta_rad, 0.0, math.pi, "rad", low_open=True, high_open=True)
        check_range("spring_stiffness_nm_per_rad", self.spring_stiffness_nm_per_rad, 0.0, 1e6, "N·m/rad", low_open=True)
        check_range("spring_damping_nms_per_rad", self.spring_damping_nms_per_rad, 0.0, 1e3, "N·m·s/rad")
        if not self.tail_lower_limit_rad < self.tail_nominal_rad < self.tail_upper_limit_rad:
            raise ParameterError(
                f"tail_nominal_rad = {self.tail_nominal_rad} must lie strictly between the stops "
                f"[{self.tail_lower_limit_rad}, {self.tail_upper_limit_rad}] rad"
            )
        if self.envelope_height_m <= 2 * self.rim_radius_m:
            raise ParameterError(
                f"envelope_height_m = {self.envelope_height_m} m must exceed the leg diameter "
                f"2 r = {2 * self.rim_radius_m} m: the body sits on top of the standing legs"
            )
        if self.body_width_m <= 0:
            raise ParameterError("envelope_width_m must exceed the two leg strips (2 leg_strip_width_m)")
        # the leg COM must be reachable by a hub at the hip plus the rim
        rim_com = self.leg_rim_com_distance_m
        if not 0.0 < self.r_l_m <= rim_com:
            raise ParameterError(
                f"r_l_m = {self.r_l_m} m must lie in (0, {rim_com:.4f}] m: a leg's COM lies between its hub "
                f"at the hip and the COM of its half-circle rim"
            )
        check_range("ir_baseline_m", self.ir_baseline_m, 0.0, self.envelope_length_m, "m", low_open=True)

    # ---- derived quantities (no state of their own) ----
    @property
    def total_mass_kg(self) -> float:
        """Mass of the whole robot [kg] (5.400 kg for Table I)."""
        return self.body_mass_kg + self.legs_mass_total_kg + self.tail_mass_kg

    @property
    def leg_mass_kg(self) -> float:
        """Mass of one leg [kg]."""
        return 0.5 * self.legs_mass_total_kg

    @property
    def l_bar_m(self) -> float:
        """Chord (rod) length 2 r sin(zeta/2) [m]."""
        return 2.0 * self.rim_radius_m * math.sin(self.zeta_rad / 2.0)

    @property
    def arc_span_rad(self) -> float:
        """Angle the rolling arc spans: the half circle less the chord's zeta [rad] (108 deg)."""
        return math.pi - self.zeta_rad

    @property
    def body_length_m(self) -> float:
        return self.envelope_length_m

    @property
    def body_width_m(self) -> float:
        return self.envelope_width_m - 2.0 * self.leg_strip_width_m

    @property
    def body_height_m(self) -> float:
        """Body box height: twice the envelope's clearance above the standing legs [m]."""
        return 2.0 * (self.envelope_height_m - 2.0 * self.rim_radius_m)

    @property
    def leg_lateral_offset_m(self) -> float:
        """|y| of each leg strip's mid-plane from the body's sagittal plane [m]."""
        return 0.5 * self.body_width_m + 0.5 * self.leg_strip_width_m

    @property
    def leg_rim_com_distance_m(self) -> float:
        """Distance from the hip to the COM of a uniform half-circle rim hanging from it [m]."""
        r = self.rim_radius_m
        return math.hypot(r, 2.0 * r / math.pi)

    @property
    def leg_hub_mass_fraction(self) -> float:
        """Fraction of a leg's mass in its hub at the hip, so that the leg COM is r_l from the hip."""
        return 1.0 - self.r_l_m / self.leg_rim_com_distance_m

    def rslip(self) -> RSlipParams:
        """The R-SLIP template of this robot: total mass, and both legs' springs in parallel."""
        return RSlipParams(
            mass_kg=self.total_mass_kg,
            rim_radius_m=self.rim_radius_m,
            zeta_rad=self.zeta_rad,
            stiffness_nm_per_rad=2.0 * self.spring_stiffness_nm_per_rad,
            gravity_m_per_s2=self.gravity_m_per_s2,
        )


@dataclass(frozen=True)
class LegGeometry:
    """Where the parts of one leg sit, in the leg's hip frame at hip angle 0 and spring at rest [m].

    The hip frame's origin is on the hip axis; x forward, z up (REP 103). At hip angle 0 the leg's
    diameter (hip -> rim centre -> tip) points straight down and the rim bulges backwards (-x).
    The rim circle's angles ``psi`` are measured in the x-z plane as atan2(z, x) about the rim centre.
    """

    params: RobotParams = field(default_factory=RobotParams)

    @property
    def rim_centre_in_hip(self) -> tuple[float, float]:
        """(x, z) of the rim circle's centre C [m]."""
        return (0.0, -self.params.rim_radius_m)

    @property
    def psi_hip_rad(self) -> float:
        """Angle of the hip on the rim circle [rad]: straight up from C."""
        return 0.5 * math.pi

    @property
    def psi_spring_rad(self) -> float:
        """Angle of the spring joint P_s on the rim circle [rad]: zeta further round, backwards."""
        return 0.5 * math.pi + self.params.zeta_rad

    @property
    def psi_tip_rad(self) -> float:
        """Angle of the arc's free tip T on the rim circle [rad]: straight down from C."""
        return 1.5 * math.pi

    def point_on_rim(self, psi_rad: float) -> tuple[float, float]:
        cx, cz = self.rim_centre_in_hip
        r = self.params.rim_radius_m
        return (cx + r * math.cos(psi_rad), cz + r * math.sin(psi_rad))

    @property
    def spring_in_hip(self) -> tuple[float, float]:
        """(x, z) of the spring joint P_s [m]: the rod's lower end."""
        return self.point_on_rim(self.psi_spring_rad)

    @property
    def tip_in_hip(self) -> tuple[float, float]:
        """(x, z) of the arc's free tip T [m]."""
        return self.point_on_rim(self.psi_tip_rad)
