"""The drives' and springs' generalised torques, compiled (numba) for the plant's per-step calls.

:func:`generalized_torques` is the motor model of :mod:`kangaroo_pin.robot.drives` (voltage saturation at the
supply, back-EMF, the driver's current limit, gearhead efficiency) for all drives at once, plus the leg springs'
-K q - b qdot. The readable reference is :meth:`kangaroo_pin.robot.drives.MotorParams.torque_nm`;
``tests/test_sim_actuators.py`` checks that the two agree over random voltages and rates, in and out of both
saturations.

Array layouts (built by :func:`drive_table` and :func:`joint_index_table`):
    drives (ndrive + 1, 7): per drive (R [ohm], k_t [N m/A], N, eta, V_supply [V], i_max [A], enabled 0/1), the
        last row the springs' (K [N m/rad], b [N m s/rad], 0, ...);
    idx (2, ndrive + nspring) int64: row 0 the v indices of the drives then of the springs, row 1 their q indices.
"""

from __future__ import annotations

from collections.abc import Sequence

import numba
import numpy as np

from kangaroo_pin import compile_notice
from kangaroo_pin.robot.drives import MotorParams

DRIVE_COLUMNS: tuple[str, ...] = (
    "terminal_resistance_ohm",
    "torque_constant_nm_per_a",
    "gear_ratio",
    "gear_efficiency",
    "supply_voltage_v",
    "current_limit_a",
    "enabled",
)
"""The columns of a drive's row in the ``drives`` table (the last one 1.0 if the driver is enabled)."""

compile_notice.install()


def drive_table(
    motors: Sequence[MotorParams], enabled: bool, spring_stiffness_nm_per_rad: float, spring_damping_nms_per_rad: float
) -> np.ndarray:
    """The (len(motors) + 1, 7) ``drives`` table of :func:`generalized_torques`."""
    drives = np.zeros((len(motors) + 1, len(DRIVE_COLUMNS)))
    for k, motor in enumerate(motors):
        drives[k, :6] = [getattr(motor, name) for name in DRIVE_COLUMNS[:6]]
        drives[k, 6] = 1.0 if enabled else 0.0
    drives[len(motors), 0] = spring_stiffness_nm_per_rad
    drives[len(motors), 1] = spring_damping_nms_per_rad
    return drives


def joint_index_table(
    drive_v: Sequence[int] | np.ndarray,
    drive_q: Sequence[int] | np.ndarray,
    spring_v: Sequence[int] | np.ndarray,
    spring_q: Sequence[int] | np.ndarray,
) -> np.ndarray:
    """The (2, ndrive + nspring) int64 ``idx`` table: v indices (drives, then springs) over q indices."""
    return np.array([list(drive_v) + list(spring_v), list(drive_q) + list(spring_q)], dtype=np.int64)


@numba.njit(cache=True)
def generalized_torques(
    q: np.ndarray,
    v: np.ndarray,
    volts: np.ndarray,
    drives: np.ndarray,
    idx: np.ndarray,
    tau_out: np.ndarray,
    out: np.ndarray,
) -> None:
    """tau = drive torques on the actuated joints + spring torques -K q - b qdot on the spring joints [N m].

    Args:
        drives: (ndrive + 1, 7): rows (R, k_t, N, eta, V_supply, i_max, enabled) per drive; the last row holds
            (K, b, ...) of the springs.
        idx: (2, ndrive + nspring) int: row 0 the v indices of the drives then of the springs, row 1 the q indices.
        out: (3, max(ndrive, 2)): currents [A], drive joint torques [N m]; out[2, 0] drive power, out[2, 1]
            spring damping power, both at v [W]. (No bounds checks in compiled code: mind the shapes.)
    """
    nd = drives.shape[0] - 1
    ns = idx.shape[1] - nd
    for k in range(tau_out.shape[0]):
        tau_out[k] = 0.0
    p_drive = 0.0
    for k in range(nd):
        iv = idx[0, k]
        if drives[k, 6] == 0.0:
            out[0, k] = 0.0
            out[1, k] = 0.0
            continue
        r_ohm = drives[k, 0]
        kt = drives[k, 1]
        n = drives[k, 2]
        eta = drives[k, 3]
        vmax = drives[k, 4]
        imax = drives[k, 5]
        u = volts[k]
        if u > vmax:
            u = vmax
        elif u < -vmax:
            u = -vmax
        i = (u - kt * n * v[iv]) / r_ohm
        if i > imax:
            i = imax
        elif i < -imax:
            i = -imax
        out[0, k] = i
        out[1, k] = eta * n * kt * i
        tau_out[iv] += out[1, k]
        p_drive += out[1, k] * v[iv]
    stiff = drives[nd, 0]
    damp = drives[nd, 1]
    p_damp = 0.0
    for k in range(ns):
        iv = idx[0, nd + k]
        iq = idx[1, nd + k]
        tau_out[iv] += -stiff * q[iq] - damp * v[iv]
        p_damp -= damp * v[iv] * v[iv]
    out[2, 0] = p_drive
    if out.shape[1] > 1:
        out[2, 1] = p_damp


__all__ = ["DRIVE_COLUMNS", "drive_table", "joint_index_table", "generalized_torques"]
