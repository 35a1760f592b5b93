"""The tail law: in flight, the tail motion that holds the body pitch on its target while the legs swing.

In flight the only external force is gravity, which has no moment about the centre of mass, so the centroidal
angular momentum k_G is conserved. About the pitch axis (y) and with the sagittal root,

    k_y = A_p(q) pitch_rate + A_h(q) (hip rates) + A_s(q) (spring rates) + A_t(q) tail_rate = k_y(lift-off),

with A = the angular-y row of Pinocchio's centroidal momentum matrix A_G(q) on the URDF robot (the root's
translational columns drop out: translating the robot carries no momentum about its own COM). Given the leg's
flight trajectory and a pitch trajectory that goes from the lift-off pitch to the target (0 rad), this is an ODE
for the tail angle, integrated here with RK4 (:func:`tail_flight_trajectory`).

Cross-check (:func:`tail_flight_trajectory_planar`): the same conservation law from first principles on a planar
three-body model (body, both legs as one rigid leg with their springs at rest, tail), using only the parameters'
masses, COM offsets and inertias and planar kinematics, no Pinocchio. The paper's Eq. (5)/(6) is not used as
printed: besides its typos (m_l where the tail mass m_t belongs; C's arguments lose their time derivatives), it
balances gravity torques about the hip against inertial terms, which describes a robot whose hip is held fixed
(on a stand), not a flight phase: in free fall every part accelerates with g and gravity exerts no torque about
the COM, so the gravity terms vanish and what remains is the conservation of angular momentum used here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from kangaroo_pin.control.trajectories import LegFlightProfile, Quintic, fit_quintic
from kangaroo_pin.errors import ParameterError
from kangaroo_pin.mass_properties import (
    MassProperties,
    body_mass_properties,
    combine,
    leg_link_mass_properties,
    tail_mass_properties,
)
from kangaroo_pin.model import KangarooModel
from kangaroo_pin.params import LegGeometry, RobotParams
from kangaroo_pin.robot.conventions import HIP_JOINTS, SPRING_JOINTS, TAIL_JOINT

ANGULAR_Y_ROW: int = 4  # row of A_G holding the angular momentum about y (pitch axis)


@dataclass(frozen=True)
class PitchPlan:
    """Body pitch over the flight: a quintic from (pitch, rate) at lift-off to (target, 0) at touchdown, with
    zero acceleration at both ends [rad, rad/s]. With lift-off pitch and rate on target it is constant."""

    pitch_lo_rad: float
    pitch_rate_lo_rad_per_s: float
    target_rad: float
    flight_time_s: float

    def state(self, t: float) -> tuple[float, float]:
        T = self.flight_time_s
        s = min(max(t / T, 0.0), 1.0)
        p0, v0, p1 = self.pitch_lo_rad, self.pitch_rate_lo_rad_per_s * T, self.target_rad
        # quintic Hermite in s: p(0)=p0, p'(0)=v0, p''(0)=0, p(1)=p1, p'(1)=0, p''(1)=0
        h00 = 1 - 10 * s**3 + 15 * s**4 - 6 * s**5
        h10 = s - 6 * s**3 + 8 * s**4 - 3 * s**5
        h01 = 10 * s**3 - 15 * s**4 + 6 * s**5
        d00 = -30 * s**2 + 60 * s**3 - 30 * s**4
        d10 = 1 - 18 * s**2 + 32 * s**3 - 15 * s**4
        d01 = 30 * s**2 - 60 * s**3 + 30 * s**4
        return p0 * h00 + v0 * h10 + p1 * h01, (p0 * d00 + v0 * d10 + p1 * d01) / T


@dataclass(frozen=True)
class TailFlightSolution:
    """The tail over one flight phase.

    Attributes:
        t_s: sample times from lift-off (n+1,) [s].
        tail_rad, tail_rate_rad_per_s: tail joint angle and rate at those times.
        pitch_rad: the planned body pitch at those times.
        momentum_y_nms: the conserved centroidal angular momentum about y [N m s].
        quintic: the fitted b0..b5; fit_residual_rad: its max error [rad].
    """

    t_s: np.ndarray
    tail_rad: np.ndarray
    tail_rate_rad_per_s: np.ndarray
    pitch_rad: np.ndarray
    momentum_y_nms: float
    quintic: Quintic
    fit_residual_rad: float

    @property
    def range_rad(self) -> tuple[float, float]:
        return float(self.tail_rad.min()), float(self.tail_rad.max())


def _rk4(f, y0: float, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    y = np.empty(len(t))
    yd = np.empty(len(t))
    y[0] = y0
    for i in range(len(t) - 1):
        h = t[i + 1] - t[i]
        k1 = f(t[i], y[i])
        k2 = f(t[i] + 0.5 * h, y[i] + 0.5 * h * k1)
        k3 = f(t[i] + 0.5 * h, y[i] + 0.5 * h * k2)
        k4 = f(t[i + 1], y[i] + h * k3)
        yd[i] = k1
        y[i + 1] = y[i] + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    yd[-1] = f(t[-1], y[-1])
    return y, yd


def tail_flight_trajectory(
    robot: KangarooModel,
    leg: LegFlightProfile,
    *,
    tail_start_rad: float,
    tail_rate_lo_rad_per_s: float = 0.0,
    pitch_lo_rad: float = 0.0,
    pitch_rate_lo_rad_per_s: float = 0.0,
    pitch_target_rad: float = 0.0,
    steps: int = 100,
) -> TailFlightSolution:
    """Tail trajectory over a flight from Pinocchio's A_G(q) on the robot model (sagittal root).

    Both legs follow ``leg``; the springs are taken at rest (their arcs carry 0.19 kg and ring down quickly).
    The angular momentum is fixed by the lift-off state: hip rate ``leg.qd_lo``, tail rate, pitch rate.
    """
    if robot.root != "sagittal":
        raise ParameterError("the tail law works on the sagittal model; load it with load_robot('sagittal')")
    if steps < 10:
        raise ParameterError(f"steps = {steps} is too few; use >= 10")
    model = robot.model
    data = robot.create_data()
    iq_h = [robot.q_index(j) for j in HIP_JOINTS]
    iv_h = [robot.v_index(j) for j in HIP_JOINTS]
    iv_s = [robot.v_index(j) for j in SPRING_JOINTS]
    iq_t, iv_t = robot.q_index(TAIL_JOINT), robot.v_index(TAIL_JOINT)
    ip = robot.pitch_q_index
    plan = PitchPlan(pitch_lo_rad, pitch_rate_lo_rad_per_s, pitch_target_rad, leg.flight_time_s)
    q = robot.nominal_configuration(z=1.0)

    def row(t: float, tail: float) -> tuple[np.ndarray, float, float]:
        qh, qdh, _ = leg.state(t)
        p, pd = plan.state(t)
        q[ip] = p
        q[iq_h] = qh
        q[iq_t] = tail
        A = pin.computeCentroidalMap(model, data, q)[ANGULAR_Y_ROW]
        return A, qdh, pd

    A0, qdh0, pd0 = row(0.0, tail_start_rad)
    v0 = np.zeros(model.nv)
    v0[iv_h] = qdh0
    v0[ip] = pd0
    v0[iv_t] = tail_rate_lo_rad_per_s
    k = float(A0 @ v0)

    def rate(t: float, tail: float) -> float:
        A, qdh, pd = row(t, tail)
        rest = A[ip] * pd + (A[iv_h[0]] + A[iv_h[1]]) * qdh + 0.0 * sum(A[i] for i in iv_s)
        return (k - rest) / A[iv_t]

    t = np.linspace(0.0, leg.flight_time_s, steps + 1)
    tail, tail_rate = _rk4(rate, tail_start_rad, t)
    pitch = np.array([plan.state(ti)[0] for ti in t])
    quintic, residual = fit_quintic(t, tail, start=(tail[0], tail_rate[0]))
    return TailFlightSolution(t, tail, tail_rate, pitch, k, quintic, residual)


# ---------------------------------------------------------------- independent planar cross-check
@dataclass(frozen=True)
class PlanarBodies:
    """Mass properties of the planar three-body model [kg, m, kg m^2] (y-axis inertias about each COM)."""

    m_body: float
    c_body: tuple[float, float]  # body COM in the body frame (x, z)
    I_body: float
    m_leg: float  # both legs together
    c_leg: tuple[float, float]  # leg COM in the hip frame at hip angle 0, springs at rest
    I_leg: float  # both legs, about their COM
    m_tail: float
    pivot: tuple[float, float]  # tail pivot in the body frame
    r_tail: float  # pivot -> tail COM
    I_tail: float

    @classmethod
    def from_params(cls, params: RobotParams) -> PlanarBodies:
        rod, arc = leg_link_mass_properties(params)
        sx, sz = LegGeometry(params).spring_in_hip
        arc_in_hip = MassProperties(arc.mass, arc.com + np.array([sx, 0.0, sz]), arc.inertia)
        leg = combine([rod, arc_in_hip])
        body = body_mass_properties(params)
        tail = tail_mass_properties(params)
        return cls(
            body.mass,
            (body.com[0], body.com[2]),
            body.inertia[1, 1],
            2 * leg.mass,
            (leg.com[0], leg.com[2]),
            2 * leg.inertia[1, 1],
            tail.mass,
            (-params.r_th_m, 0.0),
            params.r_tv_m,
            tail.inertia[1, 1],
        )


def _rot(a: float, x: float, z: float) -> tuple[float, float]:
    """Rotation about +y by a, acting on (x, z)."""
    c, s = math.cos(a), math.sin(a)
    return x * c + z * s, -x * s + z * c


def planar_momentum_coefficients(b: PlanarBodies, pitch: float, hip: float, tail: float) -> tuple[float, float, float]:
    """(K_p, K_h, K_t) with k_y = K_p pitch_rate + K_h hip_rate + K_t tail_rate, about the system COM.

    First principles: k_y = sum_i I_i w_i + sum_i m_i [(r_i - c) x (v_i - v_c)]_y, with the velocity of a point
    at r from an axis turning at w about +y equal to w (r_z, -r_x), and (a x b)_y = a_z b_x - a_x b_z.
    """
    rb = _rot(pitch, *b.c_body)
    rl = _rot(pitch + hip, *b.c_leg)
    piv = _rot(pitch, *b.pivot)
    tl = _rot(pitch + tail, -b.r_tail, 0.0)
    rt = (piv[0] + tl[0], piv[1] + tl[1])
    masses = (b.m_body, b.m_leg, b.m_tail)
    pos = (rb, rl, rt)
    M = sum(masses)
    c = (sum(m * p[0] for m, p in zip(masses, pos)) / M, sum(m * p[1] for m, p in zip(masses, pos)) / M)

    def vel(r, w):  # velocity of point r about the hip origin for rate w about +y
        return (w * r[1], -w * r[0])

    def momentum(dp: float, dh: float, dt: float) -> float:
        vb = vel(rb, dp)
        vl = vel(rl, dp + dh)
        vt_ = vel(piv, dp)
        vt2 = vel(tl, dp + dt)
        vt = (vt_[0] + vt2[0], vt_[1] + vt2[1])
        vs = (vb, vl, vt)
        vc = (sum(m * v[0] for m, v in zip(masses, vs)) / M, sum(m * v[1] for m, v in zip(masses, vs)) / M)
        k = b.I_body * dp + b.I_leg * (dp + dh) + b.I_tail * (dp + dt)
        for m, p, v in zip(masses, pos, vs):
            ax, az = p[0] - c[0], p[1] - c[1]
            bx, bz = v[0] - vc[0], v[1] - vc[1]
            k += m * (az * bx - ax * bz)
        return k

    return momentum(1, 0, 0), momentum(0, 1, 0), momentum(0, 0, 1)


def tail_flight_trajectory_planar(
    params: RobotParams,
    leg: LegFlightProfile,
    *,
    tail_start_rad: float,
    tail_rate_lo_rad_per_s: float = 0.0,
    pitch_lo_rad: float = 0.0,
    pitch_rate_lo_rad_per_s: float = 0.0,
    pitch_target_rad: float = 0.0,
    steps: int = 100,
) -> TailFlightSolution:
    """The same tail law from the planar first-principles model (no Pinocchio): the cross-check."""
    b = PlanarBodies.from_params(params)
    plan = PitchPlan(pitch_lo_rad, pitch_rate_lo_rad_per_s, pitch_target_rad, leg.flight_time_s)
    qh0, qdh0, _ = leg.state(0.0)
    p0, pd0 = plan.state(0.0)
    Kp, Kh, Kt = planar_momentum_coefficients(b, p0, qh0, tail_start_rad)
    k = Kp * pd0 + Kh * qdh0 + Kt * tail_rate_lo_rad_per_s

    def rate(t: float, tail: float) -> float:
        qh, qdh, _ = leg.state(t)
        p, pd = plan.state(t)
        Kp, Kh, Kt = planar_momentum_coefficients(b, p, qh, tail)
        return (k - Kp * pd - Kh * qdh) / Kt

    t = np.linspace(0.0, leg.flight_time_s, steps + 1)
    tail, tail_rate = _rk4(rate, tail_start_rad, t)
    pitch = np.array([plan.state(ti)[0] for ti in t])
    quintic, residual = fit_quintic(t, tail, start=(tail[0], tail_rate[0]))
    return TailFlightSolution(t, tail, tail_rate, pitch, k, quintic, residual)
