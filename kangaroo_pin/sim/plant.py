"""The plant: the robot's rigid-body dynamics (Pinocchio ABA) with rolling arc contact, springs, motors and stops.

One physics step of length dt [s] (default 0.5 ms, see docs/sim.md for the step study):

1. ``pin.computeJointJacobians`` (forward kinematics + WORLD joint Jacobians), then the contact candidates'
   points, gaps and rows (:mod:`kangaroo_pin.sim.contact`, numba) and the tail-stop rows.
2. If no candidate is within ``contact_margin_m`` of the ground (or may reach it within the step) and the tail
   is clear of its stops, the step is smooth: classical RK4 on ``pin.aba`` (4 ABA calls; drive and spring torques
   re-evaluated at each stage).
3. Otherwise a velocity-level time-stepping step (semi-implicit Euler): v_f = v + dt ABA(q, v, tau),
   ``pin.computeMinverse``, impulses on the Delassus matrix W = J M^-1 J^T (projected Gauss-Seidel with an exact
   per-contact Coulomb solve), v+ = v_f + M^-1 J^T lambda, q+ = q + dt v+.

Generalised torques: the three drives (:mod:`kangaroo_pin.robot.drives`, voltage held over the control period)
and the spring joints tau = -K q - b qdot (K, b from RobotParams; the URDF's <dynamics damping> is not read,
Pinocchio's ABA ignores ``model.damping``). The drives' rotor inertia N^2 J_rotor is put in ``model.armature``.

Faults of the simulation itself (non-finite or runaway state) raise :class:`PlantDiverged` (a SimulationError)
naming the time, the state and the likely cause; the plant's state is left at the last good step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np
import pinocchio as pin

from kangaroo_pin.errors import ParameterError, SimulationError, check_range
from kangaroo_pin.kernel_entry import entry_point
from kangaroo_pin.model import KangarooModel
from kangaroo_pin.params import LegGeometry
from kangaroo_pin.robot.conventions import ACTUATED_JOINTS, SPRING_JOINTS, TAIL_JOINT
from kangaroo_pin.robot.drives import HIP_MOTOR, TAIL_MOTOR, MotorParams, rotor_armature
from kangaroo_pin.sim import contact3d_kernels as _c3
from kangaroo_pin.sim import contact_kernels as _c
from kangaroo_pin.sim import rk4_kernels as _rk
from kangaroo_pin.sim.contact import ContactCandidates
from kangaroo_pin.sim.contact_kernels import ARC, CIRCLE, POINT, StepScalars
from kangaroo_pin.sim.drive_kernels import drive_table, generalized_torques, joint_index_table
from kangaroo_pin.sim.terrain import FlatGround, Terrain

CANDIDATE_NAMES: tuple[str, ...] = (
    "arc_left",
    "arc_right",
    "body_front_bottom",
    "body_rear_bottom",
    "body_front_top",
    "body_rear_top",
    "tail_tip",
)
"""Names of the contact candidates, in the order of every per-contact array (the sagittal root)."""

CANDIDATE_NAMES_3D: tuple[str, ...] = (
    "arc_left",
    "arc_right",
    "body_front_bottom_left",
    "body_front_bottom_right",
    "body_rear_bottom_left",
    "body_rear_bottom_right",
    "body_front_top_left",
    "body_front_top_right",
    "body_rear_top_left",
    "body_rear_top_right",
    "tail_tip",
)
"""Names of the contact candidates of the 3-D plant (free-flyer root): the arcs, the body box's 8 corners, the
tail tip (``Plant.candidate_names``)."""

ACTUATED: tuple[str, str, str] = ACTUATED_JOINTS
"""The driven joints, in the order of the voltages (kangaroo_pin.robot.conventions.ACTUATED_JOINTS)."""

ROOT_JOINT_ID: int = 1
"""Pinocchio id of the root joint, whose body is the robot's body box."""

PITCH_LOCK_ARMATURE_KG_M2: float = 1e9
"""Armature put on the pitch DoF by ``lock_pitch``: an (effectively) infinite pitch inertia [kg m^2]."""


@dataclass(frozen=True)
class PlantConfig:
    """Settings of the plant (SI units).

    Attributes:
        dt_s: physics step [s] (0.5 ms: converged to < 0.5 % in stance time, see docs/sim.md).
        friction_coefficient: Coulomb mu between every candidate and the ground (0.8: rubber tread on a
            floor, our choice).
        rim: ``"arc"`` (the real 108 deg arc with its ends) or ``"full-circle"`` (R-SLIP idealisation).
        smooth_integrator: ``"rk4"`` for contact-free steps, or ``"euler"`` (semi-implicit everywhere).
        contact_margin_m: candidates closer than this become (speculative) contact rows [m].
        stop_margin_rad: the tail within this of a stop gets a stop row [rad].
        erp: fraction of a penetration (or stop overshoot) removed per step (Baumgarte-type drift correction).
        penetration_slop_m: penetration left uncorrected, so resting contacts do not chatter [m].
        hip_motor, tail_motor: drive figures.
        motors_enabled: False = drivers disabled, windings open (no current, no torque).
        reflect_rotor_inertia: put N^2 J_rotor into the armature of the actuated joints.
        lock_pitch: give the pitch DoF a 1e9 kg m^2 armature (the R-SLIP comparison: body pitch locked).
        max_speed: |v| (any component, m/s or rad/s) above this is a runaway [-].
        max_solver_sweeps, solver_tolerance: PGS limits.
        clearance_accel_bound_m_per_s2: on flat ground, while every candidate is clear, the contact check is skipped
            for as many steps as no candidate could close its gap even accelerating towards the ground at this
            bound (100 g; the leg tips reach ~200 m/s^2 under full drive torque) [m/s^2]; 0 disables the skip.
        clearance_tail_accel_bound_rad_per_s2: the same bound for the tail approaching a stop [rad/s^2].
        merge_clear_steps: in :meth:`Plant.advance` (a control period of n steps; SimBackend's tick), while the
            clearance skip covers all n steps, take them as one RK4 step of n dt (2 ms at the defaults: 4 ABA
            instead of 16); when it does not, check the contacts at the period's first step and take the rest as
            one step if that check finds it clear (8 ABA instead of 16). RK4's error grows as the step's fourth
            power: over a 0.25 s flight 2.3e-5 rad and 2.8e-3 rad/s, both on the leg spring ringing at 190 rad/s
            (3e-4 of its swing), against 1.0e-7 rad at 0.5 ms (tests/test_speed4_merged_steps.py); the contact
            steps' own error is first order (0.37 % of the
            lift-off velocity at 0.5 ms, docs/sim.md). False: always n steps of dt.
        ground_sinkage_m: 0 (default) = rigid ground; > 0 = a compliant ground (grass, a mat) that yields this much
            under the whole robot's weight standing on its two legs (0-0.05 m): each contact gets the normal
            stiffness k = M g / (2 sinkage), M the plant model's total mass (see :func:`ground_stiffness_n_per_m`).
        ground_damping_ratio: the compliant ground's damping as the ratio zeta of the robot's mass on the two
            legs' ground springs (0-2; 0.5: a drop's coefficient of restitution about 0.16); each contact's
            damping c = zeta sqrt(2 k M).
        lateral_compliance_ratio: the 3-D plant only (free-flyer root): each contact's lateral friction row is
            soft, u_t2 + rho W_t2t2 lambda_t2 = 0 while sticking, rho this ratio (0-1): the legs' sideways
            compliance, which makes the two legs' lateral split unique (see docs/sim.md, "The 3-D plant").
    """

    dt_s: float = 0.0005
    friction_coefficient: float = 0.8
    rim: Literal["arc", "full-circle"] = "arc"
    smooth_integrator: Literal["rk4", "euler"] = "rk4"
    contact_margin_m: float = 0.002
    stop_margin_rad: float = 0.02
    erp: float = 0.2
    penetration_slop_m: float = 1e-4
    hip_motor: MotorParams = field(default_factory=lambda: HIP_MOTOR)
    tail_motor: MotorParams = field(default_factory=lambda: TAIL_MOTOR)
    motors_enabled: bool = True
    reflect_rotor_inertia: bool = True
    lock_pitch: bool = False
    max_speed: float = 500.0
    max_solver_sweeps: int = 200
    solver_tolerance: float = 1e-10
    clearance_accel_bound_m_per_s2: float = 1000.0
    clearance_tail_accel_bound_rad_per_s2: float = 5000.0
    merge_clear_steps: bool = True
    ground_sinkage_m: float = 0.0
    ground_damping_ratio: float = 0.5
    lateral_compliance_ratio: float = 0.25

    def __post_init__(self) -> None:
        check_range("dt_s", self.dt_s, 0.0, 0.01, "s", low_open=True)
        check_range("friction_coefficient", self.friction_coefficient, 0.0, 10.0)
        check_range("ground_sinkage_m", self.ground_sinkage_m, 0.0, 0.05, "m")
        check_range("ground_damping_ratio", self.ground_damping_ratio, 0.0, 2.0)
        check_range("contact_margin_m", self.contact_margin_m, 0.0, 0.1, "m")
        check_range("erp", self.erp, 0.0, 1.0)
        check_range("lateral_compliance_ratio", self.lateral_compliance_ratio, 0.0, 1.0)
        if self.rim not in ("arc", "full-circle"):
            raise ParameterError(f"rim = {self.rim!r} is not valid; choose 'arc' or 'full-circle'")
        if self.smooth_integrator not in ("rk4", "euler"):
            raise ParameterError(f"smooth_integrator = {self.smooth_integrator!r}; choose 'rk4' or 'euler'")

    def with_(self, **changes) -> PlantConfig:
        return replace(self, **changes)


@dataclass(frozen=True)
class TruthSample:
    """The plant's true state at one instant, for logs and tests only (never given to the controller).

    Attributes:
        t_s: time [s].
        q, v: configuration and velocity (Pinocchio order; ``Plant.coordinate_names``).
        contact_active: (ncand,) candidate pushed on the ground in the last physics step (CANDIDATE_NAMES order).
        contact_points_m: (ncand, 3) candidate points in world [m].
        contact_forces_n: (ncand, 3) mean contact forces of the last physics step, world axes [N].
        stop_torque_nm: tail-stop torque on the tail joint over the last physics step [N m].
        voltages_v, motor_currents_a, motor_torques_nm: drives (hip_left, hip_right, tail) [V, A, N m].
        energy_j: total mechanical energy [J] (kinetic incl. rotor armature + gravity + springs).
        work_drives_j, work_damping_j: work done since set_state by the drives and by the spring damping [J].
        com_m: whole-robot centre of mass in world [m].
    """

    t_s: float
    q: np.ndarray
    v: np.ndarray
    contact_active: np.ndarray
    contact_points_m: np.ndarray
    contact_forces_n: np.ndarray
    stop_torque_nm: float
    voltages_v: np.ndarray
    motor_currents_a: np.ndarray
    motor_torques_nm: np.ndarray
    energy_j: float
    work_drives_j: float
    work_damping_j: float
    com_m: np.ndarray


def ground_stiffness_n_per_m(model: pin.Model, cfg: PlantConfig) -> float:
    """Normal stiffness of the compliant ground per contact, k = M g / (2 sinkage) [N/m] (0: rigid ground).

    M is the model's total mass (``pin.computeTotalMass``) and g its gravity: the robot standing still on its two
    legs sinks ``cfg.ground_sinkage_m``.
    """
    if cfg.ground_sinkage_m <= 0.0:
        return 0.0
    weight = pin.computeTotalMass(model) * float(np.linalg.norm(model.gravity.linear))
    return weight / (2.0 * cfg.ground_sinkage_m)


def ground_damping_ns_per_m(model: pin.Model, cfg: PlantConfig) -> float:
    """Normal damping of the compliant ground per contact, c = zeta sqrt(2 k M) [N s/m] (0: rigid ground): the
    robot's mass M on the two contacts' springs 2 k has the damping ratio ``cfg.ground_damping_ratio``."""
    k = ground_stiffness_n_per_m(model, cfg)
    return cfg.ground_damping_ratio * math.sqrt(2.0 * k * pin.computeTotalMass(model)) if k > 0.0 else 0.0


class PlantDiverged(SimulationError):
    """The simulation reached a non-finite or runaway state.

    Attributes:
        t_s: time of the last good state [s].
        q, v: that state.
        cause: the likely cause, in words.
    """

    def __init__(
        self,
        t_s: float,
        q: np.ndarray,
        v: np.ndarray,
        cause: str,
        names: list[str],
        rate_names: list[str] | None = None,
    ) -> None:
        self.t_s = t_s
        self.q = np.array(q)
        self.v = np.array(v)
        self.cause = cause
        state = ", ".join(f"{n}={x:.6g}" for n, x in zip(names, self.q))
        rate_names = rate_names or [f"{n}_dot" for n in names]
        rates = ", ".join(f"{n}={x:.6g}" for n, x in zip(rate_names, self.v))
        super().__init__(
            f"simulation diverged at t = {t_s:.6f} s: {cause}. Last good state: q = [{state}]; v = [{rates}]"
        )


class Plant:
    """The simulated robot: state (q, v, t), drive voltages (held), and one physics step at a time.

    Args:
        robot: the Pinocchio robot (``load_robot()``); its model is copied (armature is set on the copy).
        config: plant settings.
        terrain: the ground (flat at z = 0 by default).
    """

    def __init__(self, robot: KangarooModel, config: PlantConfig | None = None, terrain: Terrain | None = None):
        self.robot = robot
        self.config = config or PlantConfig()
        self.terrain = terrain or FlatGround()
        self.model = self._model_with_armature(robot, self.config)
        self.data = self.model.createData()
        self._euclidean = self.model.nq == self.model.nv
        self._three_d = robot.root == "free-flyer"
        self._root_nv = robot.root_nv
        self._init_drives_and_springs(robot, self.config)
        self._tail_q = robot.q_index(TAIL_JOINT)
        self._tail_v = robot.v_index(TAIL_JOINT)
        self._tail_lo = float(robot.params.tail_lower_limit_rad)
        self._tail_hi = float(robot.params.tail_upper_limit_rad)
        self.candidates = self._contact_candidates(robot, self.config)
        self._init_candidate_tables(self.candidates)
        self.step_scalars = self._step_scalars_of(self.config)
        self._P = self.step_scalars.pack()
        self._init_state_and_buffers()
        self._names = self._coordinate_names()
        if robot.root == "sagittal":
            self._rate_names = [f"{n}_dot" for n in self._names]
        else:
            self._rate_names = ["vx_body", "vy_body", "vz_body", "wx_body", "wy_body", "wz_body"] + [
                f"{n}_dot" for n in robot.joint_names
            ]
        self.steps = 0
        self.smooth_steps = 0

    # ------------------------------------------------------------------ construction steps
    @staticmethod
    def _model_with_armature(robot: KangarooModel, cfg: PlantConfig) -> pin.Model:
        """A copy of the robot's model with the drives' rotor inertia (and the pitch lock) as armature."""
        m = robot.model.copy()
        arm = rotor_armature(robot, cfg.hip_motor, cfg.tail_motor) if cfg.reflect_rotor_inertia else np.zeros(m.nv)
        if cfg.lock_pitch:
            if robot.root != "sagittal":
                raise ParameterError("lock_pitch needs the sagittal root")
            arm[2] = PITCH_LOCK_ARMATURE_KG_M2
        m.armature = arm
        return m

    def _init_drives_and_springs(self, robot: KangarooModel, cfg: PlantConfig) -> None:
        """The tables of :func:`generalized_torques`: the drives (ACTUATED order) and the leg springs."""
        p = robot.params
        self._act_v = np.array([robot.v_index(j) for j in ACTUATED], dtype=np.int64)
        self._act_q = np.array([robot.q_index(j) for j in ACTUATED], dtype=np.int64)
        self._spring_q = np.array([robot.q_index(j) for j in SPRING_JOINTS], dtype=np.int64)
        self._spring_v = np.array([robot.v_index(j) for j in SPRING_JOINTS], dtype=np.int64)
        self._K = float(p.spring_stiffness_nm_per_rad)
        self._b = float(p.spring_damping_nms_per_rad)
        self._drives = drive_table((cfg.hip_motor, cfg.hip_motor, cfg.tail_motor), cfg.motors_enabled, self._K, self._b)
        self._idx = joint_index_table(self._act_v, self._act_q, self._spring_v, self._spring_q)

    @staticmethod
    def _contact_candidates(robot: KangarooModel, cfg: PlantConfig) -> ContactCandidates:
        """The arcs (rim centres), the body box's four sagittal corners and the tail tip (CANDIDATE_NAMES order);
        on the free-flyer root the box's eight corners (CANDIDATE_NAMES_3D order)."""
        if robot.root == "free-flyer":
            return Plant._contact_candidates_3d(robot, cfg)
        p, m = robot.params, robot.model
        kind = ARC if cfg.rim == "arc" else CIRCLE
        geo = LegGeometry(p)
        xb, hb, half = p.r_b_m, 0.5 * p.body_height_m, 0.5 * p.body_length_m

        def frame_point(name: str) -> np.ndarray:
            return np.array(m.frames[robot.frame_id(name)].placement.translation)

        local = np.array(
            [
                frame_point("arc_centre_left"),
                frame_point("arc_centre_right"),
                [xb + half, 0, -hb],
                [xb - half, 0, -hb],
                [xb + half, 0, hb],
                [xb - half, 0, hb],
                frame_point("tail_tip"),
            ],
            dtype=float,
        )
        body, tail = ROOT_JOINT_ID, robot.joint_id(TAIL_JOINT)
        joint_ids = (robot.joint_id(SPRING_JOINTS[0]), robot.joint_id(SPRING_JOINTS[1]), body, body, body, body, tail)
        return ContactCandidates(
            names=CANDIDATE_NAMES,
            joint_ids=joint_ids,
            kinds=(kind, kind) + (POINT,) * 5,
            local_points_m=local,
            rim_radius_m=float(p.rim_radius_m),
            psi_lo_rad=geo.psi_spring_rad,
            psi_hi_rad=geo.psi_tip_rad,
        )

    @staticmethod
    def _contact_candidates_3d(robot: KangarooModel, cfg: PlantConfig) -> ContactCandidates:
        """The arcs (rim centres, at the hips' lateral offsets), the body box's eight corners and the tail tip."""
        p, m = robot.params, robot.model
        geo = LegGeometry(p)
        xb, hb, half, wb = p.r_b_m, 0.5 * p.body_height_m, 0.5 * p.body_length_m, 0.5 * p.body_width_m

        def frame_point(name: str) -> np.ndarray:
            return np.array(m.frames[robot.frame_id(name)].placement.translation)

        corners = [[xb + sx * half, sy * wb, sz * hb] for sz in (-1.0, 1.0) for sx in (1.0, -1.0) for sy in (1.0, -1.0)]
        local = np.array(
            [frame_point("arc_centre_left"), frame_point("arc_centre_right"), *corners, frame_point("tail_tip")]
        )
        body, tail = ROOT_JOINT_ID, robot.joint_id(TAIL_JOINT)
        kind = ARC if cfg.rim == "arc" else CIRCLE
        return ContactCandidates(
            names=CANDIDATE_NAMES_3D,
            joint_ids=(robot.joint_id(SPRING_JOINTS[0]), robot.joint_id(SPRING_JOINTS[1])) + (body,) * 8 + (tail,),
            kinds=(kind, kind) + (POINT,) * 9,
            local_points_m=local,
            rim_radius_m=float(p.rim_radius_m),
            psi_lo_rad=geo.psi_spring_rad,
            psi_hi_rad=geo.psi_tip_rad,
        )

    def _init_candidate_tables(self, cands: ContactCandidates) -> None:
        """The kernels' candidate tables: bodies (one placement each), body index and kind, local points, and
        each body's mask of supporting velocity columns."""
        m = self.model
        self._bodies = np.array(list(dict.fromkeys(cands.joint_ids)), dtype=np.int64)
        body_index = {int(jid): b for b, jid in enumerate(self._bodies)}
        self._cand_int = np.array(
            [[body_index[jid], kind] for jid, kind in zip(cands.joint_ids, cands.kinds)], dtype=np.int64
        )
        self._cand_local = np.array(cands.local_points_m, dtype=float)
        self._r = cands.rim_radius_m
        self._mask = np.zeros((len(self._bodies), m.nv))
        for bi, jid in enumerate(self._bodies):
            for sj in m.supports[int(jid)]:
                if sj == 0:
                    continue
                jm = m.joints[sj]
                self._mask[bi, jm.idx_v : jm.idx_v + jm.nv] = 1.0

    def _step_scalars_of(self, cfg: PlantConfig) -> StepScalars:
        flat = self.terrain.is_flat  # the clearance skip is for flat ground only
        k, c = ground_stiffness_n_per_m(self.model, cfg), ground_damping_ns_per_m(self.model, cfg)
        return StepScalars(
            rim_radius_m=self._r,
            psi_lo_rad=self.candidates.psi_lo_rad,
            psi_hi_rad=self.candidates.psi_hi_rad,
            dt_s=cfg.dt_s,
            contact_margin_m=cfg.contact_margin_m,
            tail_lower_rad=self._tail_lo,
            tail_upper_rad=self._tail_hi,
            stop_margin_rad=cfg.stop_margin_rad,
            tail_q_index=self._tail_q,
            tail_v_index=self._tail_v,
            erp=cfg.erp,
            penetration_slop_m=cfg.penetration_slop_m,
            friction_coefficient=cfg.friction_coefficient,
            max_solver_sweeps=cfg.max_solver_sweeps,
            solver_tolerance=cfg.solver_tolerance,
            clearance_accel_bound_m_per_s2=cfg.clearance_accel_bound_m_per_s2 if flat else 0.0,
            clearance_tail_accel_bound_rad_per_s2=cfg.clearance_tail_accel_bound_rad_per_s2 if flat else 0.0,
            ground_stiffness_n_per_m=k,
            ground_damping_ns_per_m=c,
        )

    def _init_state_and_buffers(self) -> None:
        """State (q, v, t, volts), the last step's outputs, the kernels' work arrays and views into pin.Data."""
        m, nc, nb = self.model, len(self.candidates.names), len(self._bodies)
        self._H = np.zeros((nb, 4, 4))
        # 3-D: (anchor x, anchor y, height, dh/dx, dh/dy); sagittal: (anchor x, height, slope)
        self._terrain = np.zeros((5 if self._three_d else 3, nc))
        if self.terrain.is_flat:
            self._terrain[2 if self._three_d else 1] = self.terrain.flat_height_m
        self._geom = np.zeros((nc, _c3.GEOM3_COLUMNS if self._three_d else 8))
        self._rows = np.zeros((3, nc, m.nv))
        self._act = np.zeros(nc, dtype=np.int64)
        self._flags = np.zeros(3, dtype=np.int64)
        self._skip = 0
        # outputs of the last step (truth)
        self.contact_impulses = np.zeros((nc, 3))  # (n, t1, t2) [N s]
        self._info = np.zeros(2)
        # the smooth step's work table (rk4_kernels: W's rows); the voltages, torques, drive outputs and drive
        # table are views of it, so the fused RK4 kernels read and write them through one argument
        nd = self._drives.shape[0] - 1
        self._work = np.zeros(_rk.work_table_shape(m.nv, nd))
        self._work[_rk.DRIVES :, : self._drives.shape[1]] = self._drives
        self._drives = self._work[_rk.DRIVES :, : self._drives.shape[1]]
        self._drive_out = self._work[_rk.OUT : _rk.OUT + 3, :3]
        self.last_step_contact = False
        self.work_drives_j = 0.0
        self.work_damping_j = 0.0
        # state and buffers (q and v are swapped with *_next after each step: copy them if you keep them)
        self.q = pin.neutral(m)
        self.v = np.zeros(m.nv)
        self.t = 0.0
        self.volts = self._work[_rk.VOLTS, :nd]
        self._tau = self._work[_rk.TAU, : m.nv]
        self._q_next = self.q.copy()
        self._v_next = np.zeros(m.nv)
        self._stages = np.zeros((6, m.nv))
        nv = m.nv
        self._q2, self._v2, self._q3, self._v3, self._q4, self._v4 = (
            self._work[r, :nv] for r in (_rk.Q2, _rk.V2, _rk.Q3, _rk.V3, _rk.Q4, _rk.V4)
        )
        self._scratch_q = np.zeros(m.nq)
        self._shadow = np.full(2 * m.nv, np.nan)  # (q, v) after the last RK4 step: detects outside edits
        self._rk4 = self.config.smooth_integrator == "rk4"
        self._merge = self.config.merge_clear_steps and self._rk4 and self.model.nq == m.nv
        self._speed2 = self.config.max_speed**2
        # persistent views into pin.Data (Pinocchio updates them in place)
        d = self.data
        self._Jview = d.J
        self._Minv_view = d.Minv
        views = []
        for jid in self._bodies:
            views += [d.oMi[int(jid)].rotation, d.oMi[int(jid)].translation]
        self._oMi_views = tuple(views)
        # the same placements as one strided view of data.oMi (None: packed from the views)
        self._oMi_table = None if self._three_d else _c.placement_table(d, m.njoints)
        self._init_kernel_entries()

    def _init_kernel_entries(self) -> None:
        """The smooth step's kernels as entry points for these float64 buffers, the drive tables and Pinocchio's
        accelerations (:mod:`kangaroo_pin.kernel_entry`: the same code without numba's per-call dispatch)."""
        q, z, st = self.q, self._v_next, self._stages
        self._k_torques = entry_point(
            generalized_torques, q, self.v, self.volts, self._drives, self._idx, self._tau, self._drive_out
        )
        self._k_stage = entry_point(_rk.rk_stage, q, z, z, z, 0.0, st[0], st[1])
        self._k_combine = entry_point(_rk.rk4_combine, q, z, st, z, z, z, z, 0.0, self._q_next, z, self._shadow)
        self._k_unchanged = entry_point(_rk.state_unchanged, q, self.v, self._shadow)
        W, idx = self._work, self._idx
        self._k_rk_start = entry_point(_rk.rk4_start, q, self.v, W, idx)
        self._k_rk_next = entry_point(_rk.rk4_next, W, idx, z, 1, 0.0)
        self._k_rk_finish = entry_point(_rk.rk4_finish, W, z, 0.0, self._q_next, z, self._shadow)
        if self._three_d:
            return
        # the 2-D contact path's (its buffers are fixed; nact an int)
        self._k_pack = entry_point(_c.pack_placements, *self._oMi_views, self._H)
        if self._oMi_table is not None:
            self._k_pack_table = entry_point(_c.pack_placement_table, self._oMi_table, self._bodies, self._H)
        self._k_geometry = entry_point(
            _c.step_geometry, self._H, self._Jview, q, self.v, self._cand_int, self._cand_local, self._mask,
            self._P, self._terrain, self._geom, self._rows, self._act, self._flags,
        )  # fmt: skip
        self._k_contact = entry_point(
            _c.contact_step, self._Minv_view, q, self.v, z, self._geom, self._rows, self._act, 0, self._flags,
            self._P, self._q_next, self._v_next, self.contact_impulses, self._info,
        )  # fmt: skip

    # ------------------------------------------------------------------ last-step outputs
    @property
    def points(self) -> np.ndarray:
        """(ncand, 3) candidate points in world [m] at the start of the last step."""
        return self._geom[:, 0:3]

    @property
    def normals(self) -> np.ndarray:
        return self._geom[:, 3:6]

    @property
    def gaps(self) -> np.ndarray:
        """(ncand,) signed distances to the ground [m] (negative: penetration)."""
        return self._geom[:, 6]

    @property
    def rim_psi(self) -> np.ndarray:
        """(ncand,) link-frame rim angle of the arc candidates' points [rad] (nan for fixed points)."""
        return self._geom[:, 7]

    @property
    def tangents(self) -> tuple[np.ndarray, np.ndarray]:
        """(t1, t2), each (ncand, 3): the friction rows' directions at the start of the last step (world axes)."""
        if self._three_d:
            return self._geom[:, 8:11], self._geom[:, 11:14]
        n = self.normals
        return np.stack([n[:, 2], np.zeros(len(n)), -n[:, 0]], axis=1), np.tile([0.0, 1.0, 0.0], (len(n), 1))

    @property
    def candidate_names(self) -> tuple[str, ...]:
        """Names of the contact candidates (CANDIDATE_NAMES, or CANDIDATE_NAMES_3D on the free-flyer root)."""
        return self.candidates.names

    @property
    def contact_active(self) -> np.ndarray:
        """(ncand,) True where the candidate pushed on the ground in the last step."""
        return self.contact_impulses[:, 0] > 0.0

    @property
    def stop_torque_nm(self) -> float:
        """Mean torque of the tail stops on the tail joint over the last step [N m] (+ pushes the tail up)."""
        return float(self._info[0])

    @property
    def solver_sweeps(self) -> int:
        return int(self._info[1])

    def drive_state(self) -> tuple[np.ndarray, np.ndarray]:
        """(currents [A], joint torques [N m]) of the drives (hip_left, hip_right, tail) at the current state."""
        tau = np.zeros(self.model.nv)
        out = np.zeros((3, 3))
        generalized_torques(self.q, self.v, self.volts, self._drives, self._idx, tau, out)
        return out[0].copy(), out[1].copy()

    # ------------------------------------------------------------------ state
    def _coordinate_names(self) -> list[str]:
        if self.robot.root == "sagittal":
            names = ["x", "z", "pitch"]
        else:
            names = ["x", "y", "z", "qx", "qy", "qz", "qw"][: self.model.nq - (self.model.nv - 6)]
        names += self.robot.joint_names
        return names

    @property
    def coordinate_names(self) -> list[str]:
        return list(self._names)

    @property
    def dt(self) -> float:
        return self.config.dt_s

    def set_state(self, q: np.ndarray, v: np.ndarray, t_s: float = 0.0) -> None:
        """Set configuration q, velocity v and time t [s]."""
        self.robot.check_configuration(q, v)
        self.q[:] = q
        self.v[:] = v
        self.contact_impulses[:] = 0.0
        self._info[:] = 0.0
        self._skip = 0
        self.t = float(t_s)
        self.work_drives_j = 0.0
        self.work_damping_j = 0.0

    def add_velocity(self, dv: np.ndarray) -> None:
        """Add a generalized velocity change dv (nv,) [SI], e.g. an impulsive push M^-1 J^T p; the next step checks
        the contacts again (a skipped contact check in flight assumed the old velocity)."""
        dv = np.asarray(dv, dtype=float)
        if dv.shape != self.v.shape or not np.all(np.isfinite(dv)):
            raise ParameterError(f"dv must be a finite vector of shape {self.v.shape}; got {dv.shape}")
        self.v[:] = self.v + dv
        self._skip = 0

    def set_voltages(self, volts: np.ndarray) -> None:
        """Drive terminal voltages (hip_left, hip_right, tail) [V], held until changed."""
        u = np.asarray(volts, dtype=float)
        if u.shape != (3,) or not (math.isfinite(u[0]) and math.isfinite(u[1]) and math.isfinite(u[2])):
            raise ParameterError(f"voltages must be 3 finite numbers [V]; got {volts!r}")
        self.volts[:] = u

    # ------------------------------------------------------------------ physics
    def _torques(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """The drive and spring torques at (q, v) into self._tau (and the drive outputs); returns self._tau."""
        if self._euclidean:  # through the work table (rk4_start: two array arguments fewer, the same arithmetic)
            self._k_rk_start(q, v, self._work, self._idx)
        else:
            self._k_torques(q, v, self.volts, self._drives, self._idx, self._tau, self._drive_out)
        return self._tau

    def _integrate(self, q: np.ndarray, v: np.ndarray, h: float) -> np.ndarray:
        if self._euclidean:
            return q + h * v
        return pin.integrate(self.model, q, h * v)

    def _geometry_and_classify(self, q: np.ndarray, v: np.ndarray) -> int:
        pin.computeJointJacobians(self.model, self.data, q)
        H = self._H
        if self._three_d:
            _c.pack_placements(*self._oMi_views, H)  # type: ignore[call-arg]  # (numba's Dispatcher stub: no *args)
            return self._geometry_and_classify_3d(q, v)
        if self._oMi_table is not None:
            self._k_pack_table(self._oMi_table, self._bodies, H)
        else:
            self._k_pack(*self._oMi_views, H)
        if not self.terrain.is_flat:
            ter = self._terrain
            _c.anchor_abscissae(H, self._cand_int[:, 0], self._cand_local, ter[0])
            self.terrain.height_and_slope(ter[0], ter[1], ter[2])
            if not np.all(np.isfinite(ter[1:])):
                raise PlantDiverged(
                    self.t,
                    self.q,
                    self.v,
                    f"the terrain height profile returned non-finite heights or slopes at x = {ter[0].tolist()} m",
                    self._names,
                    self._rate_names,
                )
        return self._k_geometry(
            H,
            self._Jview,
            q,
            v,
            self._cand_int,
            self._cand_local,
            self._mask,
            self._P,
            self._terrain,
            self._geom,
            self._rows,
            self._act,
            self._flags,
        )

    def _geometry_and_classify_3d(self, q: np.ndarray, v: np.ndarray) -> int:
        """The 3-D candidates' geometry on the height field h(x, y) (free-flyer root); returns the active count."""
        ter = self._terrain
        if not self.terrain.is_flat:
            _c3.anchor_xy(self._H, self._cand_int[:, 0], self._cand_local, ter[0], ter[1])
            self.terrain.height_and_gradient(ter[0], ter[1], ter[2], ter[3], ter[4])
            if not np.all(np.isfinite(ter[2:])):
                raise PlantDiverged(
                    self.t,
                    self.q,
                    self.v,
                    "the terrain height field returned non-finite heights or gradients at "
                    f"(x, y) = {list(zip(ter[0].tolist(), ter[1].tolist()))} m",
                    self._names,
                    self._rate_names,
                )
        return _c3.step_geometry_3d(
            self._H,
            self._Jview,
            q,
            v,
            self._cand_int,
            self._cand_local,
            self._mask,
            self._P,
            ter,
            self._geom,
            self._rows,
            self._act,
            self._flags,
        )

    def step(self) -> None:
        """Advance the state by one physics step dt."""
        if self._skip > 0 and self._k_unchanged(self.q, self.v, self._shadow):
            self._skip -= 1  # certainly clear of ground and stops (see clearance_accel_bound_m_per_s2)
            self._step_rk4()
        else:
            nact = self._geometry_and_classify(self.q, self.v)
            if nact == 0 and self._rk4 and self._flags[0] == 0 and self._flags[1] == 0:
                self._skip = int(self._flags[2]) if self._euclidean else 0
                self._step_rk4()
            else:
                self._skip = 0
                self._step_contact(nact)
        self.t += self.config.dt_s
        self.steps += 1

    def advance(self, n_steps: int) -> None:
        """Advance the state by ``n_steps`` physics steps dt (``PlantConfig.merge_clear_steps``, Euclidean q, RK4):
        while the clearance skip certainly covers them all, as one RK4 step of n_steps dt; otherwise the first step
        checks the contacts (at once, even if an earlier check's skip still covered it: a check is never wrong)
        and, when that check finds the rest of the period certainly clear, the rest is one RK4 step, else step by
        step. Without merging: n_steps steps. The time advances by dt n_steps times either way (the same clock)."""
        if not self._merge:
            for _ in range(n_steps):
                self.step()
            return
        if self._skip >= n_steps and self._k_unchanged(self.q, self.v, self._shadow):
            self._merged_step(n_steps)
            return
        self._skip = 0
        self.step()
        rest = n_steps - 1
        if rest > 0 and self._skip >= rest and self._k_unchanged(self.q, self.v, self._shadow):
            self._merged_step(rest)
            return
        for _ in range(rest):
            self.step()

    def _merged_step(self, n_steps: int) -> None:
        """One RK4 step of n_steps dt that the clearance skip covers."""
        dt = self.config.dt_s
        self._skip -= n_steps
        self._step_rk4(n_steps * dt)
        for _ in range(n_steps):
            self.t += dt
        self.steps += n_steps
        self.smooth_steps += n_steps - 1

    def _swap(self) -> None:
        self.q, self._q_next = self._q_next, self.q
        self.v, self._v_next = self._v_next, self.v

    def _account(self, dt: float) -> None:
        self.work_drives_j += float(self._drive_out[2, 0]) * dt
        self.work_damping_j += float(self._drive_out[2, 1]) * dt

    def _step_rk4(self, h_s: float | None = None) -> None:
        """One RK4 step of ``h_s`` [s] (default dt)."""
        if not self._euclidean:
            self._step_rk4_reference()
            return
        m, d = self.model, self.data
        dt = self.config.dt_s if h_s is None else h_s
        q0, v0, W, idx, tau = self.q, self.v, self._work, self._idx, self._tau
        aba, nxt = pin.aba, self._k_rk_next
        self._k_rk_start(q0, v0, W, idx)
        a1 = aba(m, d, q0, v0, tau)
        self._account(dt)
        nxt(W, idx, a1, 1, dt)
        a = aba(m, d, self._q2, self._v2, tau)
        nxt(W, idx, a, 2, dt)
        a = aba(m, d, self._q3, self._v3, tau)
        nxt(W, idx, a, 3, dt)
        a = aba(m, d, self._q4, self._v4, tau)
        s = self._k_rk_finish(W, a, dt, self._q_next, self._v_next, self._shadow)
        self._end_smooth_step(s, a1)

    def _end_smooth_step(self, speed2: float, a1: np.ndarray) -> None:
        """A smooth step's end, both RK4 paths: stop on divergence (``speed2`` = |v_next|^2, ``a1`` the step's first
        acceleration, for the report), take the new state, clear the last contact step's impulses and count."""
        if not speed2 < self._speed2:
            self._diverged(self._q_next, self._v_next, a1)
        self._swap()
        if self.last_step_contact or self._info[0] != 0.0:
            self.contact_impulses[:] = 0.0
            self._info[:] = 0.0
        self.last_step_contact = False
        self.smooth_steps += 1

    def _step_rk4_reference(self) -> None:
        """The RK4 step with one kernel call per stage update and torque evaluation (:func:`rk_stage`,
        :func:`generalized_torques`, :func:`rk4_combine`): the readable reference of the fused path (Euclidean q),
        and the path of a non-Euclidean q (free flyer, ``pin.integrate``)."""
        m, d, dt = self.model, self.data, self.config.dt_s
        q0, v0 = self.q, self.v
        gt = self._k_torques
        volts, drives, idx, tau, out = self.volts, self._drives, self._idx, self._tau, self._drive_out
        aba = pin.aba
        gt(q0, v0, volts, drives, idx, tau, out)
        a1 = aba(m, d, q0, v0, tau)
        self._account(dt)
        if self._euclidean:
            st = self._stages
            q2, v2, q3, v3, q4, v4 = st
            stage = self._k_stage
            stage(q0, v0, v0, a1, 0.5 * dt, q2, v2)
            gt(q2, v2, volts, drives, idx, tau, out)
            a2 = aba(m, d, q2, v2, tau)
            stage(q0, v0, v2, a2, 0.5 * dt, q3, v3)
            gt(q3, v3, volts, drives, idx, tau, out)
            a3 = aba(m, d, q3, v3, tau)
            stage(q0, v0, v3, a3, dt, q4, v4)
            gt(q4, v4, volts, drives, idx, tau, out)
            a4 = aba(m, d, q4, v4, tau)
            s = self._k_combine(q0, v0, st, a1, a2, a3, a4, dt, self._q_next, self._v_next, self._shadow)
        else:
            q2 = self._integrate(q0, v0, 0.5 * dt)
            v2 = v0 + 0.5 * dt * a1
            a2 = aba(m, d, q2, v2, self._torques(q2, v2))
            q3 = self._integrate(q0, v2, 0.5 * dt)
            v3 = v0 + 0.5 * dt * a2
            a3 = aba(m, d, q3, v3, self._torques(q3, v3))
            q4 = self._integrate(q0, v3, dt)
            v4 = v0 + dt * a3
            a4 = aba(m, d, q4, v4, self._torques(q4, v4))
            vbar = (v0 + 2.0 * v2 + 2.0 * v3 + v4) * (1.0 / 6.0)
            self._q_next[:] = self._integrate(q0, vbar, dt)
            self._v_next[:] = v0 + (dt / 6.0) * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
            s = float(self._v_next @ self._v_next) + 0.0 * float(self._q_next @ self._q_next)
        self._end_smooth_step(s, a1)

    def _step_contact(self, nact: int) -> None:
        m, d, dt = self.model, self.data, self.config.dt_s
        q, v = self.q, self.v
        a = pin.aba(m, d, q, v, self._torques(q, v))
        self._account(dt)
        if nact > 0 or self._flags[0] or self._flags[1]:
            pin.computeMinverse(m, d, q)
        if self._three_d:
            self._step_contact_3d(nact, a)
            return
        # for a non-Euclidean q (free flyer) the kernel's own q update is meaningless: it goes to scratch and
        # pin.integrate does it; the kernel still reads the tail angle from q for the stop rows
        q_out = self._q_next if self._euclidean else self._scratch_q
        s = self._k_contact(
            self._Minv_view,
            q,
            v,
            a,
            self._geom,
            self._rows,
            self._act,
            nact,
            self._flags,
            self._P,
            q_out,
            self._v_next,
            self.contact_impulses,
            self._info,
        )
        if not self._euclidean:
            self._q_next[:] = pin.integrate(m, q, dt * self._v_next)
        self.last_step_contact = nact > 0
        if not s < self._speed2:
            self._diverged(self._q_next, self._v_next, a)
        self._swap()

    def _step_contact_3d(self, nact: int, a: np.ndarray) -> None:
        """The 3-D contact step (free-flyer root): impulses from the 3-D kernels, q+ = pin.integrate(q, dt v+)."""
        s = _c3.contact_step_3d(
            self._Minv_view,
            self.q,
            self.v,
            a,
            self._geom,
            self._rows,
            self._act,
            nact,
            self._flags,
            self._P,
            self.config.lateral_compliance_ratio,
            self._v_next,
            self.contact_impulses,
            self._info,
        )
        if s < self._speed2:
            self._q_next[:] = pin.integrate(self.model, self.q, self.config.dt_s * self._v_next)
        self.last_step_contact = nact > 0
        if not s < self._speed2:
            self._diverged(self._q_next, self._v_next, a)
        self._swap()

    # ------------------------------------------------------------------ faults
    def _diverged(self, qn: np.ndarray, vn: np.ndarray, a: np.ndarray) -> None:
        """The new state is non-finite (the kernels fold q into the |v|^2 they return) or too fast: raise."""
        raise PlantDiverged(self.t, self.q, self.v, self._likely_cause(qn, vn, a), self._names, self._rate_names)

    def _likely_cause(self, qn: np.ndarray, vn: np.ndarray, a: np.ndarray) -> str:
        if not np.all(np.isfinite(self.volts)):
            return "non-finite drive voltage command"
        if not np.all(np.isfinite(self._tau)):
            return "non-finite generalised torque (drive or spring model, check the parameters)"
        if not np.all(np.isfinite(self._terrain)):
            return "the terrain height profile returned non-finite heights or slopes"
        if not np.all(np.isfinite(a)):
            return "ABA returned a non-finite acceleration (non-finite torque or singular inertia)"
        if not np.all(np.isfinite(vn)) or not np.all(np.isfinite(qn)):
            return (
                "the contact solver produced a non-finite velocity (degenerate Delassus matrix; "
                f"{self.solver_sweeps} sweeps)"
            )
        k = int(np.argmax(np.abs(vn)))
        i = int(np.argmin(self.gaps))
        if self.gaps[i] < -0.01 - 3.0 * self.config.ground_sinkage_m:
            return (
                f"runaway: |{self._rate_names[k]}| = {abs(float(vn[k])):.4g} with {self.candidates.names[i]} "
                f"{-float(self.gaps[i]):.3g} m below the ground (a contact pushed through or missed: was the "
                "state edited from outside without set_state?)"
            )
        # the stiffest mode the explicit step must resolve: a spring on the arc's inertia
        pin.computeMinverse(self.model, self.data, self.q)
        w = math.sqrt(self._K * max(float(self.data.Minv[self._spring_v[0], self._spring_v[0]]), 0.0))
        return (
            f"runaway: |{self._rate_names[k]}| = {abs(float(vn[k])):.4g} exceeds max_speed = "
            f"{self.config.max_speed}; the step dt = {self.config.dt_s:.3g} s may be too large for the "
            f"spring (omega*dt = {w * self.config.dt_s:.3g} with omega = sqrt(K / I_arc) = {w:.4g} rad/s; "
            f"explicit stepping needs omega*dt < 2)"
        )

    # ------------------------------------------------------------------ truth
    def energy_j(self, q: np.ndarray | None = None, v: np.ndarray | None = None) -> float:
        """Total mechanical energy [J]: kinetic (incl. rotor armature) + gravity + springs."""
        q = self.q if q is None else q
        v = self.v if v is None else v
        ke = pin.computeKineticEnergy(self.model, self.data, q, v)
        pe = pin.computePotentialEnergy(self.model, self.data, q)
        qs = q[self._spring_q]
        if self.config.lock_pitch:
            ke -= 0.5 * PITCH_LOCK_ARMATURE_KG_M2 * float(v[2]) ** 2
        return float(ke + pe + 0.5 * self._K * float(qs @ qs))

    def contact_forces_world(self) -> np.ndarray:
        """(ncand, 3) mean contact force of the last step in world axes [N] (impulse / dt)."""
        lam = self.contact_impulses
        n = self.normals
        if self._three_d:
            t1, t2 = self.tangents
            return (lam[:, :1] * n + lam[:, 1:2] * t1 + lam[:, 2:3] * t2) / self.config.dt_s
        t1 = np.stack([n[:, 2], np.zeros(len(n)), -n[:, 0]], axis=1)
        t2 = np.array([0.0, 1.0, 0.0])
        return (lam[:, :1] * n + lam[:, 1:2] * t1 + lam[:, 2:3] * t2) / self.config.dt_s

    def truth_sample(self) -> TruthSample:
        """The current true state (copies)."""
        cur, tau = self.drive_state()
        return TruthSample(
            t_s=self.t,
            q=self.q.copy(),
            v=self.v.copy(),
            contact_active=self.contact_active.copy(),
            contact_points_m=self.points.copy(),
            contact_forces_n=self.contact_forces_world(),
            stop_torque_nm=self.stop_torque_nm,
            voltages_v=self.volts.copy(),
            motor_currents_a=cur,
            motor_torques_nm=tau,
            energy_j=self.energy_j(),
            work_drives_j=self.work_drives_j,
            work_damping_j=self.work_damping_j,
            com_m=self.com(),
        )

    def frame_velocity(self, frame: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(rotation frame->world, linear velocity in world axes [m/s], angular velocity in the frame [rad/s])."""
        m, d = self.model, self.data
        fid = self.robot.frame_id(frame)
        pin.forwardKinematics(m, d, self.q, self.v)
        oMf = pin.updateFramePlacement(m, d, fid)
        vel_lwa = pin.getFrameVelocity(m, d, fid, pin.LOCAL_WORLD_ALIGNED)
        rot = np.array(oMf.rotation)
        return rot, np.array(vel_lwa.linear), rot.T @ np.array(vel_lwa.angular)

    def frame_placement(self, frame: str) -> pin.SE3:
        m, d = self.model, self.data
        pin.forwardKinematics(m, d, self.q)
        return pin.updateFramePlacement(m, d, self.robot.frame_id(frame)).copy()

    def com(self) -> np.ndarray:
        return np.array(pin.centerOfMass(self.model, self.data, self.q, False))


__all__ = [
    "Plant",
    "PlantConfig",
    "PlantDiverged",
    "TruthSample",
    "CANDIDATE_NAMES",
    "CANDIDATE_NAMES_3D",
    "PITCH_LOCK_ARMATURE_KG_M2",
    "ground_stiffness_n_per_m",
    "ground_damping_ns_per_m",
]
