"""Generate ``urdf/kangaroo.urdf`` from :class:`~kangaroo_pin.params.RobotParams` (the single source of truth).

Run ``kangaroo model urdf --out urdf/kangaroo.urdf`` (or ``python -m kangaroo_pin.urdf_gen``) after changing a
parameter; ``tests/test_urdf_gen.py`` fails while the shipped file differs from what the defaults generate.

The kinematic tree (all revolute axes are +y, REP 103: x forward, y left, z up):

    base_link (body; origin on the hip axis, midway between the hips)
      +- hip_left   (actuated)  -> rod_left   (hub + upper 72 deg of rim, rigid chord in the model)
      |    +- spring_left (passive torsional spring at P_s) -> arc_left (lower 108 deg of rim: rolls)
      |         +- fixed: arc_centre_left, arc_tip_left
      +- hip_right  ... mirror at -y
      +- tail       (actuated, pivot r_th behind the hip) -> tail_link
      |    +- fixed: tail_tip
      +- fixed: imu (at the nominal COM), ir_front, ir_rear (bottom face; frame +x points down)

Masses, COMs and inertias come from the geometry (:mod:`kangaroo_pin.mass_properties`).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
import yourdfpy as y  # 0.7 s (trimesh, scipy.spatial): only code that writes a URDF imports this module

from kangaroo_pin.mass_properties import (
    MassProperties,
    body_mass_properties,
    ir_sensor_positions_in_body,
    leg_link_mass_properties,
    nominal_com_in_body,
    tail_mass_properties,
    tail_pivot_in_body,
)
from kangaroo_pin.params import LegGeometry, RobotParams

SIDES: dict[str, float] = {"left": +1.0, "right": -1.0}
"""Leg side name -> sign of its y offset (REP 103: y left)."""

COLOURS: dict[str, tuple[float, float, float, float]] = {
    "body": (0.12, 0.35, 0.80, 1.0),  # blue
    "leg": (0.95, 0.55, 0.05, 1.0),  # orange fibreglass
    "tail": (0.15, 0.65, 0.25, 1.0),  # green
    "sensor": (0.85, 0.10, 0.10, 1.0),  # red
}


def _tf(
    xyz: np.ndarray | tuple[float, float, float] = (0.0, 0.0, 0.0),
    pitch: float = 0.0,
    yaw_roll: tuple[float, float] = (0.0, 0.0),
) -> np.ndarray:
    T = np.eye(4)
    c, s = math.cos(pitch), math.sin(pitch)
    T[:3, :3] = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    T[:3, 3] = np.asarray(xyz, dtype=float)
    return T


def _round(x: np.ndarray) -> np.ndarray:
    return np.round(np.asarray(x, dtype=float), 12) + 0.0


Parts = tuple[list[y.Link], list[y.Joint]]


def build_robot(params: RobotParams | None = None, body_com_offset_xz_m: tuple[float, float] = (0.0, 0.0)) -> y.Robot:
    """The kangaroo robot as a yourdfpy Robot built from ``params``: body, both legs, tail, sensor frames; the body's
    COM moved off its box's centre by ``body_com_offset_xz_m`` [m] (body x, z; a plant that is not the model)."""
    params = params or RobotParams()
    geo = LegGeometry(params)
    mats = {k: y.Material(name=k, color=y.Color(rgba=np.array(v))) for k, v in COLOURS.items()}
    links: list[y.Link] = []
    joints: list[y.Joint] = []
    parts = [_body_parts(params, body_com_offset_xz_m)]
    parts += [_leg_parts(params, geo, side, sign) for side, sign in SIDES.items()]
    parts += [_tail_parts(params), _sensor_parts(params)]
    for part_links, part_joints in parts:
        links += part_links
        joints += part_joints
    return y.Robot(name="kangaroo", links=links, joints=joints, materials=list(mats.values()))


def _inertial(mp: MassProperties) -> y.Inertial:
    return y.Inertial(origin=_tf(_round(mp.com)), mass=float(round(mp.mass, 12)), inertia=_round(mp.inertia))


def _visual(name: str, geometry: y.Geometry, origin: np.ndarray, colour: str) -> y.Visual:
    return y.Visual(name=name, origin=origin, geometry=geometry, material=y.Material(name=colour))


def _body_parts(params: RobotParams, com_offset_xz_m: tuple[float, float]) -> Parts:
    """The body box (base_link)."""
    body = body_mass_properties(params, com_offset_xz_m)
    body_size = np.array([params.body_length_m, params.body_width_m, params.body_height_m])
    body_geom = y.Geometry(box=y.Box(size=_round(body_size)))
    link = y.Link(
        name="base_link",
        inertial=_inertial(body),
        visuals=[_visual("body", body_geom, _tf(body.com), "body")],
        collisions=[y.Collision(name="body", origin=_tf(body.com), geometry=body_geom)],
    )
    return [link], []


def _arc_visuals(
    params: RobotParams, geo: LegGeometry, prefix: str, psi0: float, psi1: float, origin_xz: tuple[float, float], n: int
) -> list[y.Visual]:
    """``n`` boxes along the rim from angle ``psi0`` to ``psi1`` [rad] about the rim centre, in the link frame whose
    origin is ``origin_xz`` in the hip frame [m]."""
    out = []
    r = params.rim_radius_m
    w, t = params.leg_strip_width_m, params.leg_strip_thickness_m
    cx, cz = geo.rim_centre_in_hip
    dpsi = (psi1 - psi0) / n
    seg_len = 2 * r * math.sin(abs(dpsi) / 2) + 1e-3
    for i in range(n):
        psi = psi0 + (i + 0.5) * dpsi
        px, pz = cx + r * math.cos(psi) - origin_xz[0], cz + r * math.sin(psi) - origin_xz[1]
        # box long axis along the rim tangent (-sin psi, cos psi) in (x, z); rotation about +y by a maps
        # x-axis to (cos a, -sin a): a = -(psi + pi/2)
        a = -(psi + 0.5 * math.pi)
        out.append(
            _visual(
                f"{prefix}_{i}",
                y.Geometry(box=y.Box(size=_round(np.array([seg_len, w, t])))),
                _round(_tf((px, 0.0, pz), pitch=a)),
                "leg",
            )
        )
    return out


def _leg_parts(params: RobotParams, geo: LegGeometry, side: str, sign: float) -> Parts:
    """One leg: the rigid rod (hip joint), the compliant arc (spring joint), the rim-centre and tip frames."""
    rod_mp, arc_mp = leg_link_mass_properties(params)
    sx, sz = geo.spring_in_hip
    w = params.leg_strip_width_m
    yoff = sign * params.leg_lateral_offset_m
    links = [
        y.Link(
            name=f"rod_{side}",
            inertial=_inertial(rod_mp),
            visuals=_arc_visuals(params, geo, f"rod_{side}", geo.psi_hip_rad, geo.psi_spring_rad, (0.0, 0.0), 8)
            + [
                _visual(
                    f"hub_{side}", y.Geometry(cylinder=y.Cylinder(radius=0.02, length=w)), _round(_tf_axis_y()), "leg"
                )
            ],
        ),
        y.Link(
            name=f"arc_{side}",
            inertial=_inertial(arc_mp),
            visuals=_arc_visuals(params, geo, f"arc_{side}", geo.psi_spring_rad, geo.psi_tip_rad, (sx, sz), 12),
        ),
    ]
    joints = [
        y.Joint(
            name=f"hip_{side}",
            type="revolute",
            parent="base_link",
            child=f"rod_{side}",
            origin=_tf((0.0, yoff, 0.0)),
            axis=np.array([0.0, 1.0, 0.0]),
            limit=y.Limit(
                effort=params.hip_effort_limit_nm,
                velocity=params.hip_velocity_limit_rad_per_s,
                lower=params.hip_lower_limit_rad,
                upper=params.hip_upper_limit_rad,
            ),
            dynamics=y.Dynamics(damping=0.0, friction=0.0),
        ),
        y.Joint(
            name=f"spring_{side}",
            type="revolute",
            parent=f"rod_{side}",
            child=f"arc_{side}",
            origin=_round(_tf((sx, 0.0, sz))),
            axis=np.array([0.0, 1.0, 0.0]),
            limit=y.Limit(
                effort=1000.0,
                velocity=1000.0,
                lower=-params.spring_deflection_limit_rad,
                upper=params.spring_deflection_limit_rad,
            ),
            dynamics=y.Dynamics(damping=params.spring_damping_nms_per_rad, friction=0.0),
        ),
    ]
    cx, cz = geo.rim_centre_in_hip
    tx, tz = geo.tip_in_hip
    for frame, (fx, fz) in ((f"arc_centre_{side}", (cx - sx, cz - sz)), (f"arc_tip_{side}", (tx - sx, tz - sz))):
        links.append(y.Link(name=frame))
        joints.append(
            y.Joint(
                name=f"{frame}_joint",
                type="fixed",
                parent=f"arc_{side}",
                child=frame,
                origin=_round(_tf((fx, 0.0, fz))),
            )
        )
    return links, joints


def _tail_parts(params: RobotParams) -> Parts:
    """The tail rod (tail joint) and its tip frame."""
    tail = tail_mass_properties(params)
    L = params.tail_length_m
    tail_geom = y.Geometry(cylinder=y.Cylinder(radius=params.tail_radius_m, length=L))
    tail_origin = _round(_tf((-0.5 * L, 0.0, 0.0), pitch=0.5 * math.pi))  # cylinder axis z -> x
    links = [
        y.Link(
            name="tail_link",
            inertial=_inertial(tail),
            visuals=[_visual("tail", tail_geom, tail_origin, "tail")],
            collisions=[y.Collision(name="tail", origin=tail_origin, geometry=tail_geom)],
        ),
        y.Link(name="tail_tip"),
    ]
    joints = [
        y.Joint(
            name="tail",
            type="revolute",
            parent="base_link",
            child="tail_link",
            origin=_tf(tail_pivot_in_body(params)),
            axis=np.array([0.0, 1.0, 0.0]),
            limit=y.Limit(
                effort=params.tail_effort_limit_nm,
                velocity=params.tail_velocity_limit_rad_per_s,
                lower=params.tail_lower_limit_rad,
                upper=params.tail_upper_limit_rad,
            ),
            dynamics=y.Dynamics(damping=0.0, friction=0.0),
        ),
        y.Joint(name="tail_tip_joint", type="fixed", parent="tail_link", child="tail_tip", origin=_tf((-L, 0.0, 0.0))),
    ]
    return links, joints


def _sensor_parts(params: RobotParams) -> Parts:
    """The IMU frame (at the nominal COM) and the two IR sensors, their beams along the frames' +x axes."""
    links = [y.Link(name="imu")]
    joints = [
        y.Joint(
            name="imu_joint",
            type="fixed",
            parent="base_link",
            child="imu",
            origin=_tf(_round(nominal_com_in_body(params))),
        )
    ]
    sensor_geom = y.Geometry(box=y.Box(size=np.array([0.012, 0.03, 0.02])))
    for name, pos in ir_sensor_positions_in_body(params).items():
        # the range is measured along the frame's +x axis (as sensor_msgs/Range); pitch pi/2 turns it down
        links.append(y.Link(name=name, visuals=[_visual(name, sensor_geom, _tf(), "sensor")]))
        joints.append(
            y.Joint(
                name=f"{name}_joint",
                type="fixed",
                parent="base_link",
                child=name,
                origin=_round(_tf(pos, pitch=0.5 * math.pi)),
            )
        )
    return links, joints


def _tf_axis_y() -> np.ndarray:
    """A cylinder (axis z) turned to lie along y: rotation about x by pi/2."""
    T = np.eye(4)
    T[:3, :3] = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]])
    return T


def urdf_text(params: RobotParams | None = None, body_com_offset_xz_m: tuple[float, float] = (0.0, 0.0)) -> str:
    """The URDF XML for ``params`` (and a body COM offset, see :func:`build_robot`), with a header saying where it
    comes from and what the springs carry."""
    params = params or RobotParams()
    robot = build_robot(params, body_com_offset_xz_m)
    xml = y.URDF(robot=robot, build_scene_graph=False, load_meshes=False).write_xml_string()
    if isinstance(xml, bytes):
        xml = xml.decode()
    header = (
        "<!-- Generated by kangaroo_pin.urdf_gen from kangaroo_pin.params.RobotParams; do not edit by hand:\n"
        "     regenerate with the command `kangaroo model urdf` (writes urdf/kangaroo.urdf).\n"
        "     spring_left, spring_right: passive torsional springs, each "
        f"{params.spring_stiffness_nm_per_rad} N*m/rad\n"
        f"     (K_t of Table I, measured on one fibreglass leg) with damping {params.spring_damping_nms_per_rad}"
        " N*m*s/rad;\n"
        "     URDF has no spring element: the stiffness lives in RobotParams and the simulation applies it.\n"
        "     The R-SLIP virtual leg is both springs in parallel: "
        f"{2 * params.spring_stiffness_nm_per_rad} N*m/rad. -->\n"
    )
    lines = xml.splitlines(keepends=True)
    if lines and lines[0].startswith("<?xml"):
        return lines[0] + header + "".join(lines[1:])
    return header + xml


def default_urdf_path() -> Path:
    """Where the shipped URDF lives in a source checkout (urdf/kangaroo.urdf)."""
    return Path(__file__).resolve().parent.parent / "urdf" / "kangaroo.urdf"


def write_urdf(
    path: str | Path, params: RobotParams | None = None, body_com_offset_xz_m: tuple[float, float] = (0.0, 0.0)
) -> Path:
    """Write the URDF for ``params`` (and a body COM offset [m], see :func:`build_robot`) to ``path`` atomically;
    return the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(urdf_text(params, body_com_offset_xz_m))
    tmp.replace(path)
    return path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="Write the kangaroo URDF from the default parameters")
    ap.add_argument("--out", default=str(default_urdf_path()))
    args = ap.parse_args(argv)
    print(write_urdf(args.out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
