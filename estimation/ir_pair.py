"""Pitch and height from the two IR ranges alone: the filter's re-initialisation when it is lost.

With the IR measurement model of :mod:`kangaroo_pin.estimation.ekf` (sensor i at lever arm ``(lx_i, lz_i)`` from the
IMU origin, beam direction ``(ux_i, uz_i)`` in the body frame, ground flat)::

    range_i(pitch, h) = (h - sin(pitch) lx_i + cos(pitch) lz_i) / (sin(pitch) ux_i - cos(pitch) uz_i)

two sensors a baseline apart give two equations in (pitch, h). For beams straight down (``u = (0, -1)``) they reduce
to ``range_i cos(pitch) = h - sin(pitch) lx_i + cos(pitch) lz_i``, whose difference gives pitch in closed form::

    tan(pitch) = (range_rear - range_front + lz_front - lz_rear) / (lx_front - lx_rear)     (front minus rear lever)

which starts a Newton iteration on the general equations (tilted beams), converged to 1e-12 in a few steps.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

__all__ = ["ir_range_m", "solve_pitch_height"]


def ir_range_m(pitch_rad: float, height_m: float, lx: float, lz: float, ux: float, uz: float) -> float:
    """Range of one IR sensor [m] at body pitch ``pitch_rad`` and IMU-origin height ``height_m`` over flat ground."""
    s, c = math.sin(pitch_rad), math.cos(pitch_rad)
    return (height_m - s * lx + c * lz) / (s * ux - c * uz)


def solve_pitch_height(
    ranges_m: Sequence[float],
    lever_x_m: Sequence[float],
    lever_z_m: Sequence[float],
    beam_x: Sequence[float],
    beam_z: Sequence[float],
    *,
    max_pitch_rad: float = math.radians(60.0),
) -> tuple[float, float] | None:
    """(pitch [rad], height [m]) that makes sensors 0 and 1 read ``ranges_m``, or None when there is no plausible
    solution (the sensors' baseline is zero, Newton does not converge, or |pitch| exceeds ``max_pitch_rad``)."""
    (r0, r1), (lx0, lx1), (lz0, lz1) = ranges_m, lever_x_m, lever_z_m
    (ux0, ux1), (uz0, uz1) = beam_x, beam_z
    base = lx0 - lx1
    if abs(base) < 1e-6:
        return None
    th = math.atan((r1 - r0 + lz0 - lz1) / base)
    h = r0 * math.cos(th) + math.sin(th) * lx0 - math.cos(th) * lz0
    for _ in range(20):
        f0 = ir_range_m(th, h, lx0, lz0, ux0, uz0) - r0
        f1 = ir_range_m(th, h, lx1, lz1, ux1, uz1) - r1
        if abs(f0) < 1e-12 and abs(f1) < 1e-12:
            break
        # Jacobian by the model's derivatives (central differences would do; these are exact)
        j = [_partials(th, h, lx, lz, ux, uz) for lx, lz, ux, uz in ((lx0, lz0, ux0, uz0), (lx1, lz1, ux1, uz1))]
        det = j[0][0] * j[1][1] - j[0][1] * j[1][0]
        if abs(det) < 1e-12:
            return None
        d_th = (f0 * j[1][1] - f1 * j[0][1]) / det
        d_h = (j[0][0] * f1 - j[1][0] * f0) / det
        th, h = th - d_th, h - d_h
        if not (math.isfinite(th) and math.isfinite(h)):
            return None
    else:
        return None
    if abs(th) > max_pitch_rad or h <= 0.0:
        return None
    return th, h


def _partials(th: float, h: float, lx: float, lz: float, ux: float, uz: float) -> tuple[float, float]:
    """(d range / d pitch, d range / d height) of one sensor."""
    s, c = math.sin(th), math.cos(th)
    a = h - s * lx + c * lz
    b = s * ux - c * uz
    da = -c * lx - s * lz
    db = c * ux + s * uz
    return (da * b - a * db) / (b * b), 1.0 / b
