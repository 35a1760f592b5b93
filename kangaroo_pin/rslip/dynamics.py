"""Stance-phase equations of motion of the R-SLIP template (Eq. (1)-(4) of the paper), compiled with numba.

Generalised coordinates q = (theta, phi) [rad]: theta is the angle of the rod (from the spring joint P_s to the
mass) above the forward horizontal, phi the spring joint's interior angle (rest value phi0 = pi/2 - zeta/2).
The mass position, Eq. (1), with x forward and z (the paper's y) up:

    x_s = r (phi - phi0 - theta + theta0) - r cos(phi - theta) + l_bar cos(theta)
    z_s = r + r sin(phi - theta) + l_bar sin(theta)

The kinetic energy is that of the point mass, T = 1/2 m |J qdot|^2 with J = d(x_s, z_s)/dq, so Lagrange's
equations (3) read

    M(q) qddot = c(q, qdot),   M = m J^T J,   c = -m J^T (Jdot qdot) - dV/dq,
    V = 1/2 K (phi0 - phi)^2 + m g z_s.

Because J is square, the same equations say that the mass moves under gravity and the leg force
F = J^-T (0, K (phi0 - phi)) (the massless leg passes the ground reaction straight to the mass). The compiled
right-hand side uses that form: a = g + F / m, qddot = J^-1 (a - Jdot qdot). det J = -r l_bar (cos theta + sin phi)
vanishes only when the rod folds back onto the rim.

All functions take the parameters as plain floats (m, r, l_bar, K, g, phi0) so numba can compile them.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = [
    "jacobian",
    "mass_matrix",
    "generalised_rhs",
    "accelerations",
    "leg_force",
    "com_position",
    "com_velocity",
    "energy",
    "jacobian_det",
]


@njit(cache=True)
def _jac(theta: float, phi: float, r: float, l_bar: float) -> tuple:
    """Entries (j00, j01, j10, j11) of J, as scalars (the hot loops use this, no allocation)."""
    s = math.sin(phi - theta)
    c = math.cos(phi - theta)
    return -r - r * s - l_bar * math.sin(theta), r + r * s, -r * c + l_bar * math.cos(theta), r * c


@njit(cache=True)
def jacobian(theta: float, phi: float, r: float, l_bar: float) -> np.ndarray:
    """J = d(x_s, z_s)/d(theta, phi) of Eq. (1) [m/rad], rows (x, z), columns (theta, phi)."""
    j00, j01, j10, j11 = _jac(theta, phi, r, l_bar)
    out = np.empty((2, 2))
    out[0, 0] = j00
    out[0, 1] = j01
    out[1, 0] = j10
    out[1, 1] = j11
    return out


@njit(cache=True)
def jacobian_det(theta: float, phi: float, r: float, l_bar: float) -> float:
    """det J = -r l_bar (cos theta + sin phi) [m^2/rad^2]."""
    return -r * l_bar * (math.cos(theta) + math.sin(phi))


@njit(cache=True)
def mass_matrix(theta: float, phi: float, m: float, r: float, l_bar: float) -> np.ndarray:
    """M(q) = m J^T J of Eq. (4) (entries a1, b1; a2, b2) [kg m^2]."""
    j = jacobian(theta, phi, r, l_bar)
    return m * (j.T @ j)


@njit(cache=True)
def _jdot_qdot(theta: float, phi: float, thd: float, phd: float, r: float, l_bar: float) -> tuple:
    """Jdot qdot: the velocity-product part of the mass acceleration [m/s^2]."""
    s = math.sin(phi - theta)
    c = math.cos(phi - theta)
    w = phd - thd  # d(phi - theta)/dt
    # x = r(phi - theta) - r cos(phi - theta) + l cos(theta) + const; z = r + r sin(phi - theta) + l sin(theta)
    ax = r * c * w * w - l_bar * math.cos(theta) * thd * thd
    az = -r * s * w * w - l_bar * math.sin(theta) * thd * thd
    return ax, az


@njit(cache=True)
def generalised_rhs(
    theta: float, phi: float, thd: float, phd: float, m: float, r: float, l_bar: float, k: float, g: float, phi0: float
) -> np.ndarray:
    """c(q, qdot) of Eq. (4): -m J^T Jdot qdot - dV/dq [N m]."""
    j = jacobian(theta, phi, r, l_bar)
    ax, az = _jdot_qdot(theta, phi, thd, phd, r, l_bar)
    out = np.empty(2)
    # dV/dq = (m g dz/dtheta, -K (phi0 - phi) + m g dz/dphi)
    out[0] = -m * (j[0, 0] * ax + j[1, 0] * az) - m * g * j[1, 0]
    out[1] = -m * (j[0, 1] * ax + j[1, 1] * az) - m * g * j[1, 1] + k * (phi0 - phi)
    return out


@njit(cache=True)
def leg_force(theta: float, phi: float, r: float, l_bar: float, k: float, phi0: float) -> tuple:
    """Force of the leg on the mass = ground reaction on the massless leg, (F_x, F_z) [N].

    F = J^-T (0, K (phi0 - phi)); F_z < 0 would mean the rim pulls on the ground.
    """
    j00, j01, j10, j11 = _jac(theta, phi, r, l_bar)
    det = j00 * j11 - j01 * j10
    tau = k * (phi0 - phi)
    # J^T F = (0, tau)  ->  solve [[j00, j10], [j01, j11]] F = (0, tau)
    return -j10 * tau / det, j00 * tau / det


@njit(cache=True)
def accelerations(
    theta: float, phi: float, thd: float, phd: float, m: float, r: float, l_bar: float, k: float, g: float, phi0: float
) -> tuple:
    """(theta_ddot, phi_ddot) [rad/s^2] of the stance phase."""
    s = math.sin(phi - theta)
    c = math.cos(phi - theta)
    st = math.sin(theta)
    ct = math.cos(theta)
    j00 = -r - r * s - l_bar * st
    j01 = r + r * s
    j10 = -r * c + l_bar * ct
    j11 = r * c
    det = j00 * j11 - j01 * j10
    tau = k * (phi0 - phi)
    fx = -j10 * tau / det  # leg force on the mass [N]
    fz = j00 * tau / det
    w = phd - thd
    jx = r * c * w * w - l_bar * ct * thd * thd  # Jdot qdot [m/s^2]
    jz = -r * s * w * w - l_bar * st * thd * thd
    bx = fx / m - jx
    bz = fz / m - g - jz
    # qddot = J^-1 (a - Jdot qdot)
    return (j11 * bx - j01 * bz) / det, (-j10 * bx + j00 * bz) / det


@njit(cache=True)
def com_position(theta: float, phi: float, r: float, l_bar: float, phi0: float, theta0: float) -> tuple:
    """(x_s, z_s) of Eq. (1) [m]; the rim centre starts at x = 0."""
    x = r * (phi - phi0 - theta + theta0) - r * math.cos(phi - theta) + l_bar * math.cos(theta)
    z = r + r * math.sin(phi - theta) + l_bar * math.sin(theta)
    return x, z


@njit(cache=True)
def com_velocity(theta: float, phi: float, thd: float, phd: float, r: float, l_bar: float) -> tuple:
    """(xdot_s, zdot_s) = J qdot [m/s]."""
    j00, j01, j10, j11 = _jac(theta, phi, r, l_bar)
    return j00 * thd + j01 * phd, j10 * thd + j11 * phd


@njit(cache=True)
def energy(
    theta: float, phi: float, thd: float, phd: float, m: float, r: float, l_bar: float, k: float, g: float, phi0: float
) -> float:
    """Total energy T + V of the stance phase [J]."""
    vx, vz = com_velocity(theta, phi, thd, phd, r, l_bar)
    z = r + r * math.sin(phi - theta) + l_bar * math.sin(theta)
    return 0.5 * m * (vx * vx + vz * vz) + 0.5 * k * (phi0 - phi) ** 2 + m * g * z
