"""Check a robot description before Pinocchio sees it.

yourdfpy and urdfdom both accept some broken files silently (a ``<box/>`` without size, ``mass="five"``
drops the inertial), so the framework checks the file itself and raises :class:`~kangaroo_pin.errors.ModelError`
naming the file, the element and what would be valid.

Checked: well-formed XML text with a ``<robot>`` root; every ``<inertial>`` has a numeric, finite, positive mass
of at most :data:`MAX_LINK_MASS_KG` and an inertia that is symmetric positive definite, at most
:data:`MAX_PRINCIPAL_MOMENT_KG_M2`, and satisfies the triangle inequality of principal moments; geometry elements
carry their dimensions; revolute/prismatic joints have an axis, and actuated ones limits with ``lower < upper`` and
positive effort and velocity; the links, joints and frames the framework needs exist; the sagittal joints (hips,
springs, tail) turn about the body's y axis (the pitch axis); the sensor frames (IMU, IR sensors) are fixed to the
body (a chain of fixed joints to ``base_link``: an IMU on the tail would measure the tail's motion).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from kangaroo_pin.errors import ModelError

REQUIRED_JOINTS: tuple[str, ...] = ("hip_left", "spring_left", "hip_right", "spring_right", "tail")
ACTUATED_JOINTS: tuple[str, ...] = ("hip_left", "hip_right", "tail")
REQUIRED_FRAMES: tuple[str, ...] = (
    "base_link",
    "imu",
    "ir_front",
    "ir_rear",
    "arc_centre_left",
    "arc_centre_right",
    "arc_tip_left",
    "arc_tip_right",
    "tail_tip",
    "arc_left",
    "arc_right",
    "tail_link",
)
MASSIVE_LINKS: tuple[str, ...] = ("base_link", "rod_left", "arc_left", "rod_right", "arc_right", "tail_link")

SAGITTAL_JOINTS: tuple[str, ...] = ("hip_left", "spring_left", "hip_right", "spring_right", "tail")
"""Joints that must turn about the body's y axis (the sagittal model's pitch axis)."""
BODY_FIXED_FRAMES: tuple[str, ...] = ("imu", "ir_front", "ir_rear")
"""Sensor frames the estimator reads as rigidly attached to ``base_link``."""
MAX_LINK_MASS_KG: float = 100.0
"""The heaviest link this check accepts [kg] (the robot weighs 5.4 kg: more is a unit slip or a typo)."""
MAX_PRINCIPAL_MOMENT_KG_M2: float = 100.0
"""The largest principal moment of inertia this check accepts [kg m^2]."""

_GEOMETRY_ATTRS = {"box": ("size",), "cylinder": ("radius", "length"), "sphere": ("radius",), "mesh": ("filename",)}


def _floats(text: str | None, n: int, *, path: str, element: str, attr: str) -> list[float]:
    if text is None:
        raise ModelError(f"attribute {attr!r} is missing; expected {n} number(s)", path=path, element=element)
    parts = text.split()
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise ModelError(
            f"{attr}={text!r} is not numeric; expected {n} number(s)", path=path, element=element
        ) from None
    if len(values) != n or not all(math.isfinite(v) for v in values):
        raise ModelError(f"{attr}={text!r} must be {n} finite number(s)", path=path, element=element)
    return values


def _check_inertial(inertial: ET.Element, link: str, path: str) -> None:
    el = f"link[@name='{link}']/inertial"
    mass_el = inertial.find("mass")
    if mass_el is None:
        raise ModelError("<mass> is missing; every inertial needs a positive mass [kg]", path=path, element=el)
    (mass,) = _floats(mass_el.get("value"), 1, path=path, element=f"{el}/mass", attr="value")
    if not 0 < mass <= MAX_LINK_MASS_KG:
        raise ModelError(
            f"mass {mass} kg must be positive and at most {MAX_LINK_MASS_KG} kg", path=path, element=f"{el}/mass"
        )
    inertia_el = inertial.find("inertia")
    if inertia_el is None:
        raise ModelError("<inertia> is missing", path=path, element=el)
    vals = {}
    for key in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"):
        (vals[key],) = _floats(inertia_el.get(key), 1, path=path, element=f"{el}/inertia", attr=key)
    inertia = np.array(
        [
            [vals["ixx"], vals["ixy"], vals["ixz"]],
            [vals["ixy"], vals["iyy"], vals["iyz"]],
            [vals["ixz"], vals["iyz"], vals["izz"]],
        ]
    )
    eig = np.linalg.eigvalsh(inertia)
    if eig[0] <= 0:
        raise ModelError(
            f"inertia is not positive definite (principal moments {eig.tolist()} kg m^2); "
            "all principal moments must be > 0",
            path=path,
            element=f"{el}/inertia",
        )
    if eig[-1] > MAX_PRINCIPAL_MOMENT_KG_M2:
        raise ModelError(
            f"principal moment {eig[-1]} kg m^2 is above {MAX_PRINCIPAL_MOMENT_KG_M2} kg m^2 (a unit slip?)",
            path=path,
            element=f"{el}/inertia",
        )
    tol = 1e-12 + 1e-9 * eig.sum()
    a, b, c = eig
    if a + b < c - tol:
        raise ModelError(
            f"principal moments {eig.tolist()} kg m^2 break the triangle inequality "
            "(each must be <= the sum of the other two)",
            path=path,
            element=f"{el}/inertia",
        )


def _check_geometry(parent: ET.Element, where: str, path: str) -> None:
    geom = parent.find("geometry")
    if geom is None:
        raise ModelError("<geometry> is missing", path=path, element=where)
    shapes = list(geom)
    if len(shapes) != 1:
        raise ModelError(
            f"<geometry> must hold exactly one shape of {sorted(_GEOMETRY_ATTRS)}", path=path, element=where
        )
    shape = shapes[0]
    if shape.tag not in _GEOMETRY_ATTRS:
        raise ModelError(f"unknown geometry <{shape.tag}>; valid: {sorted(_GEOMETRY_ATTRS)}", path=path, element=where)
    for attr in _GEOMETRY_ATTRS[shape.tag]:
        if attr == "filename":
            if not shape.get(attr):
                raise ModelError("<mesh> needs a filename", path=path, element=f"{where}/geometry/mesh")
            continue
        n = 3 if attr == "size" else 1
        values = _floats(shape.get(attr), n, path=path, element=f"{where}/geometry/{shape.tag}", attr=attr)
        if any(v <= 0 for v in values):
            raise ModelError(
                f"{attr}={shape.get(attr)!r} must be positive [m]", path=path, element=f"{where}/geometry/{shape.tag}"
            )


def _check_joint(joint: ET.Element, path: str, actuated: Iterable[str]) -> None:
    name = joint.get("name", "?")
    el = f"joint[@name='{name}']"
    jtype = joint.get("type")
    valid_types = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")
    if jtype not in valid_types:
        raise ModelError(f"type={jtype!r} is not a URDF joint type; valid: {valid_types}", path=path, element=el)
    for tag in ("parent", "child"):
        sub = joint.find(tag)
        if sub is None or not sub.get("link"):
            raise ModelError(f"<{tag} link=...> is missing", path=path, element=el)
    origin = joint.find("origin")
    if origin is not None:
        for attr in ("xyz", "rpy"):
            if origin.get(attr) is not None:
                _floats(origin.get(attr), 3, path=path, element=f"{el}/origin", attr=attr)
    if jtype in ("revolute", "prismatic", "continuous"):
        axis_el = joint.find("axis")
        if axis_el is not None:
            axis = _floats(axis_el.get("xyz"), 3, path=path, element=f"{el}/axis", attr="xyz")
            if abs(math.sqrt(sum(a * a for a in axis)) - 1.0) > 1e-6:
                raise ModelError(f"axis {axis} must be a unit vector", path=path, element=f"{el}/axis")
    if jtype in ("revolute", "prismatic") or name in actuated:
        limit = joint.find("limit")
        if limit is None:
            raise ModelError(
                "<limit> is missing; an actuated or revolute joint needs lower, upper, effort and velocity limits",
                path=path,
                element=el,
            )
        for attr in ("lower", "upper", "effort", "velocity"):
            _floats(limit.get(attr), 1, path=path, element=f"{el}/limit", attr=attr)
        lower, upper = float(limit.attrib["lower"]), float(limit.attrib["upper"])
        if not lower < upper:
            raise ModelError(f"lower={lower} must be below upper={upper}", path=path, element=f"{el}/limit")
        for attr in ("effort", "velocity"):
            if float(limit.attrib[attr]) <= 0:
                raise ModelError(f"{attr}={limit.get(attr)} must be positive", path=path, element=f"{el}/limit")


def validate_urdf_text(
    text: str,
    path: str = "<string>",
    *,
    required_joints: Iterable[str] = REQUIRED_JOINTS,
    actuated_joints: Iterable[str] = ACTUATED_JOINTS,
    required_frames: Iterable[str] = REQUIRED_FRAMES,
    massive_links: Iterable[str] = MASSIVE_LINKS,
) -> ET.Element:
    """Validate URDF XML text; return the parsed ``<robot>`` element or raise ModelError."""
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise ModelError(f"malformed XML: {exc}", path=path) from None
    if root.tag != "robot":
        raise ModelError(f"root element is <{root.tag}>; a URDF's root must be <robot>", path=path)
    actuated = tuple(actuated_joints)
    links = {}
    for link in root.findall("link"):
        name = link.get("name")
        if not name:
            raise ModelError("a <link> has no name", path=path, element="link")
        if name in links:
            raise ModelError("duplicate link name", path=path, element=f"link[@name='{name}']")
        links[name] = link
        inertial = link.find("inertial")
        if inertial is not None:
            _check_inertial(inertial, name, path)
        for kind in ("visual", "collision"):
            for i, v in enumerate(link.findall(kind)):
                _check_geometry(v, f"link[@name='{name}']/{kind}[{i}]", path)
    for name in massive_links:
        if name in links and links[name].find("inertial") is None:
            raise ModelError(
                "<inertial> is missing; this link carries mass in the robot", path=path, element=f"link[@name='{name}']"
            )
    joints = {}
    for joint in root.findall("joint"):
        _check_joint(joint, path, actuated)
        joints[joint.get("name")] = joint
        for tag in ("parent", "child"):
            ref = joint.find(tag).get("link")  # type: ignore[union-attr]  # present: _check_joint
            if ref not in links:
                raise ModelError(
                    f"<{tag} link={ref!r}> names no link of this file",
                    path=path,
                    element=f"joint[@name='{joint.get('name')}']",
                )
    missing_j = [j for j in required_joints if j not in joints]
    if missing_j:
        raise ModelError(
            f"required joint(s) {missing_j} missing; the framework needs {list(required_joints)}", path=path
        )
    missing_f = [f for f in required_frames if f not in links]
    if missing_f:
        raise ModelError(
            f"required frame link(s) {missing_f} missing; the framework needs {list(required_frames)}", path=path
        )
    for name in SAGITTAL_JOINTS:
        if name in joints:
            _check_pitch_axis(joints[name], path)
    by_child = {j.find("child").get("link"): j for j in joints.values()}  # type: ignore[union-attr]
    for frame in BODY_FIXED_FRAMES:
        if frame in links:
            _check_fixed_to_body(frame, by_child, path)
    return root


def _rpy_matrix(rpy: list[float]) -> np.ndarray:
    """URDF's roll-pitch-yaw: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def _check_pitch_axis(joint: ET.Element, path: str) -> None:
    """ModelError unless the joint's axis, in its parent's frame, is the y axis (either sign)."""
    name = joint.get("name")
    el = f"joint[@name='{name}']/axis"
    axis_el = joint.find("axis")
    axis = (
        np.array([1.0, 0.0, 0.0]) if axis_el is None else np.array([float(v) for v in axis_el.get("xyz", "").split()])
    )
    origin = joint.find("origin")
    rpy = [0.0, 0.0, 0.0]
    if origin is not None and origin.get("rpy") is not None:
        rpy = [float(v) for v in origin.get("rpy", "").split()]
    in_parent = _rpy_matrix(rpy) @ axis
    if abs(abs(in_parent[1]) - 1.0) > 1e-6:
        raise ModelError(
            f"the joint turns about {np.round(in_parent, 6).tolist()} in its parent's frame (no <axis> means x); the "
            "sagittal model needs it along y, xyz='0 1 0' (the pitch axis)",
            path=path,
            element=el,
        )


def _check_fixed_to_body(frame: str, by_child: dict[str | None, ET.Element], path: str) -> None:
    """ModelError unless ``frame`` hangs from ``base_link`` through fixed joints only."""
    link, seen = frame, set()
    while link != "base_link":
        joint = by_child.get(link)
        if joint is None or link in seen:
            raise ModelError(
                f"sensor frame {frame!r} is not attached to base_link", path=path, element=f"link[@name='{frame}']"
            )
        seen.add(link)
        if joint.get("type") != "fixed":
            raise ModelError(
                f"sensor frame {frame!r} moves with joint {joint.get('name')!r} ({joint.get('type')}); it must be "
                "fixed to base_link through fixed joints (the estimator reads it as part of the body)",
                path=path,
                element=f"link[@name='{frame}']",
            )
        parent = joint.find("parent")
        link = parent.get("link", "") if parent is not None else ""  # present: _check_joint


def validate_urdf(path: str | Path, **kwargs) -> ET.Element:
    """Validate the URDF file at ``path`` (see :func:`validate_urdf_text`)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ModelError(f"cannot read the file: {exc.strerror}", path=str(p)) from None
    except UnicodeDecodeError:
        raise ModelError("not a text file; a URDF is XML text (UTF-8)", path=str(p)) from None
    return validate_urdf_text(text, str(p), **kwargs)
