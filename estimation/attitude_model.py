"""The equations of the 3-D attitude EKF: its state, the IMU-driven prediction, the IR ranges and the gravity
direction, each with its Jacobian with respect to the error state.

**Nominal state** ``x`` (17,): the body-to-world rotation ``R`` (row-major, 9), gyro bias ``b_g`` (3) [rad/s],
the IMU origin's height above the ground ``h`` [m] and vertical velocity ``v`` [m/s], accelerometer bias ``b_a``
(3) [m/s^2]. World axes REP 103 (x forward at the start, z up), body axes x forward, y left, z up; roll, pitch and
yaw are the ZYX Euler angles of ``R = Rz(yaw) Ry(pitch) Rx(roll)`` (pitch positive nose-down, as the sagittal EKF).

**Error state** ``dx`` (11,) (:data:`ERROR_STATE_NAMES`): the attitude error is *global* (multiplicative, in world
axes), ``R_true = Exp(dtheta) R``, so ``dtheta_x, dtheta_y`` are the tilt errors and ``dtheta_z`` the heading error,
and the gravity direction does not depend on ``dtheta_z`` at all; the other entries are additive.

Prediction over ``dt`` with the bias-corrected rate ``w = omega - b_g`` and specific force ``f = f_m - b_a`` (body)::

    R'  = R Exp(w dt)
    a   = (R f)_z - g                      # vertical acceleration of the IMU point [m/s^2]
    h'  = h + v dt + a dt^2 / 2,   v' = v + a dt

Error propagation (first order): ``dtheta' = dtheta - R' J_r(w dt) db_g dt`` (``J_r`` the right Jacobian of the
exponential); ``a`` changes by ``(R f)_y dtheta_x - (R f)_x dtheta_y`` and by ``-(R^T e_z) . db_a``.

IR range of sensor i (lever arm ``r_i``, beam ``u_i`` in body axes, flat ground), with ``n = R^T e_z`` the world's
up direction in body axes::

    range_i = (h + n . r_i) / (-n . u_i),          dn / ddtheta = R^T [e_z]x

For the shipped sensors (``r_i = (x_i, 0, z_i)``, beams along body -z) ``n = (-sin p, cos p sin r, cos p cos r)``
gives ``range_i = (h / cos p - tan p x_i) / cos r + z_i``: the pair measures exactly two functions of
(roll, pitch, height), ``tan(p) / cos(r)`` (the difference) and ``h / (cos p cos r)`` (the sum). Roll is not
observable from them on flat ground at any order (a change of roll is matched by a change of pitch and height that
leaves both ranges as they were), and ``d range / d roll = 0`` at zero roll; pitch is fixed to within a second-order
term ``sin p cos p tan r dr``. The heading does not enter at all.

Gravity direction (quasi-static): the accelerometer reads ``g n + b_a``, ``d / ddtheta = g R^T [e_z]x``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from kangaroo_pin.errors import EstimationError
from kangaroo_pin.robot.conventions import IR_SENSORS

__all__ = [
    "ERROR_STATE_NAMES",
    "N_ERROR",
    "N_NOMINAL",
    "IrGeometry3d",
    "ir_geometry_3d_from_model",
    "nominal_state",
    "rotation_of",
    "predict_nominal",
    "error_transition",
    "ir_range_and_jacobian",
    "gravity_and_jacobian",
    "inject",
    "state_error",
    "euler_zyx",
    "euler_covariance",
]

#: Error-state order of the 3-D EKF (the covariance's rows).
ERROR_STATE_NAMES: tuple[str, ...] = (
    "attitude_error_world_x_rad",
    "attitude_error_world_y_rad",
    "attitude_error_world_z_rad",
    "gyro_bias_x_rad_per_s",
    "gyro_bias_y_rad_per_s",
    "gyro_bias_z_rad_per_s",
    "height_m",
    "vertical_velocity_m_per_s",
    "accel_bias_x_m_per_s2",
    "accel_bias_y_m_per_s2",
    "accel_bias_z_m_per_s2",
)
N_ERROR: int = len(ERROR_STATE_NAMES)
N_NOMINAL: int = 17
_BG, _H, _V, _BA = slice(9, 12), 12, 13, slice(14, 17)
# [e_z]x: the cross-product matrix of the world's up axis
_EZ_CROSS = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])


@dataclass(frozen=True)
class IrGeometry3d:
    """IR sensor placement relative to the IMU in body axes (x forward, y left, z up).

    Attributes:
        names: sensor frame names in the order of the rows.
        lever_arm_m: (n, 3) sensor origin minus IMU origin [m].
        beam: (n, 3) unit beam direction (the sensor frame's +x axis).
    """

    names: tuple[str, ...]
    lever_arm_m: np.ndarray
    beam: np.ndarray

    def index(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise EstimationError(f"no IR sensor named {name!r}; valid: {self.names}") from None


def ir_geometry_3d_from_model(model=None) -> IrGeometry3d:
    """The IR sensors' 3-D lever arms and beams relative to the IMU frame, from the robot's Pinocchio model.

    Args:
        model: a :class:`kangaroo_pin.model.KangarooModel` (default: ``load_robot()``, the shipped URDF).
    """
    if model is None:
        from kangaroo_pin.model import load_robot  # here: loading the URDF costs ~0.1 s, only when no model is given

        model = load_robot()
    q = model.nominal_configuration(x=0.0, z=0.5, pitch=0.0)
    imu = model.frame_placement(q, "imu")
    rot = np.asarray(imu.rotation)
    arms, beams = [], []
    for name in IR_SENSORS:
        pl = model.frame_placement(q, name)
        arms.append(rot.T @ (np.asarray(pl.translation) - np.asarray(imu.translation)))
        beams.append(rot.T @ np.asarray(pl.rotation)[:, 0])
    return IrGeometry3d(names=IR_SENSORS, lever_arm_m=np.array(arms), beam=np.array(beams))


def nominal_state(
    rotation: np.ndarray,
    gyro_bias_rad_per_s: np.ndarray,
    height_m: float,
    vertical_velocity_m_per_s: float,
    accel_bias_m_per_s2: np.ndarray,
) -> np.ndarray:
    """The nominal state vector (17,) from its parts (``rotation`` body-to-world, 3 x 3)."""
    return np.concatenate(
        [
            np.asarray(rotation, float).ravel(),
            np.asarray(gyro_bias_rad_per_s, float),
            [float(height_m), float(vertical_velocity_m_per_s)],
            np.asarray(accel_bias_m_per_s2, float),
        ]
    )


def rotation_of(x: np.ndarray) -> np.ndarray:
    """The body-to-world rotation (3, 3) of a nominal state (a view)."""
    return x[:9].reshape(3, 3)


def predict_nominal(x: np.ndarray, dt: float, omega: np.ndarray, f: np.ndarray, g: float) -> np.ndarray:
    """The nominal state after ``dt`` [s] with gyro reading ``omega`` [rad/s] and accelerometer reading ``f``
    [m/s^2] (body axes, biases not removed), gravity ``g`` [m/s^2] (module docstring)."""
    R = rotation_of(x)
    w = (omega - x[_BG]) * dt
    wf = R @ (f - x[_BA])
    a = wf[2] - g
    xn = x.copy()
    xn[:9] = (R @ pin.exp3(w)).ravel()
    xn[_H] = x[_H] + x[_V] * dt + 0.5 * a * dt * dt
    xn[_V] = x[_V] + a * dt
    return xn


def error_transition(x: np.ndarray, x_next: np.ndarray, dt: float, omega: np.ndarray, f: np.ndarray) -> np.ndarray:
    """F (11, 11): the error state's first-order transition over the step ``x -> x_next`` of :func:`predict_nominal`
    with the same inputs."""
    R = rotation_of(x)
    w = (omega - x[_BG]) * dt
    wf = R @ (f - x[_BA])
    half_dt2 = 0.5 * dt * dt
    F = np.eye(N_ERROR)
    F[0:3, 3:6] = -(rotation_of(x_next) @ pin.Jexp3(w)) * dt
    da_dth = (wf[1], -wf[0], 0.0)
    nz = R[2]  # d a / d b_a = -(R^T e_z)
    for k in range(3):
        F[6, k] = da_dth[k] * half_dt2
        F[7, k] = da_dth[k] * dt
        F[6, 8 + k] = -nz[k] * half_dt2
        F[7, 8 + k] = -nz[k] * dt
    F[6, 7] = dt
    return F


def ir_range_and_jacobian(x: np.ndarray, lever_arm_m: np.ndarray, beam: np.ndarray) -> tuple[float, np.ndarray]:
    """Predicted range [m] of an IR sensor (lever arm and beam in body axes) over flat ground, and its Jacobian
    (11,) with respect to the error state."""
    R = rotation_of(x)
    n = R[2]  # world up in body axes (R^T e_z)
    A = float(x[_H] + n @ lever_arm_m)  # height of the sensor above the ground [m]
    B = float(-(n @ beam))  # cosine of the beam's angle to the downward vertical
    dr_dn = (lever_arm_m * B + A * beam) / (B * B)
    H = np.zeros(N_ERROR)
    H[0:3] = dr_dn @ R.T @ _EZ_CROSS
    H[_H - 6] = 1.0 / B
    return A / B, H


def gravity_and_jacobian(x: np.ndarray, axis: int, g: float) -> tuple[float, np.ndarray]:
    """What the accelerometer's ``axis`` (0 x, 1 y, 2 z) reads on an unaccelerated body, ``g n + b_a`` [m/s^2], and
    its Jacobian (11,) with respect to the error state."""
    R = rotation_of(x)
    H = np.zeros(N_ERROR)
    H[0:3] = g * (R.T @ _EZ_CROSS)[axis]
    H[8 + axis] = 1.0
    return float(g * R[2, axis] + x[14 + axis]), H


def inject(x: np.ndarray, dx: np.ndarray) -> np.ndarray:
    """The nominal state corrected by the error estimate ``dx`` (11,): ``R <- Exp(dtheta) R``, the rest added. The
    covariance's reset Jacobian ``I + [dtheta/2]x`` is taken as I (corrections are milliradians)."""
    xn = x.copy()
    xn[:9] = (pin.exp3(dx[0:3]) @ rotation_of(x)).ravel()
    xn[9:] = x[9:] + dx[3:]
    return xn


def state_error(x_true: np.ndarray, x_est: np.ndarray) -> np.ndarray:
    """The error state (11,) that takes ``x_est`` to ``x_true``: ``Log(R_true R_est^T)`` and the differences."""
    e = np.empty(N_ERROR)
    e[0:3] = pin.log3(rotation_of(x_true) @ rotation_of(x_est).T)
    e[3:] = x_true[9:] - x_est[9:]
    return e


def euler_zyx(R: np.ndarray) -> tuple[float, float, float]:
    """(roll, pitch, yaw) [rad] of ``R = Rz(yaw) Ry(pitch) Rx(roll)``."""
    roll = math.atan2(R[2, 1], R[2, 2])
    pitch = -math.asin(max(-1.0, min(1.0, R[2, 0])))
    yaw = math.atan2(R[1, 0], R[0, 0])
    return roll, pitch, yaw


def euler_covariance(R: np.ndarray, P_attitude: np.ndarray) -> np.ndarray:
    """(3, 3) covariance of (roll, pitch, yaw) [rad^2] from the global attitude error's ``P_attitude``.

    A world-axes rotation is ``dtheta = J_w(rpy) drpy`` with ``J_w = [Rz Ry e_x, Rz e_y, e_z]`` (pinocchio's
    ``computeRpyJacobian(rpy, WORLD)``, which the tests compare), so ``drpy = J_w^-1 dtheta``, whose rows are
    ``(c_y, s_y, 0) / c_p`` (roll), ``(-s_y, c_y, 0)`` (pitch), ``(t_p c_y, t_p s_y, 1)`` (yaw)."""
    _, pitch, yaw = euler_zyx(R)
    cy, sy, cp, tp = math.cos(yaw), math.sin(yaw), math.cos(pitch), math.tan(pitch)
    Ji = np.array([[cy / cp, sy / cp, 0.0], [-sy, cy, 0.0], [tp * cy, tp * sy, 1.0]])
    return Ji @ P_attitude @ Ji.T
