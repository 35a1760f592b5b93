"""The kangaroo robot in Pinocchio: one call loads it, named access to joints and frames, mass and momentum.

>>> from kangaroo_pin import load_robot
>>> robot = load_robot()                    # sagittal root (x, z, pitch), the default
>>> q = robot.nominal_configuration(z=0.2)
>>> robot.total_mass_kg                     # 5.400
>>> robot.centroidal_momentum(q, v)          # h_G = A_G(q) v, [linear N s; angular N m s] about the COM

Root joints: ``"sagittal"`` is Pinocchio's composite PX (x forward) + PZ (z up) + RY (pitch about +y, REP 103:
positive pitch is nose-down); ``"free-flyer"`` is a 6-DoF free flyer (q holds a unit quaternion).
Every rigid-body quantity is Pinocchio's: centerOfMass, computeCentroidalMap (A_G),
computeCentroidalMomentum (h_G), computeCentroidalMapTimeVariation (dA_G/dt).
"""

from __future__ import annotations

import importlib.resources
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np
import pinocchio as pin

from kangaroo_pin import momentum
from kangaroo_pin.errors import FrameNotFound, ModelError, ParameterError
from kangaroo_pin.params import RobotParams
from kangaroo_pin.robot.conventions import HIP_JOINTS, TAIL_JOINT
from kangaroo_pin.validation import validate_urdf

RootKind = Literal["sagittal", "free-flyer"]
ROOT_KINDS: tuple[RootKind, ...] = ("sagittal", "free-flyer")


def default_urdf_path() -> Path:
    """Path of the shipped ``kangaroo.urdf`` (package data ``kangaroo_pin.urdf``; ``urdf/`` in the repo)."""
    try:
        return Path(str(importlib.resources.files("kangaroo_pin.urdf").joinpath("kangaroo.urdf")))
    except ModuleNotFoundError:  # pragma: no cover - running from a tree that was not installed
        return Path(__file__).resolve().parent.parent / "urdf" / "kangaroo.urdf"


def sagittal_root_joint() -> pin.JointModelComposite:
    """x (forward), z (up), pitch (about +y): the paper's planar analysis as a Pinocchio root joint."""
    root = pin.JointModelComposite()
    root.addJoint(pin.JointModelPX())
    root.addJoint(pin.JointModelPZ())
    root.addJoint(pin.JointModelRY())
    return root


@dataclass(frozen=True)
class KangarooModel:
    """The robot's Pinocchio model plus named access. Immutable; make a ``pin.Data`` per thread with create_data.

    Attributes:
        model: the Pinocchio model (root joint first).
        params: the parameters the shipped URDF was generated from (the tests check they agree).
        root: ``"sagittal"`` or ``"free-flyer"``.
        urdf_path: the file it was loaded from.
    """

    model: pin.Model
    params: RobotParams
    root: RootKind
    urdf_path: Path
    _data: pin.Data = field(repr=False, compare=False)

    # ------------------------------------------------------------------ names and indices
    @property
    def nq(self) -> int:
        return self.model.nq

    @property
    def nv(self) -> int:
        return self.model.nv

    @property
    def joint_names(self) -> list[str]:
        """Joint names except the universe and the root."""
        return [str(n) for n in self.model.names[2:]]

    def joint_id(self, name: str) -> int:
        if not self.model.existJointName(name):
            raise FrameNotFound(name, self.joint_names, kind="joint")
        return int(self.model.getJointId(name))

    def q_index(self, joint: str) -> int:
        """Index of a one-DoF joint's angle in q."""
        return int(self.model.joints[self.joint_id(joint)].idx_q)

    def v_index(self, joint: str) -> int:
        """Index of a one-DoF joint's rate in v (and of its torque in tau)."""
        return int(self.model.joints[self.joint_id(joint)].idx_v)

    def frame_id(self, name: str) -> int:
        if not self.model.existFrame(name):
            raise FrameNotFound(name, sorted({str(f.name) for f in self.model.frames}))
        return int(self.model.getFrameId(name))

    @property
    def root_nq(self) -> int:
        return int(self.model.joints[1].nq)

    @property
    def root_nv(self) -> int:
        return int(self.model.joints[1].nv)

    @property
    def pitch_q_index(self) -> int:
        """Index of the body pitch in q (sagittal root only)."""
        self._require_sagittal("pitch_q_index")
        return 2

    def _require_sagittal(self, what: str) -> None:
        if self.root != "sagittal":
            raise ModelError(f"{what} needs the sagittal root; this model has root {self.root!r}")

    # ------------------------------------------------------------------ configurations
    def create_data(self) -> pin.Data:
        return self.model.createData()

    def neutral(self) -> np.ndarray:
        return pin.neutral(self.model)

    def nominal_configuration(
        self, *, x: float = 0.0, z: float | None = None, pitch: float = 0.0, hip: float = 0.0, tail: float | None = None
    ) -> np.ndarray:
        """A configuration: root at (x, z) [m] with ``pitch`` [rad], both hips at ``hip`` [rad], springs at rest,
        tail at ``tail`` [rad] (default: its nominal 45 deg). ``z`` defaults to standing on the tips (2 r)."""
        q = self.neutral()
        z = 2.0 * self.params.rim_radius_m if z is None else z
        if self.root == "sagittal":
            q[:3] = (x, z, pitch)
        else:
            q[:3] = (x, 0.0, z)
            q[3:7] = pin.Quaternion(pin.utils.rpyToMatrix(0.0, pitch, 0.0)).coeffs()
        for j in HIP_JOINTS:
            q[self.q_index(j)] = hip
        q[self.q_index(TAIL_JOINT)] = self.params.tail_nominal_rad if tail is None else tail
        return q

    def check_configuration(self, q: np.ndarray, v: np.ndarray | None = None) -> None:
        q = np.asarray(q)
        if q.shape != (self.nq,) or not np.all(np.isfinite(q)):
            raise ParameterError(f"q must be a finite vector of shape ({self.nq},); got shape {q.shape}")
        if v is not None:
            v = np.asarray(v)
            if v.shape != (self.nv,) or not np.all(np.isfinite(v)):
                raise ParameterError(f"v must be a finite vector of shape ({self.nv},); got shape {v.shape}")

    # ------------------------------------------------------------------ mass properties and momentum
    @property
    def total_mass_kg(self) -> float:
        return float(pin.computeTotalMass(self.model))

    def link_masses_kg(self) -> dict[str, float]:
        """Mass carried by each joint's body (the body of the root joint is base_link) [kg]."""
        return {str(self.model.names[i]): float(self.model.inertias[i].mass) for i in range(1, self.model.njoints)}

    def com(self, q: np.ndarray, data: pin.Data | None = None) -> np.ndarray:
        """Whole-robot centre of mass in the world frame [m]."""
        return np.array(pin.centerOfMass(self.model, data or self._data, np.asarray(q, dtype=float), False))

    def centroidal_map(self, q: np.ndarray, data: pin.Data | None = None) -> np.ndarray:
        """A_G(q), (6, nv): maps v to h_G = [linear momentum; angular momentum about the COM], world axes."""
        return momentum.centroidal_map(self.model, data or self._data, np.asarray(q, dtype=float))

    def centroidal_momentum(self, q: np.ndarray, v: np.ndarray, data: pin.Data | None = None) -> np.ndarray:
        """h_G (6,): [linear momentum N s; angular momentum about the COM N m s], world axes (Pinocchio)."""
        return momentum.centroidal_momentum(
            self.model, data or self._data, np.asarray(q, dtype=float), np.asarray(v, dtype=float)
        )

    def centroidal_map_time_variation(self, q: np.ndarray, v: np.ndarray, data: pin.Data | None = None) -> np.ndarray:
        """dA_G/dt (6, nv) along velocity v (Pinocchio's computeCentroidalMapTimeVariation)."""
        return momentum.centroidal_map_time_variation(
            self.model, data or self._data, np.asarray(q, dtype=float), np.asarray(v, dtype=float)
        )

    def centroidal_momentum_bias(self, q: np.ndarray, v: np.ndarray, data: pin.Data | None = None) -> np.ndarray:
        """dA_G v (6,): dh_G/dt at zero joint acceleration [N; N m] (Pinocchio)."""
        return momentum.centroidal_momentum_bias(
            self.model, data or self._data, np.asarray(q, dtype=float), np.asarray(v, dtype=float)
        )

    def frame_placement(self, q: np.ndarray, frame: str, data: pin.Data | None = None) -> pin.SE3:
        """World placement of a named frame."""
        d = data or self._data
        pin.forwardKinematics(self.model, d, np.asarray(q, dtype=float))
        return pin.updateFramePlacement(self.model, d, self.frame_id(frame)).copy()

    def summary(self, q: np.ndarray | None = None) -> dict:
        """DoFs, joints with limits, link masses, total mass and COM (at the nominal configuration)."""
        q = self.nominal_configuration() if q is None else q
        joints = []
        for name in self.joint_names:
            j = self.joint_id(name)
            iq, iv = self.q_index(name), self.v_index(name)
            joints.append(
                {
                    "name": name,
                    "idx_q": iq,
                    "idx_v": iv,
                    "lower_rad": float(self.model.lowerPositionLimit[iq]),
                    "upper_rad": float(self.model.upperPositionLimit[iq]),
                    "velocity_limit_rad_per_s": float(self.model.velocityLimit[iv]),
                    "effort_limit_nm": float(self.model.effortLimit[iv]),
                    "actuated": name in HIP_JOINTS + (TAIL_JOINT,),
                    "body_mass_kg": float(self.model.inertias[j].mass),
                }
            )
        return {
            "urdf": str(self.urdf_path),
            "root": self.root,
            "nq": self.nq,
            "nv": self.nv,
            "joints": joints,
            "link_masses_kg": self.link_masses_kg(),
            "total_mass_kg": self.total_mass_kg,
            "com_in_world_m": self.com(q).tolist(),
            "configuration": "nominal: legs vertical (hip 0), springs at rest, tail 45 deg, standing on the tips",
        }


def load_robot(
    root: RootKind = "sagittal", urdf_path: str | Path | None = None, params: RobotParams | None = None
) -> KangarooModel:
    """Load the kangaroo robot into Pinocchio.

    Args:
        root: ``"sagittal"`` (x, z, pitch; default, the paper's planar analysis) or ``"free-flyer"``.
        urdf_path: a URDF to load instead of the shipped one (it is validated first).
        params: the parameters the file was made from (default: Table I/II defaults).
    Raises:
        ModelError: the file is malformed or lacks a joint or frame the framework needs.
        ParameterError: ``root`` is not one of the valid kinds.
    """
    if root not in ROOT_KINDS:
        raise ParameterError(f"root={root!r} is not valid; choose one of {ROOT_KINDS}")
    path = Path(urdf_path) if urdf_path is not None else default_urdf_path()
    validate_urdf(path)
    joint = sagittal_root_joint() if root == "sagittal" else pin.JointModelFreeFlyer()
    try:
        model = pin.buildModelFromUrdf(str(path), joint, "root")
    except (RuntimeError, ValueError) as exc:  # pragma: no cover - validation catches the known cases first
        raise ModelError(f"Pinocchio could not build the model: {exc}", path=str(path)) from exc
    return KangarooModel(
        model=model, params=params or RobotParams(), root=root, urdf_path=path, _data=model.createData()
    )
