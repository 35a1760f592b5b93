"""The plant's contact-free RK4 step, compiled (numba): stage updates, the final combination, the state check.

The plant calls these between Pinocchio's ``aba`` evaluations (:meth:`kangaroo_pin.sim.plant.Plant.step`); each is
the plain formula of classical RK4 on a Euclidean configuration (q in R^nq, nq = nv), written as loops.

Two forms of the same arithmetic:

* :func:`rk_stage` and :func:`rk4_combine`, called between :func:`generalized_torques` evaluations, one array
  argument per quantity: the readable reference (``Plant._step_rk4_reference``);
* :func:`rk4_start`, :func:`rk4_next` and :func:`rk4_finish`, the plant's path: every quantity of the step lives in
  one work table ``W`` (rows below), so a call passes two or three arrays instead of five to eleven. A compiled
  call's cost is mostly the unboxing of its array arguments (~0.2 us each), which made the reference's eight kernel
  calls per RK4 step (~10 us) cost as much as its four ABA calls; the fused ones take ~2.5 us. The stage, torque
  and combination formulas are the reference's, operation for operation (``tests/test_speed4_rk4_kernel.py``
  holds the two bit for bit).

Rows of ``W`` (columns: max(nv, 7); vectors of length nv in the first nv columns): the step's start state
``Q0``, ``V0``; the stages ``Q2``, ``V2``, ``Q3``, ``V3``, ``Q4``, ``V4``; the stage accelerations ``A1``-``A4``;
the generalised torque ``TAU``; the held voltages ``VOLTS`` (first ndrive columns); the drives' outputs ``OUT``
(3 rows: currents, joint torques, powers) and the ``DRIVES`` table (ndrive + 1 rows of 7 columns,
:func:`kangaroo_pin.sim.drive_kernels.drive_table`).
"""

from __future__ import annotations

import numba
import numpy as np

from kangaroo_pin import compile_notice
from kangaroo_pin.sim.drive_kernels import DRIVE_COLUMNS, generalized_torques

compile_notice.install()

Q0, V0, Q2, V2, Q3, V3, Q4, V4, A1, A2, A3, A4, TAU, VOLTS, OUT = range(15)
DRIVES = OUT + 3
"""Rows of the work table ``W`` (module docstring); ``DRIVES`` starts the drive table's ndrive + 1 rows."""


def work_table_shape(nv: int, ndrive: int) -> tuple[int, int]:
    """The shape of ``W`` for nv velocities and ``ndrive`` drives (module docstring)."""
    return DRIVES + ndrive + 1, max(nv, len(DRIVE_COLUMNS))


@numba.njit(cache=True)
def _torques_at(W: np.ndarray, idx: np.ndarray, q_row: int, v_row: int) -> None:
    """W[TAU] = the drive and spring torques at (W[q_row], W[v_row]) (generalized_torques on W's rows; it reads q,
    v and the voltages at the drives' and springs' indices only, and zeroes the whole torque row first)."""
    generalized_torques(W[q_row], W[v_row], W[VOLTS], W[DRIVES:, :7], idx, W[TAU], W[OUT : OUT + 3, :3])


@numba.njit(cache=True)
def rk4_start(q0: np.ndarray, v0: np.ndarray, W: np.ndarray, idx: np.ndarray) -> None:
    """W[Q0], W[V0] = q0, v0 and W[TAU] = the torques there (the drive outputs in W[OUT])."""
    for i in range(q0.shape[0]):
        W[Q0, i] = q0[i]
        W[V0, i] = v0[i]
    _torques_at(W, idx, Q0, V0)


@numba.njit(cache=True)
def rk4_next(W: np.ndarray, idx: np.ndarray, a: np.ndarray, k: int, dt: float) -> None:
    """Store stage k's acceleration (k = 1, 2, 3), form stage k + 1 (RK4: q0 + h v_k, v0 + h a_k with h = dt / 2,
    dt / 2, dt) and W[TAU] = the torques at it."""
    n = a.shape[0]
    h = dt if k == 3 else 0.5 * dt
    a_row = A1 + k - 1
    v_row = V0 if k == 1 else V0 + 2 * (k - 1)  # v1 = v0, then v2, v3
    q_out = Q0 + 2 * k
    for i in range(n):
        W[a_row, i] = a[i]
    for i in range(n):
        W[q_out, i] = W[Q0, i] + h * W[v_row, i]
        W[q_out + 1, i] = W[V0, i] + h * a[i]
    _torques_at(W, idx, q_out, q_out + 1)


@numba.njit(cache=True)
def rk4_finish(
    W: np.ndarray, a4: np.ndarray, dt: float, q_out: np.ndarray, v_out: np.ndarray, shadow: np.ndarray
) -> float:
    """Store a4 and form the RK4 update from W (:func:`rk4_combine`'s formula); returns |v_out|^2 (nan if not
    finite) and leaves (q_out, v_out) in ``shadow``."""
    n = a4.shape[0]
    for i in range(n):
        W[A4, i] = a4[i]
    s = 0.0
    h = dt / 6.0
    for i in range(n):
        q_out[i] = W[Q0, i] + h * (W[V0, i] + 2.0 * W[V2, i] + 2.0 * W[V3, i] + W[V4, i])
        v_out[i] = W[V0, i] + h * (W[A1, i] + 2.0 * W[A2, i] + 2.0 * W[A3, i] + a4[i])
        s += v_out[i] * v_out[i] + 0.0 * q_out[i]
        shadow[i] = q_out[i]
        shadow[n + i] = v_out[i]
    return s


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


__all__ = [
    "rk_stage",
    "rk4_combine",
    "state_unchanged",
    "rk4_start",
    "rk4_next",
    "rk4_finish",
    "work_table_shape",
    "Q0",
    "V0",
    "Q2",
    "V2",
    "Q3",
    "V3",
    "Q4",
    "V4",
    "A1",
    "A2",
    "A3",
    "A4",
    "TAU",
    "VOLTS",
    "OUT",
    "DRIVES",
]
