"""The controller's belief model: its own Pinocchio model of the robot and what it infers from the estimate.

The model is the URDF robot (the controller's belief: mass and stiffness errors against the plant are possible
and tested) plus the drives' rotor inertia reflected through the gearheads as armature (N^2 J_rotor =
3.6e-3 kg m^2: more than a leg's own inertia about the hip). From the EKF's estimate and the encoders it gives

* the estimated configuration and velocity (:meth:`BeliefModel.estimated_configuration`); no encoder sees the
  leg springs, so in stance their deflection is solved from the estimated height
  (:meth:`BeliefModel.stance_spring_angle`);
* in stance, the rolling contact of both arcs on flat ground (:meth:`BeliefModel.stance_contact_model`): the
  constraint rows, their drift J-dot v, and a velocity consistent with rolling (forward speed and spring rate,
  neither measured, solved from the rows);
* the pitch model of the QP (:meth:`BeliefModel.pitch_model`), with the leg springs' torques in stance (the URDF
  has no spring element, so Pinocchio's b does not carry them); per tick through the compiled kernels of
  :mod:`kangaroo_pin.control.belief_kernels`, equal to rounding to the readable
  :meth:`BeliefModel.pitch_model_reference` (numpy products; ``tests/test_belief_kernels.py``);
* the COM's horizontal velocity from the IMU's (:meth:`BeliefModel.com_forward_speed`).

Frames: world x forward, z up; pitch about +y (positive nose-down); rotations about +y act on (x, z).
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np
import pinocchio as pin

from kangaroo_pin.control.belief_kernels import pitch_model_rows, rolling_velocity
from kangaroo_pin.control.pitch_model import PitchModel, pitch_model
from kangaroo_pin.kernel_entry import entry_point
from kangaroo_pin.model import KangarooModel
from kangaroo_pin.params import LegGeometry
from kangaroo_pin.robot.conventions import ACTUATED_JOINTS, HIP_JOINTS, SPRING_JOINTS, TAIL_JOINT
from kangaroo_pin.robot.drives import MotorParams, rotor_armature


class Estimate(Protocol):
    """What the belief and the modes read of the EKF's estimate (:class:`kangaroo_pin.estimation.PitchEstimate`):
    whether it is usable, pitch [rad] and its rate [rad/s], IMU height [m] and vertical velocity [m/s]."""

    @property
    def ok(self) -> bool: ...
    @property
    def pitch_rad(self) -> float: ...
    @property
    def pitch_rate_rad_per_s(self) -> float: ...
    @property
    def height_m(self) -> float: ...
    @property
    def vertical_velocity_m_per_s(self) -> float: ...


class BeliefModel:
    """The controller's Pinocchio model (with the rotor armature) and the quantities derived from it.

    Args:
        robot: the controller's robot model (sagittal root).
        hip_motor, tail_motor: the drives as the controller knows them (their rotor inertia is the armature).

    Attributes:
        model, data: the Pinocchio model with armature, and its data (overwritten by every method).
        pitch_index: the pitch's index in q and v; hip_v_indices, tail_v_index, spring_v_indices: velocity indices.
        hip_inertia_kg_m2, tail_inertia_kg_m2: the joints' diagonal of M (armature included) at the nominal
            configuration, for the servos' feed-forward.
        tail_limits_rad: the tail's stops (lower, upper).
        imu_in_body_m: (x, z) of the IMU relative to the hip axis, body frame.
        spring_in_hip_m, centre_from_spring_m: (x, z) of the spring joint P_s in the hip frame, and of the rim
            centre C relative to P_s in the rod frame.
    """

    def __init__(self, robot: KangarooModel, hip_motor: MotorParams, tail_motor: MotorParams) -> None:
        self.robot = robot
        m = pin.Model(robot.model)
        m.armature = rotor_armature(robot, hip_motor, tail_motor)
        self.model = m
        self.data = m.createData()
        self.pitch_index = robot.pitch_q_index
        self.hip_v_indices: tuple[int, int] = (robot.v_index(HIP_JOINTS[0]), robot.v_index(HIP_JOINTS[1]))
        self.tail_v_index = robot.v_index(TAIL_JOINT)
        self.spring_v_indices: tuple[int, int] = (robot.v_index(SPRING_JOINTS[0]), robot.v_index(SPRING_JOINTS[1]))
        self._iq_joints = tuple(robot.q_index(j) for j in ACTUATED_JOINTS)  # (hip left, hip right, tail)
        self._iq_springs = [robot.q_index(j) for j in SPRING_JOINTS]
        self._fid_imu = robot.frame_id("imu")
        self._fid_centres = [robot.frame_id(f"arc_centre_{s}") for s in ("left", "right")]
        p = robot.params
        self.rim_radius_m = p.rim_radius_m
        self.spring_stiffness_nm_per_rad = p.spring_stiffness_nm_per_rad
        self.gravity_m_per_s2 = p.gravity_m_per_s2
        self.tail_limits_rad = (p.tail_lower_limit_rad, p.tail_upper_limit_rad)
        self._q_nominal = robot.nominal_configuration(z=0.2)
        M = pin.crba(m, self.data, self._q_nominal)  # with the armature
        self.hip_inertia_kg_m2 = float(M[self.hip_v_indices[0], self.hip_v_indices[0]])
        self.tail_inertia_kg_m2 = float(M[self.tail_v_index, self.tail_v_index])
        imu = robot.model.frames[self._fid_imu].placement.translation
        self.imu_in_body_m = (float(imu[0]), float(imu[2]))
        geo = LegGeometry(p)
        self.spring_in_hip_m = geo.spring_in_hip
        cx, cz = geo.rim_centre_in_hip
        self.centre_from_spring_m = (cx - geo.spring_in_hip[0], cz - geo.spring_in_hip[1])
        # the kernels' buffers (pitch_model): contact rows and drift, torques, an empty set of rows for flight
        self._J = np.zeros((4, m.nv))
        self._drift = np.zeros(4)
        self._tau = np.zeros(m.nv)
        self._no_rows = np.zeros((0, m.nv))
        self._no_drift = np.zeros(0)
        self._a0 = np.zeros(m.nv)
        self._nv = m.nv
        # the kernel's entry point for Pinocchio's M^-1 and b and these buffers (kangaroo_pin.kernel_entry)
        pin.computeMinverse(m, self.data, self._q_nominal)
        b = pin.nonLinearEffects(m, self.data, self._q_nominal, self._a0)
        self._Minv = self.data.Minv  # a persistent view: computeMinverse writes into it
        self._pitch_model_rows = entry_point(
            pitch_model_rows, self._Minv, b, self._tau, self._J, self._drift, 0, 0, 0, 0, 0.0
        )

    def imu_touchdown_height_m(self, beta_rad: float) -> float:
        """Height of the IMU above flat ground at a touchdown at landing angle ``beta_rad``, body level [m]."""
        return self.rim_radius_m * (1.0 + math.sin(beta_rad)) + self.imu_in_body_m[1]

    def stance_spring_angle(self, pitch_rad: float, hip_rad: float, imu_height_m: float) -> float:
        """Spring deflection that puts the rolling rim on flat ground (its centre r above it) [rad].

        The rim centre C is r from the spring joint P_s (P_s lies on the rim): with a = pitch + hip and the
        rotation about +y acting on (x, z), z_C = z_hip + z(R(a) P_s) + z(R(a + s) (C - P_s)) = r, one equation
        in s with a closed-form solution; the root nearest rest is taken. 0 if the estimate does not fit.
        """
        r = self.rim_radius_m
        sx, sz = self.spring_in_hip_m
        dx, dz = self.centre_from_spring_m
        imu_x, imu_z = self.imu_in_body_m
        c, sn = math.cos(pitch_rad), math.sin(pitch_rad)
        z_hip = imu_height_m - (-imu_x * sn + imu_z * c)
        a = pitch_rad + hip_rad
        z_ps = -sx * math.sin(a) + sz * math.cos(a)
        # z(R(a+s) d) = -dx sin(a+s) + dz cos(a+s) = rho cos(a + s + delta)
        rho = math.hypot(dx, dz)
        delta = math.atan2(dx, dz)
        arg = (r - z_hip - z_ps) / rho
        if not -1.0 <= arg <= 1.0:
            return 0.0
        base = math.acos(arg)
        roots = [math.remainder(x, 2 * math.pi) for x in (base - a - delta, -base - a - delta)]
        return min(roots, key=abs)

    def estimated_configuration(
        self,
        est: Estimate,
        joint_angles_rad: np.ndarray,
        joint_rates_rad_per_s: np.ndarray,
        stance: bool,
        spring_rad: float,
        forward_speed_m_per_s: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """(q, v) of the model from the estimate, the encoders' (hip left, hip right, tail) angles [rad] and rates
        [rad/s], and the forward speed taken for the root [m/s].

        Springs: at rest in flight; in stance ``spring_rad`` (:meth:`stance_spring_angle`). Height and vertical
        velocity: 0.2 m and 0 m/s when the estimate has none."""
        q = self._q_nominal.copy()
        q[1] = float(est.height_m) if math.isfinite(est.height_m) else 0.2
        q[self.pitch_index] = float(est.pitch_rad)
        i_l, i_r, i_t = self._iq_joints
        q[i_l], q[i_r], q[i_t] = joint_angles_rad
        if stance:
            for i in self._iq_springs:
                q[i] = spring_rad
        v = np.zeros(self._nv)
        v[0] = forward_speed_m_per_s
        v[1] = est.vertical_velocity_m_per_s if math.isfinite(est.vertical_velocity_m_per_s) else 0.0
        v[self.pitch_index] = est.pitch_rate_rad_per_s
        v[self.hip_v_indices[0]], v[self.hip_v_indices[1]], v[self.tail_v_index] = joint_rates_rad_per_s
        return q, v

    def stance_contact_model(
        self, q: np.ndarray, v: np.ndarray, solve_velocity: bool = False
    ) -> tuple[np.ndarray, np.ndarray]:
        """The rolling contact of both arcs on flat ground: (J, J-dot v) of its rows [1, m/s^2].

        Rows per arc: the rim centre's horizontal velocity minus r times the arc's angular rate (rolling, no
        slip), and its vertical velocity (the centre stays r above the ground), in world axes. With
        ``solve_velocity``, ``v``'s forward velocity and spring rates (not measured) are first replaced, in place,
        by the values that satisfy the rows given its other entries (least squares; both springs alike).
        """
        m, d = self.model, self.data
        pin.computeJointJacobians(m, d, q)
        pin.updateFramePlacements(m, d)
        r = self.rim_radius_m
        rows = []
        for fid in self._fid_centres:
            Jf = pin.getFrameJacobian(m, d, fid, pin.LOCAL_WORLD_ALIGNED)
            rows.append(Jf[0] - r * Jf[4])  # x velocity of the rim's lowest point: v_c + w x (0, 0, -r)
            rows.append(Jf[2])
        J = np.array(rows)
        if solve_velocity:
            i_s = self.spring_v_indices
            v[0] = 0.0
            for i in i_s:
                v[i] = 0.0
            Ju = np.stack([J[:, 0], J[:, i_s[0]] + J[:, i_s[1]]], axis=1)
            (vx, ds), *_ = np.linalg.lstsq(Ju, -(J @ v), rcond=None)
            v[0] = vx
            for i in i_s:
                v[i] = ds
        pin.forwardKinematics(m, d, q, v, np.zeros(m.nv))
        drift = []
        for fid in self._fid_centres:
            acc = pin.getFrameClassicalAcceleration(m, d, fid, pin.LOCAL_WORLD_ALIGNED)
            drift.append(acc.linear[0] - r * acc.angular[1])
            drift.append(acc.linear[2])
        return J, np.array(drift)

    def pitch_model(
        self,
        q: np.ndarray,
        v: np.ndarray,
        joint_torques_nm: tuple[float, float, float],
        stance: bool,
        spring_rad: float,
    ) -> PitchModel:
        """The QP's pitch model at (q, v) with the servos' (hip left, hip right, tail) torques [N m].

        In stance: the rolling contact (``v`` is made consistent with it, in place) and the springs' torques
        -K s at deflection ``spring_rad``. Computed by the kernels of :mod:`kangaroo_pin.control.belief_kernels`
        (equal to rounding to :meth:`pitch_model_reference`)."""
        m, d = self.model, self.data
        J, drift = self._no_rows, self._no_drift
        tau = self._tau
        tau[:] = 0.0
        tau[self.hip_v_indices[0]], tau[self.hip_v_indices[1]], tau[self.tail_v_index] = joint_torques_nm
        if stance:
            J, drift = self._rolling_rows(q, v)
            for i in self.spring_v_indices:
                tau[i] = -self.spring_stiffness_nm_per_rad * spring_rad
        pin.computeMinverse(m, d, q)
        b = pin.nonLinearEffects(m, d, q, v)
        ih = self.hip_v_indices
        return PitchModel(
            *self._pitch_model_rows(
                self._Minv, b, tau, J, drift, self.pitch_index, self.tail_v_index, ih[0], ih[1], 1e-8
            )
        )

    def _rolling_rows(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`stance_contact_model` with ``solve_velocity`` into the preallocated rows and drift (the two
        unknowns by :func:`rolling_velocity`; ``np.linalg.lstsq`` should its normal equations be singular)."""
        m, d = self.model, self.data
        pin.computeJointJacobians(m, d, q)
        pin.updateFramePlacements(m, d)
        r = self.rim_radius_m
        J = self._J
        for k, fid in enumerate(self._fid_centres):
            Jf = pin.getFrameJacobian(m, d, fid, pin.LOCAL_WORLD_ALIGNED)
            np.subtract(Jf[0], r * Jf[4], out=J[2 * k])
            J[2 * k + 1] = Jf[2]
        i_s = self.spring_v_indices
        if not rolling_velocity(J, v, i_s[0], i_s[1]):
            return self.stance_contact_model(q, v, solve_velocity=True)
        pin.forwardKinematics(m, d, q, v, self._a0)
        drift = self._drift
        for k, fid in enumerate(self._fid_centres):
            acc = pin.getFrameClassicalAcceleration(m, d, fid, pin.LOCAL_WORLD_ALIGNED)
            drift[2 * k] = acc.linear[0] - r * acc.angular[1]
            drift[2 * k + 1] = acc.linear[2]
        return J, drift

    def pitch_model_reference(
        self,
        q: np.ndarray,
        v: np.ndarray,
        joint_torques_nm: tuple[float, float, float],
        stance: bool,
        spring_rad: float,
    ) -> PitchModel:
        """:meth:`pitch_model` in numpy products (:func:`kangaroo_pin.control.pitch_model.pitch_model` on the rows
        of :meth:`stance_contact_model`): the readable reference the kernels are tested against."""
        m, d = self.model, self.data
        J = drift = None
        if stance:
            J, drift = self.stance_contact_model(q, v, solve_velocity=True)
        tau = np.zeros(m.nv)
        tau[self.hip_v_indices[0]], tau[self.hip_v_indices[1]], tau[self.tail_v_index] = joint_torques_nm
        if stance:
            for i in self.spring_v_indices:
                tau[i] = -self.spring_stiffness_nm_per_rad * spring_rad
        return pitch_model(
            m,
            d,
            q,
            v,
            tau,
            ip=self.pitch_index,
            it=self.tail_v_index,
            ih=self.hip_v_indices,
            contact_jacobian=J,
            contact_drift=drift,
        )

    def com_forward_speed(self, imu_forward_speed_m_per_s: float, q: np.ndarray, v: np.ndarray) -> float:
        """Horizontal COM velocity [m/s]: the IMU's plus the COM's velocity relative to the IMU from the joint and
        pitch rates in ``v`` (the legs and the tail swing against the body: up to ~0.1 m/s at lift-off).
        ``v``'s root translation is zeroed in place (it moves the IMU and the COM alike)."""
        v[0] = v[1] = 0.0
        m, d = self.model, self.data
        pin.centerOfMass(m, d, q, v)
        v_com = float(d.vcom[0][0])
        pin.updateFramePlacements(m, d)
        v_rel_imu = float(pin.getFrameVelocity(m, d, self._fid_imu, pin.LOCAL_WORLD_ALIGNED).linear[0])
        return imu_forward_speed_m_per_s + v_com - v_rel_imu
