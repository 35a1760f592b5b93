"""Ground for the plant: flat ground, a height profile h(x) with its slope dh/dx (sagittal x, world frame), or a
height field h(x, y) with its gradient (the 3-D plant on the free-flyer root).

The plant asks for heights and slopes of many abscissae at once (``height_and_slope(x, h_out, s_out)``), once
per physics step. The contact normal at abscissa x is (-h'(x), 0, 1) / sqrt(1 + h'(x)^2). Curvature is not
used: a rim's contact point is taken as the rim circle's lowest point along the normal at the rim centre's
abscissa, which is exact on flat and on straight sloped ground and a good approximation while the terrain's
radius of curvature is much larger than the rim radius (0.1 m).

The 3-D plant asks ``height_and_gradient(x, y, h_out, gx_out, gy_out)`` at the anchors' (x, y); the normal is
(-dh/dx, -dh/dy, 1) / sqrt(1 + |grad h|^2). Every profile h(x) is a height field constant in y (gradient
(h'(x), 0)); a :class:`HeightField` h(x, y) is, for the sagittal plant, its section y = 0.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from kangaroo_pin.errors import ParameterError


class Terrain:
    """Base class: a ground surface z = h(x) [m] with slope dh/dx."""

    is_flat: bool = False
    flat_height_m: float = 0.0

    def height_m(self, x_m: float) -> float:
        raise NotImplementedError

    def slope(self, x_m: float) -> float:
        raise NotImplementedError

    def height_and_slope(self, x_m: np.ndarray, h_out: np.ndarray, s_out: np.ndarray) -> None:
        """Fill h_out [m] and s_out [-] for each abscissa in x_m [m] (override for speed)."""
        for i in range(x_m.shape[0]):
            h_out[i] = self.height_m(float(x_m[i]))
            s_out[i] = self.slope(float(x_m[i]))

    def height_and_gradient(
        self, x_m: np.ndarray, y_m: np.ndarray, h_out: np.ndarray, gx_out: np.ndarray, gy_out: np.ndarray
    ) -> None:
        """Fill h_out [m], gx_out = dh/dx and gy_out = dh/dy [-] at each (x_m, y_m) [m]: a profile h(x) is
        constant in y (the 3-D plant's query; :class:`HeightField` overrides it)."""
        self.height_and_slope(x_m, h_out, gx_out)
        gy_out[:] = 0.0

    def ray_distance_m(self, origin: np.ndarray, direction: np.ndarray, max_range_m: float) -> float:
        """Distance along a unit ray (x, y, z world) from ``origin`` to the ground, or inf within max_range_m."""
        ox, oz = float(origin[0]), float(origin[2])
        dx, dz = float(direction[0]), float(direction[2])

        def f(t: float) -> float:
            return oz + t * dz - self.height_m(ox + t * dx)

        if f(0.0) <= 0.0:
            return 0.0
        n = 64
        t_prev = 0.0
        for k in range(1, n + 1):
            t = max_range_m * k / n
            ft = f(t)
            if ft <= 0.0:
                lo, hi = t_prev, t
                for _ in range(50):
                    mid = 0.5 * (lo + hi)
                    if f(mid) > 0.0:
                        lo = mid
                    else:
                        hi = mid
                return 0.5 * (lo + hi)
            t_prev = t
        return math.inf


@dataclass(frozen=True)
class FlatGround(Terrain):
    """Horizontal ground at z = height_m [m]."""

    height: float = 0.0
    is_flat: bool = field(default=True, init=False)

    @property
    def flat_height_m(self) -> float:  # type: ignore[override]
        return self.height

    def height_m(self, x_m: float) -> float:
        return self.height

    def slope(self, x_m: float) -> float:
        return 0.0

    def height_and_slope(self, x_m: np.ndarray, h_out: np.ndarray, s_out: np.ndarray) -> None:
        h_out[:] = self.height
        s_out[:] = 0.0

    def ray_distance_m(self, origin: np.ndarray, direction: np.ndarray, max_range_m: float) -> float:
        dz = float(direction[2])
        gap = float(origin[2]) - self.height
        if gap <= 0.0:
            return 0.0
        if dz >= -1e-12:
            return math.inf
        t = -gap / dz
        return t if t <= max_range_m else math.inf


@dataclass(frozen=True)
class HeightProfile(Terrain):
    """Uneven ground z = h(x) from a function; ``slope`` defaults to a central difference of h.

    Attributes:
        height_fn: h(x) [m] of x [m]; must accept a float (a numpy array too, for speed).
        slope_fn: dh/dx of x, or None for the central difference with step 1e-6 m.
        vectorised: height_fn/slope_fn accept numpy arrays.
    """

    height_fn: Callable[[Any], Any]
    slope_fn: Callable[[Any], Any] | None = None
    vectorised: bool = False

    def height_m(self, x_m: float) -> float:
        return float(self.height_fn(x_m))

    def slope(self, x_m: float) -> float:
        if self.slope_fn is not None:
            return float(self.slope_fn(x_m))
        e = 1e-6
        return (float(self.height_fn(x_m + e)) - float(self.height_fn(x_m - e))) / (2 * e)

    def height_and_slope(self, x_m: np.ndarray, h_out: np.ndarray, s_out: np.ndarray) -> None:
        if not self.vectorised:
            super().height_and_slope(x_m, h_out, s_out)
            return
        h_out[:] = self.height_fn(x_m)
        if self.slope_fn is not None:
            s_out[:] = self.slope_fn(x_m)
        else:
            e = 1e-6
            s_out[:] = (self.height_fn(x_m + e) - self.height_fn(x_m - e)) / (2 * e)


def slope_ground(angle_rad: float, x0_m: float = 0.0, height0_m: float = 0.0) -> HeightProfile:
    """A straight incline through (x0, height0) rising at ``angle_rad`` (positive: uphill forwards)."""
    if not -0.5 * math.pi < angle_rad < 0.5 * math.pi:
        raise ParameterError(f"angle_rad = {angle_rad} must lie in (-pi/2, pi/2)")
    s = math.tan(angle_rad)
    return HeightProfile(lambda x: height0_m + s * (x - x0_m), lambda x: s + 0.0 * x, vectorised=True)


def sinusoidal_ground(amplitude_m: float, wavelength_m: float, phase_rad: float = 0.0) -> HeightProfile:
    """Rolling ground h = A sin(2 pi x / lambda + phase)."""
    if wavelength_m <= 0:
        raise ParameterError(f"wavelength_m = {wavelength_m} must be > 0")
    k = 2 * math.pi / wavelength_m
    return HeightProfile(
        lambda x: amplitude_m * np.sin(k * x + phase_rad),
        lambda x: amplitude_m * k * np.cos(k * x + phase_rad),
        vectorised=True,
    )


@dataclass(frozen=True)
class SumOfSinesGround(Terrain):
    """Uneven ground h(x) = a sum_i (sin(k_i x + phi_i) - sin(phi_i)) r(x) + tan(theta) R(x), with a ramp
    r(x) = clip(x - x0, 0, L) / L that makes the ground flat and at height 0 behind ``x0`` [m], so a robot placed
    there lands on level ground, and an incline theta whose slope ramps in the same way (R(x) = integral of r: the
    slope grows from 0 at x0 to tan(theta) at x0 + L, a smooth start without a kink).

    Heights and analytic slopes, scalar (``math``) for the plant's single queries (the IR rays, ~140 a tick) and
    vectorised (numpy) for its per-step batch; the same formula as a plain callable in a
    :class:`HeightProfile`, without numpy's per-call overhead on scalars.

    Attributes:
        amplitude_m: a, the amplitude of each sine [m].
        wavenumbers_per_m: k_i = 2 pi / wavelength_i [1/m].
        phases_rad: phi_i [rad].
        ramp_start_m: x0 [m]; ramp_length_m: L [m].
        slope_rad: theta, the ground's incline beyond the ramp [rad] (positive: uphill forwards; |theta| < 30 deg).
    """

    amplitude_m: float
    wavenumbers_per_m: tuple[float, ...]
    phases_rad: tuple[float, ...]
    ramp_start_m: float = -0.2
    ramp_length_m: float = 1.0
    slope_rad: float = 0.0

    def __post_init__(self) -> None:
        if len(self.wavenumbers_per_m) != len(self.phases_rad) or not self.wavenumbers_per_m:
            raise ParameterError(
                "SumOfSinesGround needs as many phases as wavenumbers (at least one): got "
                f"{len(self.wavenumbers_per_m)} and {len(self.phases_rad)}"
            )
        if self.ramp_length_m <= 0:
            raise ParameterError(f"ramp_length_m = {self.ramp_length_m} must be > 0")
        if not abs(self.slope_rad) < math.radians(30.0):
            raise ParameterError(f"slope_rad = {self.slope_rad} rad must lie within +-30 deg (+-0.5236 rad)")

    def _incline(self, x: float) -> tuple[float, float]:
        """(height [m], slope [-]) of the incline tan(theta) R(x) at x."""
        if self.slope_rad == 0.0:
            return 0.0, 0.0
        s, length = math.tan(self.slope_rad), self.ramp_length_m
        u = (x - self.ramp_start_m) / length
        if u <= 0.0:
            return 0.0, 0.0
        if u >= 1.0:
            return s * length * (u - 0.5), s
        return s * length * 0.5 * u * u, s * u

    def _ramp(self, x: float) -> tuple[float, float]:
        u = (x - self.ramp_start_m) / self.ramp_length_m
        if u <= 0.0:
            return 0.0, 0.0
        if u >= 1.0:
            return 1.0, 0.0
        return u, 1.0 / self.ramp_length_m

    def height_m(self, x_m: float) -> float:
        r, _ = self._ramp(x_m)
        if r == 0.0:
            return 0.0
        w = 0.0
        for k, p in zip(self.wavenumbers_per_m, self.phases_rad):
            w += math.sin(k * x_m + p) - math.sin(p)
        if self.slope_rad != 0.0:
            return self.amplitude_m * w * r + self._incline(x_m)[0]
        return self.amplitude_m * w * r

    def slope(self, x_m: float) -> float:
        r, dr = self._ramp(x_m)
        a = self.amplitude_m
        ks, ps = self.wavenumbers_per_m, self.phases_rad
        s = a * sum(k * math.cos(k * x_m + p) for k, p in zip(ks, ps)) * r
        if dr:
            s += a * sum(math.sin(k * x_m + p) - math.sin(p) for k, p in zip(ks, ps)) * dr
        if self.slope_rad != 0.0:
            s += self._incline(x_m)[1]
        return s

    def height_and_slope(self, x_m: np.ndarray, h_out: np.ndarray, s_out: np.ndarray) -> None:
        x = np.asarray(x_m, dtype=float)
        k = np.asarray(self.wavenumbers_per_m)
        p = np.asarray(self.phases_rad)
        arg = np.multiply.outer(x, k) + p
        u = (x - self.ramp_start_m) / self.ramp_length_m
        r = np.clip(u, 0.0, 1.0)
        dr = np.where((u > 0.0) & (u < 1.0), 1.0 / self.ramp_length_m, 0.0)
        wave = self.amplitude_m * np.sum(np.sin(arg) - np.sin(p), axis=-1)
        h_out[:] = wave * r
        s_out[:] = self.amplitude_m * np.sum(k * np.cos(arg), axis=-1) * r + wave * dr
        if self.slope_rad != 0.0:
            tan, length = math.tan(self.slope_rad), self.ramp_length_m
            h_out += tan * length * np.where(u >= 1.0, u - 0.5, 0.5 * r * r)
            s_out += tan * r


class HeightField(Terrain):
    """Base class of a ground z = h(x, y) [m] with its gradient (dh/dx, dh/dy), for the 3-D plant.

    A subclass gives :meth:`height_xy_m`, :meth:`gradient_xy` and the batch :meth:`height_and_gradient`. For the
    sagittal plant (and anything that reads h(x)) the field is its section y = 0: ``height_m(x) = h(x, 0)``,
    ``slope(x) = dh/dx (x, 0)``. IR rays are intersected with the field in 3-D.
    """

    def height_xy_m(self, x_m: float, y_m: float) -> float:
        raise NotImplementedError

    def gradient_xy(self, x_m: float, y_m: float) -> tuple[float, float]:
        """(dh/dx, dh/dy) [-] at (x, y) [m]."""
        raise NotImplementedError

    def height_m(self, x_m: float) -> float:
        return self.height_xy_m(x_m, 0.0)

    def slope(self, x_m: float) -> float:
        return self.gradient_xy(x_m, 0.0)[0]

    def height_and_slope(self, x_m: np.ndarray, h_out: np.ndarray, s_out: np.ndarray) -> None:
        gy = np.empty_like(h_out)
        self.height_and_gradient(x_m, np.zeros_like(x_m), h_out, s_out, gy)

    def ray_distance_m(self, origin: np.ndarray, direction: np.ndarray, max_range_m: float) -> float:
        """Distance along a unit ray (x, y, z world) from ``origin`` to the field, or inf within max_range_m
        (64 samples to bracket the first crossing, then bisection)."""
        o, d = np.asarray(origin, dtype=float), np.asarray(direction, dtype=float)

        def f(t: float) -> float:
            return float(o[2] + t * d[2]) - self.height_xy_m(float(o[0] + t * d[0]), float(o[1] + t * d[1]))

        if f(0.0) <= 0.0:
            return 0.0
        n = 64
        t_prev = 0.0
        for k in range(1, n + 1):
            t = max_range_m * k / n
            if f(t) <= 0.0:
                lo, hi = t_prev, t
                for _ in range(50):
                    mid = 0.5 * (lo + hi)
                    if f(mid) > 0.0:
                        lo = mid
                    else:
                        hi = mid
                return 0.5 * (lo + hi)
            t_prev = t
        return math.inf


@dataclass(frozen=True)
class PlaneGround(HeightField):
    """A plane z = height0 + slope_x x + slope_y y [m] (dh/dx, dh/dy given; |slope| < 1 each, 45 deg)."""

    slope_x: float = 0.0
    slope_y: float = 0.0
    height0_m: float = 0.0

    def __post_init__(self) -> None:
        if not (abs(self.slope_x) < 1.0 and abs(self.slope_y) < 1.0):
            raise ParameterError(f"PlaneGround slopes must lie in (-1, 1); got {self.slope_x}, {self.slope_y}")

    def height_xy_m(self, x_m: float, y_m: float) -> float:
        return self.height0_m + self.slope_x * x_m + self.slope_y * y_m

    def gradient_xy(self, x_m: float, y_m: float) -> tuple[float, float]:
        return self.slope_x, self.slope_y

    def height_and_gradient(
        self, x_m: np.ndarray, y_m: np.ndarray, h_out: np.ndarray, gx_out: np.ndarray, gy_out: np.ndarray
    ) -> None:
        h_out[:] = self.height0_m + self.slope_x * np.asarray(x_m) + self.slope_y * np.asarray(y_m)
        gx_out[:] = self.slope_x
        gy_out[:] = self.slope_y


@dataclass(frozen=True)
class SumOfSinesGround2D(HeightField):
    """Uneven ground in x and y, h(x, y) = a [sum_i (sin(kx_i x + px_i) - sin(px_i))
    + sum_j (sin(ky_j y + py_j) - sin(py_j))] r(x), ramped in along x like :class:`SumOfSinesGround`
    (r(x) = clip(x - x0, 0, L) / L: flat and at height 0 behind ``x0``, so a robot placed there lands on level
    ground). Heights and analytic gradients; scalar (``math``) and vectorised (numpy) paths.

    Attributes:
        amplitude_m: a, the amplitude of each sine [m].
        wavenumbers_x_per_m, phases_x_rad: the sines along x, k = 2 pi / wavelength [1/m], phase [rad].
        wavenumbers_y_per_m, phases_y_rad: the sines along y (may be empty: the ground varies in x only).
        ramp_start_m: x0 [m]; ramp_length_m: L [m].
    """

    amplitude_m: float
    wavenumbers_x_per_m: tuple[float, ...]
    phases_x_rad: tuple[float, ...]
    wavenumbers_y_per_m: tuple[float, ...] = ()
    phases_y_rad: tuple[float, ...] = ()
    ramp_start_m: float = -0.2
    ramp_length_m: float = 1.0

    def __post_init__(self) -> None:
        if len(self.wavenumbers_x_per_m) != len(self.phases_x_rad) or len(self.wavenumbers_y_per_m) != len(
            self.phases_y_rad
        ):
            raise ParameterError(
                "SumOfSinesGround2D needs as many phases as wavenumbers in x and in y: got "
                f"{len(self.wavenumbers_x_per_m)}/{len(self.phases_x_rad)} (x) and "
                f"{len(self.wavenumbers_y_per_m)}/{len(self.phases_y_rad)} (y)"
            )
        if self.ramp_length_m <= 0:
            raise ParameterError(f"ramp_length_m = {self.ramp_length_m} must be > 0")

    def _ramp(self, x: float) -> tuple[float, float]:
        """(r, dr/dx) of the ramp at x."""
        u = (x - self.ramp_start_m) / self.ramp_length_m
        if u <= 0.0:
            return 0.0, 0.0
        if u >= 1.0:
            return 1.0, 0.0
        return u, 1.0 / self.ramp_length_m

    def _waves(self, x: float, y: float) -> tuple[float, float, float]:
        """(the bracket's value, its d/dx, its d/dy) at (x, y)."""
        w, wx, wy = 0.0, 0.0, 0.0
        for k, p in zip(self.wavenumbers_x_per_m, self.phases_x_rad):
            w += math.sin(k * x + p) - math.sin(p)
            wx += k * math.cos(k * x + p)
        for k, p in zip(self.wavenumbers_y_per_m, self.phases_y_rad):
            w += math.sin(k * y + p) - math.sin(p)
            wy += k * math.cos(k * y + p)
        return w, wx, wy

    def height_xy_m(self, x_m: float, y_m: float) -> float:
        r, _ = self._ramp(x_m)
        return 0.0 if r == 0.0 else self.amplitude_m * self._waves(x_m, y_m)[0] * r

    def gradient_xy(self, x_m: float, y_m: float) -> tuple[float, float]:
        r, dr = self._ramp(x_m)
        if r == 0.0:
            return 0.0, 0.0
        w, wx, wy = self._waves(x_m, y_m)
        a = self.amplitude_m
        return a * (wx * r + w * dr), a * wy * r

    def height_and_gradient(
        self, x_m: np.ndarray, y_m: np.ndarray, h_out: np.ndarray, gx_out: np.ndarray, gy_out: np.ndarray
    ) -> None:
        x, y = np.asarray(x_m, dtype=float), np.asarray(y_m, dtype=float)
        w, wx, wy = np.zeros_like(x), np.zeros_like(x), np.zeros_like(x)
        for ks, ps, c, dc in (
            (self.wavenumbers_x_per_m, self.phases_x_rad, x, wx),
            (self.wavenumbers_y_per_m, self.phases_y_rad, y, wy),
        ):
            if ks:
                k, p = np.asarray(ks), np.asarray(ps)
                arg = np.multiply.outer(c, k) + p
                w += np.sum(np.sin(arg) - np.sin(p), axis=-1)
                dc += np.sum(k * np.cos(arg), axis=-1)
        u = (x - self.ramp_start_m) / self.ramp_length_m
        r = np.clip(u, 0.0, 1.0)
        dr = np.where((u > 0.0) & (u < 1.0), 1.0 / self.ramp_length_m, 0.0)
        a = self.amplitude_m
        h_out[:] = a * w * r
        gx_out[:] = a * (wx * r + w * dr)
        gy_out[:] = a * wy * r


__all__ = [
    "Terrain",
    "FlatGround",
    "HeightProfile",
    "SumOfSinesGround",
    "HeightField",
    "PlaneGround",
    "SumOfSinesGround2D",
    "slope_ground",
    "sinusoidal_ground",
]
