"""The pitch model the QP works on: pitch and tail accelerations affine in the tail and hip torque corrections.

With the nominal torques tau0 from the servos and corrections dtau on the tail and on both hips (the same on
both), the controller's Pinocchio model gives

    qdd = K (tau0 + S dtau - b(q, v))

* flight: K = M^-1. This is the centroidal dynamics of a free-falling robot: gravity has no moment about the
  COM, so A_G qdd + dA_G v has zero angular part for any torques; the tail and hips can only trade angular
  momentum with the body (``tests/test_control_pitch_qp.py`` checks the conservation).
* stance: the arcs roll on the ground, a constraint J qdd + J-dot v = 0 on the contact rows:
  K = M^-1 - M^-1 J^T (J M^-1 J^T + eps I)^-1 J M^-1, the ground force acting through the constraint.

So pitch_acc = g0 + g_t dtau_t + g_h dtau_h and tail_acc = a0 + k_tt dtau_t + k_th dtau_h
[rad/s^2, rad/s^2 per N m] (:class:`PitchModel`, built by :func:`pitch_model`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin


@dataclass(frozen=True, slots=True)
class PitchModel:
    """pitch_acc = g0 + g_t dtau_t + g_h dtau_h; tail_acc = a0 + k_tt dtau_t + k_th dtau_h [rad/s^2, per N m]."""

    g0: float
    g_t: float
    g_h: float
    a0: float
    k_tt: float
    k_th: float


_LOWER_MASK: dict[int, np.ndarray] = {}
_EPS_EYE: dict[tuple[int, float], np.ndarray] = {}


def _lower_mask(n: int) -> np.ndarray:
    """(n, n) bool, True strictly below the diagonal (cached)."""
    m = _LOWER_MASK.get(n)
    if m is None:
        m = _LOWER_MASK[n] = np.tril(np.ones((n, n), dtype=bool), -1)
    return m


def constrained_operator(Minv: np.ndarray, J: np.ndarray | None, eps: float = 1e-8) -> np.ndarray:
    """K with qdd = K (tau - b): M^-1 in flight (``J`` None or empty), the contact-constrained operator in stance."""
    return _constrained(Minv, J, eps)[0]


def _constrained(
    Minv: np.ndarray, J: np.ndarray | None, eps: float = 1e-8
) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """(K, M^-1 J^T, J M^-1 J^T + eps I) (the last two None in flight), so that callers reuse the products."""
    if J is None or len(J) == 0:
        return Minv, None, None
    MJ = Minv @ J.T
    key = (J.shape[0], eps)
    reg = _EPS_EYE.get(key)
    if reg is None:
        reg = _EPS_EYE[key] = eps * np.eye(J.shape[0])
    G = J @ MJ
    G += reg
    return Minv - MJ @ np.linalg.solve(G, MJ.T), MJ, G


def pitch_model(
    model: pin.Model,
    data: pin.Data,
    q: np.ndarray,
    v: np.ndarray,
    tau_nominal: np.ndarray,
    *,
    ip: int,
    it: int,
    ih: tuple[int, int],
    contact_jacobian: np.ndarray | None = None,
    contact_drift: np.ndarray | None = None,
) -> PitchModel:
    """The affine pitch / tail acceleration model for torque corrections (see the module docstring).

    Args:
        model, data: the controller's Pinocchio model and its data (overwritten).
        q, v: configuration and velocity [m, rad, m/s, rad/s]; tau_nominal: (nv,) nominal generalised torques
            [N m], the springs' torques included.
        ip, it, ih: velocity indices of the pitch, the tail and both hips.
        contact_jacobian: (k, nv) contact rows (stance), or None (flight).
        contact_drift: J-dot v of the contact rows (the contact points' acceleration at qdd = 0: the rolling
            arc's centripetal terms, ~r w^2 ~ 10 m/s^2 in a stance); the constraint is J qdd + J-dot v = 0.
    """
    Minv = np.array(pin.computeMinverse(model, data, q))
    np.copyto(Minv, Minv.T, where=_lower_mask(model.nv))  # Pinocchio fills the upper triangle
    b = pin.nonLinearEffects(model, data, q, v)
    K, MJ, G = _constrained(Minv, contact_jacobian)
    a = K @ (tau_nominal - b)
    if MJ is not None and G is not None and contact_drift is not None:
        a -= MJ @ np.linalg.solve(G, contact_drift)  # the constraint's own M^-1 J^T and J M^-1 J^T + eps I
    kp, kt = K[ip].tolist(), K[it].tolist()  # the pitch and tail rows, as floats
    return PitchModel(float(a[ip]), kp[it], kp[ih[0]] + kp[ih[1]], float(a[it]), kt[it], kt[ih[0]] + kt[ih[1]])
