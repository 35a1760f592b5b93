"""The robot's mass properties and frame placements from :class:`~kangaroo_pin.params.RobotParams` (no URDF).

The body is a uniform box, each leg a uniform fibreglass strip bent into a half circle of radius r plus a hub at the
hip (its mass fraction set so the leg COM is r_l from the hip), the tail a uniform rod whose COM is r_tv from the
pivot. Each link's inertia is integrated numerically from its geometry (the arc segments) or taken from the closed
form (box, rod). :mod:`kangaroo_pin.urdf_gen` writes them into the URDF; the tail law reads them directly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from kangaroo_pin.params import LegGeometry, RobotParams


# ---------------------------------------------------------------- mass properties from geometry
@dataclass(frozen=True)
class MassProperties:
    """Mass [kg], COM [m] and inertia about the COM [kg m^2], all in one link's frame."""

    mass: float
    com: np.ndarray
    inertia: np.ndarray


def _arc_points(
    psi_start: float, psi_end: float, centre_xz: tuple[float, float], radius: float, n: int = 720
) -> np.ndarray:
    """Midpoints of n equal pieces of a rim arc, as (n, 3) xyz points in the hip frame (y = 0)."""
    psi = psi_start + (np.arange(n) + 0.5) * (psi_end - psi_start) / n
    return np.stack([centre_xz[0] + radius * np.cos(psi), np.zeros(n), centre_xz[1] + radius * np.sin(psi)], axis=1)


def strip_arc_mass_properties(
    mass: float,
    psi_start: float,
    psi_end: float,
    centre_xz: tuple[float, float],
    radius: float,
    width: float,
    thickness: float,
    origin_xz: tuple[float, float] = (0.0, 0.0),
) -> MassProperties:
    """Mass properties of a uniform strip bent along a rim arc, in a frame with origin ``origin_xz``.

    The strip is ``width`` wide along y and ``thickness`` thick radially; each of its pieces contributes
    the inertia of a small box about its own centre plus the parallel-axis term.
    """
    pts = _arc_points(psi_start, psi_end, centre_xz, radius)
    pts[:, 0] -= origin_xz[0]
    pts[:, 2] -= origin_xz[1]
    dm = mass / len(pts)
    com = pts.mean(axis=0)
    rel = pts - com
    inertia = dm * (np.sum(rel**2) * np.eye(3) - rel.T @ rel)
    piece_len = abs(psi_end - psi_start) * radius / len(pts)
    # each piece: a box (piece_len along the tangent, width along y, thickness radially); tangent-averaged
    # terms are small, the width term (about x and z) is the one that matters laterally
    inertia += dm * np.diag(
        [(width**2 + thickness**2) / 12.0, (piece_len**2 + thickness**2) / 12.0, (width**2 + piece_len**2) / 12.0]
    )
    return MassProperties(mass, com, 0.5 * (inertia + inertia.T))


def box_inertia(mass: float, size: tuple[float, float, float]) -> np.ndarray:
    """Inertia of a uniform box about its centre [kg m^2]."""
    a, b, c = size
    return mass / 12.0 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])


def combine(parts: list[MassProperties]) -> MassProperties:
    """Mass properties of rigidly joined parts (same frame)."""
    m = sum(p.mass for p in parts)
    com = sum((p.mass * p.com for p in parts), np.zeros(3)) / m
    inertia = np.zeros((3, 3))
    for p in parts:
        d = p.com - com
        inertia += p.inertia + p.mass * (d @ d * np.eye(3) - np.outer(d, d))
    return MassProperties(m, com, inertia)


def leg_link_mass_properties(params: RobotParams) -> tuple[MassProperties, MassProperties]:
    """(rod link in the hip frame, arc link in the spring-joint frame) of one leg.

    The rod link carries the hub (a small disc at the hip) and the upper zeta of rim; the arc link the rest.
    """
    geo = LegGeometry(params)
    r = params.rim_radius_m
    m_leg = params.leg_mass_kg
    m_hub = params.leg_hub_mass_fraction * m_leg
    m_rim = m_leg - m_hub
    w, t = params.leg_strip_width_m, params.leg_strip_thickness_m
    hub_r = 0.02
    hub = MassProperties(
        m_hub, np.zeros(3), m_hub * np.diag([hub_r**2 / 4 + w**2 / 12, hub_r**2 / 2, hub_r**2 / 4 + w**2 / 12])
    )
    upper = strip_arc_mass_properties(
        m_rim * params.zeta_rad / math.pi, geo.psi_hip_rad, geo.psi_spring_rad, geo.rim_centre_in_hip, r, w, t
    )
    rod = combine([hub, upper])
    arc = strip_arc_mass_properties(
        m_rim * params.arc_span_rad / math.pi,
        geo.psi_spring_rad,
        geo.psi_tip_rad,
        geo.rim_centre_in_hip,
        r,
        w,
        t,
        origin_xz=geo.spring_in_hip,
    )
    return rod, arc


def tail_mass_properties(params: RobotParams) -> MassProperties:
    """Tail as a uniform rod along -x of its joint frame (tail angle 0 = horizontal, backwards)."""
    m, L, rad = params.tail_mass_kg, params.tail_length_m, params.tail_radius_m
    inertia = np.diag([m * rad**2 / 2, m * (3 * rad**2 + L**2) / 12, m * (3 * rad**2 + L**2) / 12])
    return MassProperties(m, np.array([-params.r_tv_m, 0.0, 0.0]), inertia)


def body_mass_properties(params: RobotParams, com_offset_xz_m: tuple[float, float] = (0.0, 0.0)) -> MassProperties:
    """The body as a uniform box's inertia about its COM, the COM at the box's centre (r_b_m, 0, 0), moved by
    ``com_offset_xz_m`` along body x and z (0 on the shipped robot; a randomized plant moves it) [kg, m, kg m^2]."""
    size = (params.body_length_m, params.body_width_m, params.body_height_m)
    com = np.array([params.r_b_m + com_offset_xz_m[0], 0.0, com_offset_xz_m[1]])
    return MassProperties(params.body_mass_kg, com, box_inertia(params.body_mass_kg, size))


def tail_pivot_in_body(params: RobotParams) -> np.ndarray:
    return np.array([-params.r_th_m, 0.0, 0.0])


def nominal_com_in_body(params: RobotParams) -> np.ndarray:
    """Whole-robot COM in the body frame with the legs at hip angle 0 and the tail at its nominal angle [m]."""
    rod, arc = leg_link_mass_properties(params)
    sx, sz = LegGeometry(params).spring_in_hip
    leg_com = (rod.mass * rod.com + arc.mass * (arc.com + np.array([sx, 0.0, sz]))) / (rod.mass + arc.mass)
    tail = tail_mass_properties(params)
    c, s = math.cos(params.tail_nominal_rad), math.sin(params.tail_nominal_rad)
    # rotation about +y by q maps (x, z) -> (x c + z s, -x s + z c)
    tx, tz = tail.com[0], tail.com[2]
    tail_com = tail_pivot_in_body(params) + np.array([tx * c + tz * s, 0.0, -tx * s + tz * c])
    body = body_mass_properties(params)
    m_leg = rod.mass + arc.mass
    total = body.mass + 2 * m_leg + tail.mass
    return (body.mass * body.com + 2 * m_leg * leg_com + tail.mass * tail_com) / total


def ir_sensor_positions_in_body(params: RobotParams) -> dict[str, np.ndarray]:
    """IR sensor origins on the body's bottom face, centred on the body COM along x [m]."""
    z = -0.5 * params.body_height_m
    half = 0.5 * params.ir_baseline_m
    return {"ir_front": np.array([params.r_b_m + half, 0.0, z]), "ir_rear": np.array([params.r_b_m - half, 0.0, z])}


# ---------------------------------------------------------------- URDF assembly (yourdfpy)
