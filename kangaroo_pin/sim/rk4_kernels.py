"""The plant's contact-free RK4 step, compiled (numba): stage updates, the final combination, the state check.

The plant calls these between Pinocchio's ``aba`` evaluations (:meth:`kangaroo_pin.sim.plant.Plant.step`); each is
the plain formula of classical RK4 on a Euclidean configuration (q in R^nq, nq = nv), written as loops so one
call costs well under a microsecond.
"""

from __future__ import annotations

import numba
import numpy as np

from kangaroo_pin import compile_notice

compile_notice.install()


@numba.njit(cache=True)
def rk_stage(
    q0: np.ndarray, v0: np.ndarray, vk: np.ndarray, ak: np.ndarray, h: float, q_out: np.ndarray, v_out: np.ndarray
) -> None:
    """q_out = q0 + h vk, v_out = v0 + h ak (Euclidean configuration)."""
    for i in range(q0.shape[0]):
        q_out[i] = q0[i] + h * vk[i]
        v_out[i] = v0[i] + h * ak[i]


@numba.njit(cache=True)
def rk4_combine(
    q0: np.ndarray,
    v0: np.ndarray,
    stages: np.ndarray,
    a1: np.ndarray,
    a2: np.ndarray,
    a3: np.ndarray,
    a4: np.ndarray,
    dt: float,
    q_out: np.ndarray,
    v_out: np.ndarray,
    shadow: np.ndarray,
) -> float:
    """The RK4 update (Euclidean q); stages rows 1, 3, 5 are v2, v3, v4. Returns |v_out|^2 (nan if not finite).

    ``shadow`` (2 n) gets a copy of (q_out, v_out), so the plant can tell whether someone edited its state.
    """
    s = 0.0
    h = dt / 6.0
    n = q0.shape[0]
    for i in range(n):
        q_out[i] = q0[i] + h * (v0[i] + 2.0 * stages[1, i] + 2.0 * stages[3, i] + stages[5, i])
        v_out[i] = v0[i] + h * (a1[i] + 2.0 * a2[i] + 2.0 * a3[i] + a4[i])
        s += v_out[i] * v_out[i] + 0.0 * q_out[i]
        shadow[i] = q_out[i]
        shadow[n + i] = v_out[i]
    return s


@numba.njit(cache=True)
def state_unchanged(q: np.ndarray, v: np.ndarray, shadow: np.ndarray) -> bool:
    """True if (q, v) still equal the copy rk4_combine left in ``shadow``."""
    n = q.shape[0]
    for i in range(n):
        if q[i] != shadow[i] or v[i] != shadow[n + i]:
            return False
    return True


__all__ = ["rk_stage", "rk4_combine", "state_unchanged"]
