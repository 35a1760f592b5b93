"""The 500 Hz controller: sensor samples in, motor voltages out, as on the robot's sbRIO.

Per tick (:meth:`Controller.step`):

1. encoders -> actuated joint angles, rates by differences over the tick;
2. the pitch EKF (all modes run it, so every run logs the estimate; only ``closed-loop`` acts on it);
3. phase detection from the accelerometer's world-vertical specific force (:mod:`kangaroo_pin.control.phase`);
4. references from the gait database entry of the coming touchdown: leg stance quintic / flight profile
   (re-planned at each lift-off from the measured hip angle and rate), tail flight quintic / stance return;
5. ``closed-loop`` only: the leg references are held in the world frame (the hip reference is shifted by the
   estimated pitch error, so the leg meets the ground at the planned landing angle whatever the body does),
   and the pitch QP (:mod:`kangaroo_pin.control.pitch_qp`) chooses a tail torque correction in flight and a
   hip torque correction in stance (after the stiff first part) from the full dynamics of the controller's
   Pinocchio model;
6. joint servos (PD + feedforward) -> voltages through the drive model (:mod:`kangaroo_pin.control.servo`), the
   back-EMF taken at the joint rate expected over the coming tick.

At each lift-off (closed loop): the lift-off forward speed is estimated (:mod:`kangaroo_pin.control.forward_speed`),
the gait stabiliser chooses the coming landing angle from the predicted touchdown angle and that speed
(:mod:`kangaroo_pin.control.gait`), and a stride-level integral on the lift-off pitch error shifts the stance's
pitch target.

The controller's model of the robot is the URDF (its belief: mass and stiffness errors against the plant are
possible and tested) plus the drives' rotor inertia as armature; in stance the QP's model adds the leg springs'
torques (not in the URDF), a velocity consistent with rolling (forward speed and spring rate solved from the
contact rows) and the contact drift J-dot v.

Modes: ``open-loop`` plays the leg and holds the tail at its nominal angle; ``tail-feedforward`` plays the leg
and the database's tail trajectories (the paper's robot); ``closed-loop`` adds estimation and regulation.

Fallback when the QP is not solved: the tail tracks its database (feed-forward) trajectory and the hips get no
correction on that tick; the event is counted (``qp_failures``) and reported in the tick's log record.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import pinocchio as pin
from kangaroo_pin.control.database import GaitDatabase, GaitEntry, load_default_database
from kangaroo_pin.control.forward_speed import StanceForwardSpeed
from kangaroo_pin.control.gait import (
    ForwardSpeedLoop,
    GaitStabilizer,
    GaitStabilizerConfig,
)
from kangaroo_pin.control.phase import (
    FLIGHT,
    STANCE,
    PhaseDetector,
    PhaseDetectorConfig,
)
from kangaroo_pin.control.pitch_qp import PitchQp, PitchQpConfig, QpResult, pitch_model
from kangaroo_pin.control.servo import (
    RateEstimator,
    ServoGains,
    torque_limits,
    voltage_for_torque,
)
from kangaroo_pin.control.trajectories import LegFlightProfile, TailStanceProfile

from kangaroo_pin.errors import ControlError, DatabaseError, ParameterError, check_range
from kangaroo_pin.model import KangarooModel, load_robot
from kangaroo_pin.robot.conventions import HIP_JOINTS, SPRING_JOINTS, TAIL_JOINT
from kangaroo_pin.robot.drives import HIP_MOTOR, TAIL_MOTOR, MotorParams, rotor_armature
from kangaroo_pin.robot.samples import MotorCommand, SensorSample

Mode = Literal["open-loop", "tail-feedforward", "closed-loop"]
MODES: tuple[str, ...] = ("open-loop", "tail-feedforward", "closed-loop")


@dataclass(frozen=True)
class ControllerConfig:
    """Everything the controller is built from (SI units inside; the CLI converts degrees)."""

    mode: Mode = "closed-loop"
    speed_m_per_s: float = 1.5
    alpha_rad: float = math.radians(44.0)
    beta_rad: float = math.radians(58.0)
    lookup: Literal["exact", "nearest", "interpolate"] = "interpolate"
    control_period_s: float = 0.002
    hip_gains: ServoGains = field(default_factory=lambda: ServoGains(60.0, 1.0))  # flight: track the profile
    # closed loop, stance: after the first part (stance_stiff_fraction of the expected stance: the touchdown and
    # compression, where the motor keeps the leg on the template's timing with hip_gains and puts the energy in
    # that the impacts take out), the leg moves nearly passively, as the R-SLIP's free rod would, and the pitch
    # QP's hip torque turns the body (a stiff position servo would absorb any torque correction). The open-loop
    # modes use hip_gains through the whole stance (the paper's playback).
    hip_stance_gains: ServoGains = field(default_factory=lambda: ServoGains(5.0, 5.0 / 60.0))
    stance_stiff_fraction: float = 0.3
    # closed loop, stance: the leg reference is shifted by this fraction of the pitch error (1: held in the world
    # frame, so the servo does not act on the pitch; 0: the database's body-frame reference, the servo then also
    # pulls the body's pitch back). In flight the reference is always held in the world frame.
    stance_world_weight: float = 1.0
    # closed loop: stride-to-stride integral on the lift-off pitch error, shifting the stance's pitch target: a
    # steady nose-down (or nose-up) push of the stance is taken out over a few strides instead of leaving the
    # robot in a pitched gait where the tail sits on a stop in flight and the hips saturate in stance
    stance_pitch_integral_gain: float = 0.1  # [rad of target shift per rad of lift-off error, per stride]
    stance_pitch_integral_limit_rad: float = math.radians(5.0)
    tail_return_limit_rad: float = math.radians(25.0)  # closed loop: at most this much tail return per stance
    # joint rates: low-pass of the encoder difference over the tick (0: none). The drives' back-EMF makes the
    # delivered torque sensitive to the rate the voltage is computed for (0.84 N m per rad/s of error), so a
    # lagging rate acts as hidden damping
    rate_smoothing: float = 0.0
    # the voltage for a torque is computed for the joint rate expected over the coming tick (the encoder
    # difference is the rate half a tick ago; extrapolated one tick: r_k + (r_k - r_(k-1))) instead of the last one
    extrapolate_back_emf: bool = True
    # the flight profile ends with the leg swinging at this fraction of the template's touchdown leg rate (the
    # full rate needs a saturated hip swing in the last ~15 ms of flight that kicks the body's pitch; none at all
    # lands the arc sliding)
    touchdown_leg_rate_scale: float = 0.25
    tail_gains: ServoGains = field(default_factory=lambda: ServoGains(40.0, 1.2))
    phase: PhaseDetectorConfig = field(default_factory=PhaseDetectorConfig)
    # what the phase detector thresholds: "vertical" (the specific force's world-vertical part, from the EKF's
    # pitch, which every mode runs; its magnitude on a tick without a usable estimate) or "norm" (its magnitude)
    phase_signal: Literal["vertical", "norm"] = "vertical"
    qp: PitchQpConfig = field(default_factory=PitchQpConfig)
    pitch_target_rad: float = 0.0
    hip_motor: MotorParams = HIP_MOTOR
    tail_motor: MotorParams = TAIL_MOTOR
    ekf: object | None = None  # a PitchEkfConfig; None: its defaults
    # closed loop: choose each touchdown's landing angle from the predicted touchdown angle (control/gait.py)
    stabilize_gait: bool = True
    gait: GaitStabilizerConfig = field(default_factory=GaitStabilizerConfig)

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ParameterError(f"mode = {self.mode!r}; valid modes: {', '.join(MODES)}")
        check_range("control_period_s", self.control_period_s, 0.0, 0.1, "s", low_open=True)
        check_range("pitch_target_rad", self.pitch_target_rad, -0.5, 0.5, "rad")
        check_range("stance_stiff_fraction", self.stance_stiff_fraction, 0.0, 1.0)
        check_range("stance_world_weight", self.stance_world_weight, 0.0, 1.0)
        check_range("stance_pitch_integral_gain", self.stance_pitch_integral_gain, 0.0, 10.0)
        check_range("stance_pitch_integral_limit_rad", self.stance_pitch_integral_limit_rad, 0.0, 0.5, "rad")
        check_range("tail_return_limit_rad", self.tail_return_limit_rad, 0.0, math.pi, "rad")
        check_range("rate_smoothing", self.rate_smoothing, 0.0, 1.0, high_open=True)
        check_range("touchdown_leg_rate_scale", self.touchdown_leg_rate_scale, 0.0, 2.0)
        if self.phase_signal not in ("vertical", "norm"):
            raise ParameterError(f"phase_signal = {self.phase_signal!r}; valid: 'vertical', 'norm'")


@dataclass(frozen=True)
class TickRecord:
    """What the controller did on one tick (for the run log)."""

    t_s: float
    phase: str
    hip_ref_rad: float
    tail_ref_rad: float
    hip_torque_nm: float
    tail_torque_nm: float
    volts: np.ndarray
    pitch_est_rad: float
    pitch_rate_est_rad_per_s: float
    qp: QpResult | None


class Controller:
    """Builds everything from its config in one call; raises before any run if the condition is not playable.

    Args:
        config: the controller's settings and commanded touchdown condition.
        robot: the controller's own robot model (its belief; default: the shipped URDF, sagittal root).
        database: the gait database (default: the shipped one).
    Raises:
        ControlError: the commanded condition is outside the database or not playable there.
    """

    def __init__(self, config: ControllerConfig | None = None, robot: KangarooModel | None = None,
                 database: GaitDatabase | None = None) -> None:
        self.config = config or ControllerConfig()
        c = self.config
        self.robot = robot or load_robot()
        self.database = database or load_default_database()
        try:
            self.entry: GaitEntry = self.database.lookup(c.speed_m_per_s, c.alpha_rad, c.beta_rad, c.lookup)
        except DatabaseError as exc:
            raise ControlError(f"the commanded condition cannot be played: {exc}") from exc
        self.nominal_entry = self.entry
        self.stabilizer: GaitStabilizer | None = None
        self._speed_loop: ForwardSpeedLoop | None = None
        if c.mode == "closed-loop" and c.stabilize_gait:
            self.stabilizer = GaitStabilizer.from_rslip(c.speed_m_per_s, c.alpha_rad, c.beta_rad,
                                                        self.database.rslip_params, c.gait)
            self._speed_loop = ForwardSpeedLoop(self.stabilizer)
        from kangaroo_pin.estimation import PitchEkf, PitchEkfConfig

        self._ekf_factory = lambda: PitchEkf(c.ekf or PitchEkfConfig(), self.robot)
        self.qp = PitchQp(c.qp)
        # the controller's model: the URDF robot plus the drives' rotor inertia reflected through the gearheads
        # (N^2 J_rotor = 3.6e-3 kg m^2: more than a leg's own inertia about the hip), as the datasheet gives it
        m = pin.Model(self.robot.model)
        m.armature = rotor_armature(self.robot, c.hip_motor, c.tail_motor)
        self._model = m
        self._data = m.createData()
        self._ip = self.robot.pitch_q_index
        self._ih = tuple(self.robot.v_index(j) for j in HIP_JOINTS)
        self._it = self.robot.v_index(TAIL_JOINT)
        self._is = tuple(self.robot.v_index(j) for j in SPRING_JOINTS)
        self._fid_imu = self.robot.frame_id("imu")
        self._fid_centres = [self.robot.frame_id(f"arc_centre_{s}") for s in ("left", "right")]
        self._tail_limits = (self.robot.params.tail_lower_limit_rad, self.robot.params.tail_upper_limit_rad)
        q0 = self.robot.nominal_configuration(z=0.2)
        M = pin.crba(m, self._data, q0)  # with the armature
        self._hip_inertia = float(M[self._ih[0], self._ih[0]])
        r = self.robot
        self._q_indices = {"hl": r.q_index("hip_left"), "hr": r.q_index("hip_right"), "t": r.q_index(TAIL_JOINT),
                           "s": [r.q_index(j) for j in SPRING_JOINTS], "q0": q0}
        imu = self.robot.model.frames[self.robot.frame_id("imu")].placement.translation
        self._imu_x, self._imu_z = float(imu[0]), float(imu[2])
        imu_z = self._imu_z
        from kangaroo_pin.params import LegGeometry

        geo = LegGeometry(self.robot.params)
        self._spring_in_hip = geo.spring_in_hip
        cx, cz = geo.rim_centre_in_hip
        self._centre_from_spring = (cx - geo.spring_in_hip[0], cz - geo.spring_in_hip[1])
        self._imu_touchdown_height_m = self.robot.params.rim_radius_m * (1.0 + math.sin(self.entry.beta_rad)) + imu_z
        self._tail_inertia = float(M[self._it, self._it])
        self.reset()

    # ------------------------------------------------------------------ lifecycle
    def reset(self, t0_s: float = 0.0) -> None:
        """Start over: phase flight, leg held at the landing angle, tail at its flight-start angle."""
        self.entry = e = self.nominal_entry
        self._next_entry = e
        self._flight_tail = e.tail_flight
        self._flight_tail_offset = 0.0
        self.landing_angles: list[float] = []
        self._speed = StanceForwardSpeed(self.robot.params.rim_radius_m, self._spring_in_hip, self._centre_from_spring,
                                         (self._imu_x, self._imu_z), self.config.control_period_s)
        self.last_forward_speed_estimate: float | None = None
        if self._speed_loop is not None:
            self._speed_loop.reset()
        self._pitch_integral = 0.0  # the stance pitch target's shift [rad]
        self._spring_est = 0.0
        self.ekf = self._ekf_factory()
        self.phase = PhaseDetector(self.config.phase, e.stance_time_s, e.flight_time_s, FLIGHT, t0_s - 0.5 * e.flight_time_s)
        self._rates = RateEstimator(3, self.config.rate_smoothing)
        self._rates_prev: np.ndarray | None = None
        self._angles = np.array([e.leg_stance.position(0.0), e.leg_stance.position(0.0), e.settings.tail_start_rad])
        self._stance_t0: float | None = None
        self._flight_t0: float | None = None
        self._leg_flight: LegFlightProfile | None = None
        self._tail_stance: TailStanceProfile | None = None
        self._tail_ref_rate = 0.0  # the tail reference's rate on the last tick [rad/s]
        self.touchdowns = 0
        self.liftoffs = 0
        self.qp_failures = 0
        self.last: TickRecord | None = None
        self.events: list[tuple[float, str]] = []
        self._estimate = None

    # ------------------------------------------------------------------ references
    def _references(self, t: float) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        e = self.entry
        if self.phase.phase == STANCE and self._stance_t0 is not None:
            tau = t - self._stance_t0
            q = e.leg_stance
            hip = (q.position(tau), q.velocity(tau) if tau < q.duration_s else 0.0,
                   q.acceleration(tau) if tau < q.duration_s else 0.0)
            tail = self._tail_stance.state(tau) if self._tail_stance else (e.settings.tail_start_rad, 0.0, 0.0)
        else:
            if self._leg_flight is None:  # before the first touchdown: hold the landing angle
                hip = (e.leg_stance.position(0.0), 0.0, 0.0)
                tail = (e.settings.tail_start_rad, 0.0, 0.0)
            else:
                tau = t - self._flight_t0
                hip = self._leg_flight.state(tau)
                q = self._flight_tail
                tail = (q.position(tau) + self._flight_tail_offset, q.velocity(tau) if tau < q.duration_s else 0.0,
                        q.acceleration(tau) if tau < q.duration_s else 0.0)
        if self.config.mode == "open-loop":
            tail = (e.settings.tail_start_rad, 0.0, 0.0)
        return hip, tail

    def _on_event(self, kind: str, t_event: float, t_now: float) -> None:
        e = self.entry
        self.events.append((t_event, kind))
        if kind == "touchdown":
            self.touchdowns += 1
            self._stance_t0 = t_event
            self.entry = e = self._next_entry  # the condition chosen at lift-off for this touchdown
            self._speed.start(t_event)
            self.phase.expected_stance_s, self.phase.expected_flight_s = e.stance_time_s, e.flight_time_s
            qt, qdt = self._angles[2], self._rates.rate[2]
            if self.config.mode == "closed-loop":
                qdt = self._tail_ref_rate  # the reference rate: the measured one rings at the impact
            if self.config.mode == "open-loop":
                qt, qdt = e.settings.tail_start_rad, 0.0
            target = e.settings.tail_start_rad
            if self.config.mode == "closed-loop":  # a far-off tail returns over several strides, gently
                lim = self.config.tail_return_limit_rad
                target = qt + min(max(target - qt, -lim), lim)
            self._tail_stance = TailStanceProfile(qt, qdt, target, e.stance_time_s,
                                                  e.settings.tail_stance_slow_fraction)
        else:
            self.liftoffs += 1
            self._flight_t0 = t_event
            self.last_forward_speed_estimate = self._com_forward_speed()
            if self.config.mode == "closed-loop" and self._estimate is not None and self._estimate.ok:
                lim = self.config.stance_pitch_integral_limit_rad
                self._pitch_integral = min(max(self._pitch_integral + self.config.stance_pitch_integral_gain
                                               * self._pitch_error(), -lim), lim)
            qh = float(np.mean(self._angles[:2]))
            qdh = float(np.mean(self._rates.rate[:2]))
            if self.config.mode == "closed-loop" and self._estimate is not None:
                qh += self._pitch_error()  # plan in the world frame (see _hip_reference)
            self._flight_tail = e.tail_flight  # the tail law of the stride that just lifted off
            self._flight_tail_offset = 0.0
            if self.config.mode == "closed-loop":  # its shape, from where the tail is (the QP corrects on top)
                self._flight_tail_offset = float(self._angles[2]) - e.tail_flight.position(0.0)
            nxt = self._choose_next_entry(t_now)
            remaining = e.flight_time_s - (t_now - t_event)
            if self.config.mode == "closed-loop":
                remaining = self._predicted_flight_time(remaining)
            try:
                self._leg_flight = LegFlightProfile(qh, qdh, nxt.leg_stance.position(0.0),
                                                    self.config.touchdown_leg_rate_scale * nxt.leg_stance.velocity(0.0),
                                                    remaining, e.settings.flight_profile)
            except (ParameterError, ControlError):
                self._leg_flight = e.leg_flight()

    def _choose_next_entry(self, stance_end_s: float | None = None) -> GaitEntry:
        """The database entry for the coming touchdown: the commanded one, or (gait stabiliser) the one for the
        predicted touchdown angle at the landing angle that brings the next touchdown angle back."""
        self._next_entry = self.nominal_entry
        st, est = self.stabilizer, self._estimate
        if st is None or est is None:
            return self._next_entry
        vx = self.last_forward_speed_estimate if st.config.forward_speed == "kinematic" else None
        pred = st.predicted_touchdown(est.height_m, est.vertical_velocity_m_per_s, self._imu_touchdown_height_m,
                                      self.robot.params.gravity_m_per_s2, vx)
        if pred is None:
            return self._next_entry
        speed, alpha = pred
        # the speed loop's change comes on top of the angle law's limited one: it needs that authority
        beta = st.landing_angle(alpha) + self._speed_loop.update(self.last_forward_speed_estimate)
        if not st.config.lookup_at_estimated_speed:
            speed = st.speed_m_per_s
        try:
            self._next_entry = self.database.lookup(speed, alpha, beta, "interpolate", clamp=True)
        except DatabaseError:
            self.events.append((est.t_s, "gait: predicted condition not playable, commanded one kept"))
        self.landing_angles.append(self._next_entry.beta_rad)
        return self._next_entry

    def _com_forward_speed(self) -> float | None:
        """Horizontal COM velocity now [m/s], or None: the IMU's (:mod:`kangaroo_pin.control.forward_speed`)
        plus the COM's velocity relative to the IMU from the joint and pitch rates (the legs and the tail swing
        against the body: up to ~0.1 m/s at lift-off)."""
        v_imu = self._speed.estimate()
        if v_imu is None or self._estimate is None:
            return None
        q, v = self.estimated_configuration(self._estimate)
        v[0] = v[1] = 0.0  # the root's translation moves the IMU and the COM alike
        m, d = self._model, self._data
        pin.centerOfMass(m, d, q, v)
        v_com = float(d.vcom[0][0])
        pin.updateFramePlacements(m, d)
        v_rel_imu = float(pin.getFrameVelocity(m, d, self._fid_imu, pin.LOCAL_WORLD_ALIGNED).linear[0])
        return v_imu + v_com - v_rel_imu

    def _predicted_flight_time(self, nominal_s: float) -> float:
        """Time until the IMU descends to its touchdown height, from the estimated height and vertical velocity
        (ballistic), clamped to [0.5, 1.5] x nominal; the nominal if the estimate is unusable [s]."""
        est = self._estimate
        if est is None or not (math.isfinite(est.height_m) and math.isfinite(est.vertical_velocity_m_per_s)):
            return nominal_s
        g = self.robot.params.gravity_m_per_s2
        disc = est.vertical_velocity_m_per_s ** 2 + 2.0 * g * (est.height_m - self._imu_touchdown_height_m)
        if disc < 0:
            return nominal_s
        t = (est.vertical_velocity_m_per_s + math.sqrt(disc)) / g
        return min(max(t, 0.5 * nominal_s), 1.5 * nominal_s)

    def _pitch_error(self) -> float:
        est = self._estimate
        return float(est.pitch_rad - self.config.pitch_target_rad) if est is not None and est.ok else 0.0

    # ------------------------------------------------------------------ the tick
    def step(self, sample: SensorSample) -> MotorCommand:
        c = self.config
        t = sample.t_s
        if sample.encoders is not None:
            enc = sample.encoders
            self._angles = np.array([enc.hip_left_rad, enc.hip_right_rad, enc.tail_rad])
            self._rates.update(enc.t_s, self._angles)
        rates = self._rates.rate
        emf = rates
        if c.extrapolate_back_emf:
            emf = 2.0 * rates - self._rates_prev if self._rates_prev is not None else rates
            self._rates_prev = rates.copy()
        est = self.ekf.update(sample)
        self._estimate = est
        force = None
        if sample.imu is not None:
            f = sample.imu.accel_m_per_s2
            if c.phase_signal == "vertical" and est.ok:
                # the world-vertical specific force: the ground's push is mostly vertical, while a fast leg swing
                # in flight shakes the body mostly horizontally (up to ~0.7 g: enough to fake a touchdown on the norm)
                p = float(est.pitch_rad)
                force = -math.sin(p) * float(f[0]) + math.cos(p) * float(f[2])
            else:
                force = float(np.linalg.norm(f))
        ev = self.phase.update(t, force)
        if ev is not None:
            self._on_event(ev.kind, ev.t_s, t)
        (hq, hqd, hqdd), (tq, tqd, tqdd) = self._references(t)
        closed = c.mode == "closed-loop"
        stance = self.phase.phase == STANCE
        self._spring_est = 0.0
        hip_mean = 0.5 * (float(self._angles[0]) + float(self._angles[1]))
        if stance and math.isfinite(est.height_m):  # once per tick: the QP's model and the speed estimate use it
            self._spring_est = self.stance_spring_angle(float(est.pitch_rad), hip_mean, float(est.height_m))
        if stance and sample.imu is not None:
            f = sample.imu.accel_m_per_s2
            self._speed.add(t, float(est.pitch_rad), hip_mean, self._spring_est, True, float(f[0]), float(f[2]),
                            float(est.accel_bias_z_m_per_s2))
        if closed:
            # the leg's reference is held in the world frame: in flight it aims at the landing angle whatever the
            # body does; in stance the servo error (world leg angle vs the R-SLIP's) no longer depends on the body
            # pitch, so the servo drives the COM along the template while the QP's hip torque turns the body
            hq -= (c.stance_world_weight if stance else 1.0) * self._pitch_error()
        # nominal torques: the servos (PD + inertia feedforward), within the drives' limits
        stiff = (not closed or not stance or (self._stance_t0 is not None and
                 t - self._stance_t0 < c.stance_stiff_fraction * self.entry.stance_time_s))
        g = c.hip_gains if stiff else c.hip_stance_gains
        gt = c.tail_gains
        # plain floats from here on (the same IEEE arithmetic as on the arrays, without the per-element overhead)
        a_l, a_r, a_t = self._angles.tolist()
        r_l, r_r, r_t = rates.tolist()
        ff_h = self._hip_inertia * hqdd
        b_l, b_r = torque_limits(c.hip_motor, r_l), torque_limits(c.hip_motor, r_r)
        b_t = torque_limits(c.tail_motor, r_t)
        t_l = g.kp_nm_per_rad * (hq - a_l) + g.kd_nms_per_rad * (hqd - r_l) + ff_h
        t_r = g.kp_nm_per_rad * (hq - a_r) + g.kd_nms_per_rad * (hqd - r_r) + ff_h
        t_t = gt.kp_nm_per_rad * (tq - a_t) + gt.kd_nms_per_rad * (tqd - r_t) + self._tail_inertia * tqdd
        t_l, t_r, t_t = min(max(t_l, b_l[0]), b_l[1]), min(max(t_r, b_r[0]), b_r[1]), min(max(t_t, b_t[0]), b_t[1])
        qp_res = None
        self._tail_ref_rate = float(tqd)
        if closed:
            qp_res = self._solve_qp(est, (t_l, t_r, t_t), (b_l, b_r, b_t), stance,
                                    hip_correction=not (stance and stiff))
            if qp_res.solved:
                x_t, x_h = qp_res.x.tolist()
                t_l, t_r, t_t = t_l + x_h, t_r + x_h, t_t + x_t
            else:
                self.qp_failures += 1  # fallback: the servos' nominal torques, no correction
        e_l, e_r, e_t = emf.tolist()  # the rates the back-EMF is computed for (see extrapolate_back_emf)
        v_l = voltage_for_torque(c.hip_motor, t_l, e_l)
        v_r = voltage_for_torque(c.hip_motor, t_r, e_r)
        v_t = voltage_for_torque(c.tail_motor, t_t, e_t)
        self.last = TickRecord(t, self.phase.phase, hq, tq, (t_l + t_r) / 2.0, t_t, np.array((v_l, v_r, v_t)),
                               float(est.pitch_rad), float(est.pitch_rate_rad_per_s), qp_res)
        return MotorCommand(v_l, v_r, v_t)

    # ------------------------------------------------------------------ the QP's model of the robot
    def stance_spring_angle(self, pitch: float, hip: float, imu_height: float) -> float:
        """Spring deflection that puts the rolling rim on flat ground (its centre r above it) [rad].

        The rim centre C is r from the spring joint P_s (P_s lies on the rim): with a = pitch + hip and the
        rotation about +y acting on (x, z), z_C = z_hip + z(R(a) P_s) + z(R(a + s) (C - P_s)) = r, one equation
        in s with a closed-form solution; the root nearest rest is taken. 0 if the estimate does not fit.
        """
        p = self.robot.params
        r = p.rim_radius_m
        sx, sz = self._spring_in_hip
        dx, dz = self._centre_from_spring
        c, sn = math.cos(pitch), math.sin(pitch)
        z_hip = imu_height - (-self._imu_x * sn + self._imu_z * c)
        a = pitch + hip
        z_ps = -sx * math.sin(a) + sz * math.cos(a)
        # z(R(a+s) d) = -dx sin(a+s) + dz cos(a+s) = rho cos(a + s + delta)
        rho = math.hypot(dx, dz)
        delta = math.atan2(dx, dz)
        arg = (r - z_hip - z_ps) / rho
        if not -1.0 <= arg <= 1.0:
            return 0.0
        base = math.acos(arg)
        roots = [base - a - delta, -base - a - delta]
        roots = [math.remainder(x, 2 * math.pi) for x in roots]
        return min(roots, key=abs)

    def estimated_configuration(self, est) -> tuple[np.ndarray, np.ndarray]:
        """(q, v) of the controller's model from the estimate and the encoders.

        Springs: at rest in flight; in stance the deflection that puts the rim on the ground
        (:meth:`stance_spring_angle`), since no encoder measures them."""
        ix = self._q_indices
        q = ix["q0"].copy()
        q[1] = float(est.height_m) if math.isfinite(est.height_m) else 0.2
        q[self._ip] = float(est.pitch_rad)
        q[ix["hl"]], q[ix["hr"]], q[ix["t"]] = self._angles
        if self.phase.phase == STANCE:
            for i in ix["s"]:
                q[i] = self._spring_est
        v = np.zeros(self.robot.nv)
        v[0] = self.entry.mean_forward_speed_m_per_s
        v[1] = est.vertical_velocity_m_per_s if math.isfinite(est.vertical_velocity_m_per_s) else 0.0
        v[self._ip] = est.pitch_rate_rad_per_s
        v[self._ih[0]], v[self._ih[1]], v[self._it] = self._rates.rate
        return q, v

    def stance_contact_model(self, q: np.ndarray, v: np.ndarray, solve_velocity: bool = False
                             ) -> tuple[np.ndarray, np.ndarray]:
        """The rolling contact of both arcs on flat ground for the stance model: (J, J-dot v) of its rows.

        Rows per arc: the rim centre's horizontal velocity minus r times the arc's angular rate (rolling, no
        slip), and its vertical velocity (the centre stays r above the ground), in world axes. With
        ``solve_velocity``, ``v``'s forward velocity and spring rates (not measured) are first replaced, in place,
        by the values that satisfy the rows given its other entries (least squares; both springs alike).
        """
        m, d = self._model, self._data
        pin.computeJointJacobians(m, d, q)
        pin.updateFramePlacements(m, d)
        r = self.robot.params.rim_radius_m
        rows = []
        for fid in self._fid_centres:
            Jf = pin.getFrameJacobian(m, d, fid, pin.LOCAL_WORLD_ALIGNED)
            rows.append(Jf[0] - r * Jf[4])  # x velocity of the rim's lowest point: v_c + w x (0, 0, -r)
            rows.append(Jf[2])
        J = np.array(rows)
        if solve_velocity:
            v[0] = 0.0
            for i in self._is:
                v[i] = 0.0
            Ju = np.stack([J[:, 0], J[:, self._is[0]] + J[:, self._is[1]]], axis=1)
            (vx, ds), *_ = np.linalg.lstsq(Ju, -(J @ v), rcond=None)
            v[0] = vx
            for i in self._is:
                v[i] = ds
        pin.forwardKinematics(m, d, q, v, np.zeros(m.nv))
        drift = []
        for fid in self._fid_centres:
            acc = pin.getFrameClassicalAcceleration(m, d, fid, pin.LOCAL_WORLD_ALIGNED)
            drift.append(acc.linear[0] - r * acc.angular[1])
            drift.append(acc.linear[2])
        return J, np.array(drift)

    def _solve_qp(self, est, tau_nominal: np.ndarray, bounds: list[tuple[float, float]], stance: bool,
                  hip_correction: bool = True) -> QpResult:
        c = self.config
        q, v = self.estimated_configuration(est)
        m, d = self._model, self._data
        J = drift = None
        if stance:
            J, drift = self.stance_contact_model(q, v, solve_velocity=True)
        tau_full = np.zeros(m.nv)
        tau_full[self._ih[0]], tau_full[self._ih[1]], tau_full[self._it] = tau_nominal
        if stance:  # the leg springs' torques (the URDF has no spring element; Pinocchio's b does not carry them)
            for i in self._is:
                tau_full[i] = -self.robot.params.spring_stiffness_nm_per_rad * self._spring_est
        model = pitch_model(m, d, q, v, tau_full, ip=self._ip, it=self._it, ih=self._ih, contact_jacobian=J,
                            contact_drift=drift)
        # in flight the legs track their profile; in the stiff part of the stance the servo puts energy in
        lim = c.qp.hip_correction_limit_nm if (stance and hip_correction) else 0.0
        hip_lo = max(bounds[0][0] - tau_nominal[0], bounds[1][0] - tau_nominal[1], -lim)
        hip_hi = min(bounds[0][1] - tau_nominal[0], bounds[1][1] - tau_nominal[1], lim)
        if hip_lo > hip_hi:  # a hip already at its drive limit: no correction there
            hip_lo = hip_hi = 0.0
        # one actuator per phase: in stance the hips correct the pitch (the tail follows its return profile), in
        # flight the tail does (the legs follow their flight profile)
        tail_b = (0.0, 0.0) if stance else (bounds[2][0] - tau_nominal[2], bounds[2][1] - tau_nominal[2])
        return self.qp.solve(model, pitch_rad=float(est.pitch_rad), pitch_rate_rad_per_s=float(est.pitch_rate_rad_per_s),
                             target_rad=c.pitch_target_rad - (self._pitch_integral if stance else 0.0), tail_rad=float(self._angles[2]),
                             tail_rate_rad_per_s=float(self._rates.rate[2]), tail_limits_rad=self._tail_limits,
                             tail_torque_bounds_nm=tail_b, hip_torque_bounds_nm=(hip_lo, hip_hi),
                             control_period_s=c.control_period_s, stance=stance)
