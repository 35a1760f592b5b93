"""Centroidal momentum helpers for any Pinocchio model (the kangaroo robot or a reference robot).

All come from Pinocchio's algorithms; :func:`centroidal_momentum_from_bodies` is an independent second
computation (sum over bodies of their own momenta, from Pinocchio's per-body velocities and inertias) that
the tests use to check the first.

Conventions: h_G = [p; k_G] with p the linear momentum [N s] and k_G the angular momentum about the centre of
mass [N m s], both in world axes; A_G(q) (6, nv) maps the generalized velocity v to h_G.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin


def centroidal_map(model: pin.Model, data: pin.Data, q: np.ndarray) -> np.ndarray:
    """A_G(q) (6, nv), Pinocchio's computeCentroidalMap."""
    return np.array(pin.computeCentroidalMap(model, data, q))


def centroidal_momentum(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """h_G (6,) = [linear; angular about the COM] [N s; N m s], Pinocchio's computeCentroidalMomentum."""
    h = pin.computeCentroidalMomentum(model, data, q, v)
    return np.concatenate([h.linear, h.angular])


def centroidal_map_time_variation(
    model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray, eps: float = 1e-6
) -> np.ndarray:
    """dA_G/dt (6, nv) along v, such that dh_G/dt = A_G(q) a + dA_G v; central differences of Pinocchio's A_G.

    Why not Pinocchio's computeCentroidalMapTimeVariation / dccrba: in Pinocchio 4.1 they are wrong for a
    composite root joint (our sagittal root) and, for every root, depend on what the ``Data`` held before the
    call (``tests/test_model.py::test_upstream_dag_problems`` records both). The difference of A_G at
    integrate(q, +-eps v) is exact to O(eps^2) (relative error ~1e-10 at eps = 1e-6). Where only the product
    dA_G v is needed (the QP), use :func:`centroidal_momentum_bias`, which is exact.
    """
    Ap = np.array(pin.computeCentroidalMap(model, data, pin.integrate(model, q, eps * v)))
    Am = np.array(pin.computeCentroidalMap(model, data, pin.integrate(model, q, -eps * v)))
    return (Ap - Am) / (2.0 * eps)


def centroidal_momentum_bias(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """dA_G v (6,): the part of dh_G/dt that does not depend on the acceleration [N; N m].

    From Pinocchio's computeCentroidalMomentumTimeVariation with zero acceleration (right for every root).
    """
    dh = pin.computeCentroidalMomentumTimeVariation(model, data, q, v, np.zeros(model.nv))
    return np.concatenate([dh.linear, dh.angular])


def centroidal_momentum_from_bodies(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """h_G summed body by body: p = sum m_i v_ci, k_G = sum (R_i I_i R_i^T w_i + (c_i - c) x m_i v_ci).

    Uses only forward kinematics (each body's placement and spatial velocity) and each body's inertia, not the
    centroidal algorithms: an independent check of :func:`centroidal_momentum`.
    """
    pin.forwardKinematics(model, data, q, v)
    total_mass = 0.0
    weighted = np.zeros(3)
    bodies = []
    for i in range(1, model.njoints):
        inertia = model.inertias[i]
        oMi = data.oMi[i]
        R = oMi.rotation
        c_world = oMi.act(inertia.lever)
        vel_local = data.v[i]  # spatial velocity of body i in its own frame
        w_world = R @ vel_local.angular
        vc_world = R @ (vel_local.linear + np.cross(vel_local.angular, inertia.lever))
        I_world = R @ inertia.inertia @ R.T
        bodies.append((inertia.mass, c_world, vc_world, w_world, I_world))
        total_mass += inertia.mass
        weighted += inertia.mass * c_world
    com = weighted / total_mass
    p = np.zeros(3)
    k = np.zeros(3)
    for m, c, vc, w, I in bodies:
        p += m * vc
        k += I @ w + np.cross(c - com, m * vc)
    return np.concatenate([p, k])
