"""The 500 Hz controller: sensor samples in, motor voltages out, as on the robot's sbRIO.

:class:`Controller` orchestrates one tick (:meth:`Controller.step`) from small pieces:

* the pitch EKF (:mod:`kangaroo_pin.estimation`), run in every mode so that every run logs the estimate;
* phase detection (:mod:`kangaroo_pin.control.phase`);
* the references from the gait database entry of the coming touchdown (:mod:`kangaroo_pin.control.trajectories`);
* the joint servos and the drive model (:mod:`kangaroo_pin.control.servo`);
* the mode's policy (:mod:`kangaroo_pin.control.modes`): what ``open-loop``, ``tail-feedforward`` and
  ``closed-loop`` decide differently, the closed loop's pitch QP (:mod:`kangaroo_pin.control.pitch_qp`) on the
  belief model (:mod:`kangaroo_pin.control.belief`) included;
* at each lift-off: the forward-speed estimate (:mod:`kangaroo_pin.control.forward_speed`) and the gait law's
  choice of the coming touchdown (:mod:`kangaroo_pin.control.gait`).

Fallback when the QP is not solved: the tail tracks its database (feed-forward) trajectory and the hips get no
correction on that tick; the event is counted (``qp_failures``) and reported in the tick's record.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from kangaroo_pin.control.belief import BeliefModel
from kangaroo_pin.control.config import MODES, ControllerConfig, Mode, ServoConfig, StanceConfig
from kangaroo_pin.control.database import GaitDatabase, GaitEntry, load_default_database
from kangaroo_pin.control.flight_velocity import FlightVelocityIntegrator
from kangaroo_pin.control.forward_speed import StanceForwardSpeed
from kangaroo_pin.control.gait import ForwardSpeedLoop, GaitStabilizer, time_to_touchdown_s, touchdown_vertical_speed
from kangaroo_pin.control.lateral import LateralLayer
from kangaroo_pin.control.modes import Bounds, ModePolicy, Reference, TickContext, make_mode
from kangaroo_pin.control.phase import FLIGHT, STANCE, PhaseDetector, PhaseEvent
from kangaroo_pin.control.pitch_qp import PitchQp, QpResult
from kangaroo_pin.control.push_replan import (
    FlightPlan,
    SwingShift,
    limited_shift_rad,
    replanned_touchdown,
    speed_sensitivity,
)
from kangaroo_pin.control.safe_stop import STOP_IDLE, STOP_REQUESTED, STOP_SLOWING, SafeStop
from kangaroo_pin.control.servo import RateEstimator, torque_limits, voltage_for_torque
from kangaroo_pin.control.trajectories import LegFlightProfile, QuinticSwing, TailStanceProfile
from kangaroo_pin.errors import ControlError, DatabaseError, ParameterError
from kangaroo_pin.estimation import PitchEkf, PitchEstimate
from kangaroo_pin.estimation.ekf import FLAG_IMU_MISSING, FLAG_SAMPLE_REJECTED
from kangaroo_pin.estimation.health import HEALTH_LOST, HEALTH_OK
from kangaroo_pin.estimation.kernels import frozen_record
from kangaroo_pin.model import KangarooModel, load_robot
from kangaroo_pin.robot.conventions import hip_angle_for_landing_angle
from kangaroo_pin.robot.samples import MotorCommand, SensorSample

__all__ = [
    "MODES",
    "Controller",
    "ControllerConfig",
    "ControllerEvent",
    "Mode",
    "ServoConfig",
    "StanceConfig",
    "TickRecord",
]


class ControllerEvent(NamedTuple):
    """One entry of :attr:`Controller.events`.

    Attributes:
        t_s: when it happened, on the controller's clock [s] (a phase event: its estimated time).
        kind: ``"touchdown"`` or ``"liftoff"`` (the phase detector's; ``" (safe stop)"`` appended while the safe stop
            sits the robot down), or ``"message"``: something the controller did or refused, in ``text``.
        text: a message's "topic: what" (e.g. "safe stop: slowing to 1.5 m/s", "replan: ..."); "" for a phase event.
    """

    t_s: float
    kind: str
    text: str = ""


@dataclass(frozen=True)
class TickRecord:
    """What the controller did on one tick (for the run log): references [rad], mean hip and tail torques
    [N m], the three voltages [V], the pitch estimate [rad, rad/s] and the QP's result (None: no QP)."""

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


@dataclass(frozen=True)
class _StrideSnapshot:
    """The per-stride loops' state just before a lift-off's updates (restored if the lift-off was false): the
    mode's (:meth:`ModePolicy.stride_state`), the forward-speed loop's integral [rad], how many landing angles
    were chosen, and the entry chosen for the coming touchdown before."""

    mode_state: float
    speed_integral_rad: float
    n_landing_angles: int
    next_entry: GaitEntry


BRAKING_ALPHA_STEPS = 8
"""Steps from a braking touchdown's predicted velocity angle to the commanded one, tried in turn where the database
cannot play the braking landing angle (:meth:`Controller._braking_entry`)."""


class Controller:
    """Builds everything from its config in one call; raises before any run if the condition is not playable.

    Args:
        config: the controller's settings and commanded touchdown condition.
        robot: the controller's own robot model (its belief; default: the shipped URDF, sagittal root).
        database: the gait database (default: the shipped one).
    Raises:
        ControlError: the commanded condition is outside the database or not playable there.

    Public state (read by runners; change it only through :meth:`reset` and :meth:`step`):
        config, robot, database; belief (:class:`BeliefModel`), mode (the policy), qp (:class:`PitchQp`),
        stabilizer (the gait law, or None), ekf, phase (the :class:`PhaseDetector`);
        entry (the GaitEntry being played), nominal_entry (the commanded one), last (the last tick's
        :class:`TickRecord`), estimate (the last PitchEstimate), events (:class:`ControllerEvent`: the detected
        touchdowns and lift-offs, and the controller's messages), touchdowns, liftoffs (real ones: a cancelled one
        is taken back), cancelled_liftoffs (lift-offs found false: the legs loaded again inside the minimum flight
        time), qp_failures, qp_solves, landing_angles (the gait law's choices [rad], a re-plan in flight replacing its
        flight's), last_forward_speed_estimate (at the last lift-off [m/s], or None), replans (landings re-planned
        in flight after a push, :mod:`.push_replan`).
    """

    def __init__(
        self,
        config: ControllerConfig | None = None,
        robot: KangarooModel | None = None,
        database: GaitDatabase | None = None,
    ) -> None:
        self.config = c = config or ControllerConfig()
        self.robot = robot or load_robot()
        self.database = database or load_default_database()
        try:
            self.entry: GaitEntry = self.database.lookup(c.speed_m_per_s, c.alpha_rad, c.beta_rad, c.lookup)
        except DatabaseError as exc:
            raise ControlError(f"the commanded condition cannot be played: {exc}") from exc
        self.nominal_entry = self.entry
        self.landing_trim_rad = 0.0  # the operator's landing-angle trim (set_landing_trim) [rad]
        self.speed_setpoint_m_per_s = c.speed_m_per_s  # the commanded touchdown speed (set_speed_setpoint) [m/s]
        self.belief = BeliefModel(self.robot, c.hip_motor, c.tail_motor)
        self.qp = PitchQp(c.qp)
        self.mode: ModePolicy = make_mode(c, self.belief, self.qp)
        self.stabilizer: GaitStabilizer | None = None
        self._speed_loop: ForwardSpeedLoop | None = None
        if self.mode.uses_gait_law and c.gait.enabled:
            self.stabilizer = GaitStabilizer.from_rslip(
                c.speed_m_per_s, c.alpha_rad, c.beta_rad, self.database.rslip_params, c.gait
            )
            self._speed_loop = ForwardSpeedLoop(self.stabilizer)
        self._imu_touchdown_height_m = self.belief.imu_touchdown_height_m(self.entry.beta_rad)
        # the in-flight re-plan after a push (control/push_replan.py); None: off
        self._flight_dv = (
            FlightVelocityIntegrator(
                c.control_period_s, c.ekf.sensors.imu.accel_range_m_per_s2, c.replan.impulse_level_m_per_s2
            )
            if c.replan.enabled and self.stabilizer is not None
            else None
        )
        self._replan_sigma = 0.0  # the template map's d alpha_next / dV [rad per m/s], for the re-plan only
        if self._flight_dv is not None and self.stabilizer is not None:
            self._replan_sigma = speed_sensitivity(self.stabilizer, self.database.rslip_params)
        self._tick = TickContext()
        self.safe_stop = SafeStop(c.safe_stop)
        # the 3-D robot's roll damping and turning (control/lateral.py); None: the sagittal controller, bit for bit
        self.lateral = LateralLayer(c.lateral, c.control_period_s) if c.lateral.enabled else None
        self.reset()

    # ------------------------------------------------------------------ lifecycle
    def reset(self, t0_s: float = 0.0) -> None:
        """Start over at time ``t0_s`` [s]: phase flight (half a flight in), leg held at the landing angle, tail at
        its flight-start angle, a fresh EKF, the per-stride loops and counters cleared."""
        self.entry = e = self.nominal_entry
        self._next_entry = e
        self._flight_tail = e.tail_flight
        self._flight_tail_offset = 0.0
        self.landing_angles: list[float] = []
        b = self.belief
        self._speed = StanceForwardSpeed(
            b.rim_radius_m, b.spring_in_hip_m, b.centre_from_spring_m, b.imu_in_body_m, self.config.control_period_s
        )
        self.last_forward_speed_estimate: float | None = None
        if self._speed_loop is not None:
            self._speed_loop.reset()
        self.mode.reset()
        self._spring_est = 0.0
        self.ekf = PitchEkf(self.config.ekf, self.robot)
        self.phase = PhaseDetector(
            self.config.phase, e.stance_time_s, e.flight_time_s, FLIGHT, t0_s - 0.5 * e.flight_time_s
        )
        self._rates = RateEstimator(3)
        self._rates_prev: tuple[float, ...] | None = None
        self._angles = np.array([e.leg_stance.position(0.0), e.leg_stance.position(0.0), e.settings.tail_start_rad])
        self._angle_values: tuple[float, ...] = tuple(self._angles.tolist())  # the same angles as floats [rad]
        self._landing_entry: GaitEntry | None = None  # the entry whose landing hip angle is _landing_hip_rad
        self._landing_hip_rad = 0.0
        self._stance_t0: float | None = None
        self._flight_t0: float | None = None
        self._leg_flight: LegFlightProfile | QuinticSwing | SwingShift | None = None
        self._flight_plan: FlightPlan | None = None  # what the coming landing was chosen for (the re-plan's)
        self.replans = 0
        self._leg_flight_t0 = 0.0  # the leg profile's start [s]: the lift-off, or a re-plan in flight (safe stop)
        self._tail_stance: TailStanceProfile | None = None
        self._tail_ref_rate = 0.0  # the tail reference's rate on the last tick [rad/s]
        self.touchdowns = 0
        self.liftoffs = 0
        self.cancelled_liftoffs = 0
        self._liftoff_snapshot: _StrideSnapshot | None = None
        self.qp_failures = 0
        self.last: TickRecord | None = None
        self.events: list[ControllerEvent] = []
        self._estimate: PitchEstimate | None = None
        self._authority = 1.0  # of the corrections, from the estimate's health (HealthPolicyConfig)
        self.safe_stop.reset()
        if self.lateral is not None:
            self.lateral.reset()

    @property
    def estimate(self) -> PitchEstimate | None:
        """The EKF's estimate of the last tick (None before the first)."""
        return self._estimate

    @property
    def qp_solves(self) -> int:
        """How many times the pitch QP was asked (solved or not)."""
        return self.qp.solves

    # ------------------------------------------------------------------ the tick
    def step(self, sample: SensorSample) -> MotorCommand:
        """One control tick: a sensor sample in, the motor voltages out.

        In order: (1) the encoders give the joint angles and their rates (difference over the tick; the
        back-EMF is taken at the rate expected over the coming tick, extrapolated one tick); (2) the EKF updates
        on the sample; (3) the phase detector thresholds the world-vertical specific force (its magnitude on a
        tick without a usable estimate) and a detected touchdown or lift-off re-plans (:meth:`_on_event`);
        (4) the references of the phase; (5) in stance the belief's spring deflection and the forward-speed
        samples; (6) the mode's leg-reference shift, the servos' torques within the drives' limits, and the
        mode's correction (the closed loop's pitch QP); (7) voltages through the drive model.

        Reads ``sample.encoders`` (kept from the last tick when None) and ``sample.imu`` (phase and speed skip a
        tick without it); writes :attr:`last`; returns the voltages for (hip left, hip right, tail).
        """
        est = self.ekf.update(sample)
        if FLAG_SAMPLE_REJECTED in est.flags and self.last is not None:
            # a refused sample (a duplicate, a stamp that is not a number): nothing new is known; hold the command
            self._estimate = est
            return MotorCommand(*self.last.volts.tolist())
        # the controller runs on the estimator's clock (stamps arbitrated: a glitched stamp never jumps the phase
        # timing or the references); the encoders' stamps are shifted as their sample's
        t = est.t_s
        emf = self._read_encoders(sample, t - sample.t_s)
        self._estimate = est
        self._authority = self.health_authority(est)
        above = est.height_m - self._imu_touchdown_height_m if est.ok and math.isfinite(est.height_m) else None
        ev = self.phase.update(t, self._phase_signal(sample, est), above)
        if ev is not None:
            self._on_event(ev, t)
        stop = self.safe_stop
        lost = est.health.level == HEALTH_LOST
        stop.watch_health(t, lost, FLAG_IMU_MISSING in est.flags)
        stop.track_pitch(t, float(est.pitch_rad), float(est.pitch_rate_rad_per_s), not lost)
        if stop.stage == STOP_REQUESTED and self.phase.phase == FLIGHT:
            self._brake_this_flight(t)
        if stop.in_control:
            return self._stop_tick(t, sample, est, emf)
        if self._flight_dv is not None and self.phase.phase == FLIGHT:
            self._replan_in_flight(sample, est, t)
        (hq, hqd, hqdd), tail_ref = self._references(t)
        stance = self.phase.phase == STANCE
        self._stance_belief(sample, est, stance)
        if self.mode.world_frame_legs:
            # the leg's reference is held in the world frame: in flight it aims at the landing angle whatever the
            # body does; in stance the servo error (world leg angle vs the R-SLIP's) no longer depends on the body
            # pitch, so the servo drives the COM along the template while the QP's hip torque turns the body
            hq -= self._pitch_error()
        time_in_stance = t - self._stance_t0 if self._stance_t0 is not None else None
        stiff = self.mode.hips_stiff(stance, time_in_stance, self.entry.stance_time_s)
        hq_l = hq_r = hq
        if self.lateral is not None and not stance:  # the turn's phase difference: the legs' flight offsets
            off_l, off_r = self.lateral.flight_hip_offsets()
            hq_l, hq_r = hq + off_l, hq + off_r
        torques, bounds = self._servo_torques((hq, hqd, hqdd), tail_ref, stiff, (hq_l, hq_r))
        self._tail_ref_rate = float(tail_ref[1])
        ctx = self._tick
        ctx.joint_angles_rad, ctx.joint_rates_rad_per_s = self._angles, self._rates.rate
        ctx.spring_rad, ctx.forward_speed_m_per_s = self._spring_est, self.entry.mean_forward_speed_m_per_s
        ctx.authority = self._authority
        ctx.time_in_stance_s, ctx.expected_stance_s = time_in_stance, self.entry.stance_time_s
        ctx.expected_flight_s, ctx.landing_hip_rad = self.entry.flight_time_s, self._landing_hip()
        (t_l, t_r, t_t), qp_res = self.mode.correct(est, torques, bounds, stance, stiff, ctx)
        if qp_res is not None and not qp_res.solved:
            self.qp_failures += 1  # fallback: the servos' nominal torques, no correction
        if self.lateral is not None and sample.imu is not None:  # the 3-D robot's roll damping (control/lateral.py)
            gyro = sample.imu.gyro_rad_per_s
            self.lateral.observe(t, gyro, sample.imu.accel_m_per_s2, float(est.pitch_rad))
            if stance:
                t_l, t_r = self.lateral.stance_torques(t_l, t_r, float(gyro[0]), (bounds[0], bounds[1]))
        e_l, e_r, e_t = emf
        c = self.config
        v_l = voltage_for_torque(c.hip_motor, t_l, e_l)
        v_r = voltage_for_torque(c.hip_motor, t_r, e_r)
        v_t = voltage_for_torque(c.tail_motor, t_t, e_t)
        self.last = frozen_record(  # TickRecord(...) without its per-field __init__ (estimation.kernels)
            TickRecord,
            {
                "t_s": t,
                "phase": self.phase.phase,
                "hip_ref_rad": hq,
                "tail_ref_rad": tail_ref[0],
                "hip_torque_nm": (t_l + t_r) / 2.0,
                "tail_torque_nm": t_t,
                "volts": np.array((v_l, v_r, v_t)),
                "pitch_est_rad": float(est.pitch_rad),
                "pitch_rate_est_rad_per_s": float(est.pitch_rate_rad_per_s),
                "qp": qp_res,
            },
        )
        return frozen_record(MotorCommand, {"hip_left_v": v_l, "hip_right_v": v_r, "tail_v": v_t})

    @property
    def gyro_calibration_s(self) -> float:
        """How long the robot should stand still before the run for :meth:`calibrate_gyro` [s] (0: no
        calibration wanted: the sagittal controller, or the lateral layer's ``gyro_calibration_s`` at 0)."""
        return self.lateral.config.gyro_calibration_s if self.lateral is not None else 0.0

    def calibrate_gyro(self, gyro_readings_rad_per_s: np.ndarray) -> np.ndarray:
        """The gyro's readings (n, 3) [rad/s] taken with the robot held still, after :meth:`reset`: their mean is
        the bias the lateral layer takes off (its heading and roll rate). Returns the bias [rad/s]."""
        if self.lateral is None:
            raise ControlError("calibrate_gyro: the gyro calibration is for the lateral layer, which is off")
        return self.lateral.calibrate(gyro_readings_rad_per_s)

    def request_stop(self, reason: str = "requested") -> None:
        """Stop hopping: finish the stride, land and sit on the legs and the tail (:mod:`.safe_stop`); the run ends
        when the robot is at rest. The estimator's loss requests it by itself (``config.safe_stop.on_lost``)."""
        t = self._estimate.t_s if self._estimate is not None else 0.0
        self.safe_stop.request(t, reason)

    LANDING_TRIM_LIMIT_RAD = math.radians(5.0)
    """The largest landing-angle trim an operator may set (|trim|) [rad]."""

    def set_speed_setpoint(self, speed_m_per_s: float) -> None:
        """Command a new touchdown speed [m/s] (the commanded alpha and beta kept); it is played from the next
        lift-off through the database, and the gait law (if on) retargets to it. ControlError naming the reason if
        the database cannot play it (outside its range, or not playable there): the old set-point stays."""
        self._set_command(speed_m_per_s, self.landing_trim_rad)

    def set_landing_trim(self, trim_rad: float) -> None:
        """Offset the commanded landing angle by ``trim_rad`` [rad] (|trim| <= LANDING_TRIM_LIMIT_RAD), from the
        next lift-off; ControlError with the reason if beyond the limit or not playable."""
        if not (math.isfinite(trim_rad) and abs(trim_rad) <= self.LANDING_TRIM_LIMIT_RAD):
            raise ControlError(
                f"landing-angle trim {math.degrees(trim_rad):.2f} deg is beyond its limit of "
                f"+-{math.degrees(self.LANDING_TRIM_LIMIT_RAD):.1f} deg"
            )
        self._set_command(self.speed_setpoint_m_per_s, trim_rad)

    def setpoint_entry(self, speed_m_per_s: float, trim_rad: float | None = None) -> GaitEntry:
        """The database entry a speed set-point [m/s] plays at the commanded angles plus ``trim_rad`` [rad] (None:
        the present trim); ControlError with the database's reason if it cannot be played. Changes nothing."""
        c = self.config
        trim = self.landing_trim_rad if trim_rad is None else trim_rad
        try:
            return self.database.lookup(speed_m_per_s, c.alpha_rad, c.beta_rad + trim, c.lookup)
        except DatabaseError as exc:
            raise ControlError(f"the set-point cannot be played: {exc}") from exc

    def _set_command(self, speed_m_per_s: float, trim_rad: float) -> None:
        c = self.config
        beta_rad = c.beta_rad + trim_rad
        entry = self.setpoint_entry(speed_m_per_s, trim_rad)
        if self.stabilizer is not None:
            self.stabilizer = GaitStabilizer.from_rslip(
                speed_m_per_s, c.alpha_rad, beta_rad, self.database.rslip_params, c.gait
            )
            self._speed_loop = ForwardSpeedLoop(self.stabilizer)
            if self._flight_dv is not None:
                self._replan_sigma = speed_sensitivity(self.stabilizer, self.database.rslip_params)
        self.nominal_entry, self.speed_setpoint_m_per_s, self.landing_trim_rad = entry, speed_m_per_s, trim_rad

    def _stop_tick(
        self, t: float, sample: SensorSample, est: PitchEstimate, emf: tuple[float, float, float]
    ) -> MotorCommand:
        """A tick of the safe stop: the joints on their encoders to the stop's references (:mod:`.safe_stop`)."""
        hip_ref, hip_gains, tail_ref, tail_gains = self.safe_stop.references(t)
        angles, rates = list(self._angle_values), list(self._rates.rate_values)
        c = self.config
        torques = []
        body_rate = float(est.pitch_rate_rad_per_s) if math.isfinite(est.pitch_rate_rad_per_s) else 0.0
        damp = (0.0, 0.0, c.safe_stop.tail_pitch_rate_gain_nms_per_rad * body_rate)
        for i, (ref, g, motor) in enumerate(
            ((hip_ref, hip_gains, c.hip_motor), (hip_ref, hip_gains, c.hip_motor), (tail_ref, tail_gains, c.tail_motor))
        ):
            lo, hi = torque_limits(motor, rates[i])
            tau = g.kp_nm_per_rad * (ref - angles[i]) - g.kd_nms_per_rad * rates[i] + damp[i]
            torques.append(min(max(tau, lo), hi))
        e_l, e_r, e_t = emf
        volts = np.array(
            (
                voltage_for_torque(c.hip_motor, torques[0], e_l),
                voltage_for_torque(c.hip_motor, torques[1], e_r),
                voltage_for_torque(c.tail_motor, torques[2], e_t),
            )
        )
        self.safe_stop.watch_rest(t, angles, body_rate)  # the gyro's rate, bias-corrected
        self.last = TickRecord(
            t,
            self.phase.phase,
            hip_ref,
            tail_ref,
            0.5 * (torques[0] + torques[1]),
            torques[2],
            volts,
            float(est.pitch_rad),
            body_rate,
            None,
        )
        return MotorCommand(*volts.tolist())

    def _read_encoders(self, sample: SensorSample, clock_shift_s: float = 0.0) -> tuple[float, float, float]:
        """Update the joint angles and rates from the encoders (their stamp plus ``clock_shift_s`` [s], the
        estimator clock's correction of the sample's stamp); the rates the back-EMF is computed for: the encoder
        difference is the rate half a tick ago, extrapolated one tick, r_k + (r_k - r_(k-1)) [rad/s]. In plain
        floats (numpy's element-wise arithmetic on 3 entries is the same IEEE operations at ten times the cost);
        the arrays ``_angles`` and the rate estimator's ``rate`` are kept for the mode and the belief model."""
        enc = sample.encoders
        if enc is not None:
            angles = (float(enc.hip_left_rad), float(enc.hip_right_rad), float(enc.tail_rad))
            self._angle_values = angles
            self._angles = np.array(angles)
            self._rates.update_values(enc.t_s + clock_shift_s, angles)
        r_l, r_r, r_t = rates = self._rates.rate_values
        prev = self._rates_prev
        self._rates_prev = rates
        if prev is None:
            return r_l, r_r, r_t
        return 2.0 * r_l - prev[0], 2.0 * r_r - prev[1], 2.0 * r_t - prev[2]

    def _landing_hip(self) -> float:
        """The played entry's landing hip angle (its stance profile at 0) [rad], evaluated once per entry."""
        e = self.entry
        if e is not self._landing_entry:
            self._landing_entry, self._landing_hip_rad = e, e.leg_stance.position(0.0)
        return self._landing_hip_rad

    @staticmethod
    def _phase_signal(sample: SensorSample, est: PitchEstimate) -> float | None:
        """The specific force the phase detector thresholds [m/s^2]: its world-vertical part -sin(p) f_x +
        cos(p) f_z with the estimated pitch p (the ground's push is mostly vertical, while a fast leg swing in
        flight shakes the body mostly horizontally, up to ~0.7 g: enough to fake a touchdown on the norm); its
        magnitude on a tick without a usable estimate; None without an IMU reading the estimator used (a refused,
        frozen or impossible reading must not fake a touchdown)."""
        if sample.imu is None or FLAG_IMU_MISSING in est.flags:
            return None
        f = sample.imu.accel_m_per_s2
        if est.ok:
            p = float(est.pitch_rad)
            return -math.sin(p) * float(f[0]) + math.cos(p) * float(f[2])
        return float(np.linalg.norm(f))

    def _stance_belief(self, sample: SensorSample, est: PitchEstimate, stance: bool) -> None:
        """In stance: the spring deflection that puts the rim on the ground (0 otherwise), once per tick for the
        QP's model and the forward-speed estimate, and this tick's forward-speed sample."""
        self._spring_est = 0.0
        hip_mean = 0.5 * (self._angle_values[0] + self._angle_values[1])
        if stance and math.isfinite(est.height_m):
            self._spring_est = self.belief.stance_spring_angle(float(est.pitch_rad), hip_mean, float(est.height_m))
        if stance and sample.imu is not None and FLAG_IMU_MISSING not in est.flags:
            f = sample.imu.accel_m_per_s2
            self._speed.add(
                est.t_s,
                float(est.pitch_rad),
                hip_mean,
                self._spring_est,
                True,
                float(f[0]),
                float(f[2]),
                float(est.accel_bias_z_m_per_s2),
            )

    def _servo_torques(
        self, hip_ref: Reference, tail_ref: Reference, stiff: bool, hip_angles_rad: tuple[float, float]
    ) -> tuple[tuple[float, float, float], tuple[Bounds, Bounds, Bounds]]:
        """The servos' torques (PD + inertia feed-forward) for (hip left, hip right, tail) within the drives'
        limits at the present rates, and those limits [N m]; ``hip_angles_rad``: the (left, right) angle references
        (``hip_ref``'s angle on both, unless the lateral layer offsets them in flight)."""
        s = self.config.servo
        g = s.hip_gains if stiff else s.hip_stance_gains
        gt = s.tail_gains
        _, hqd, hqdd = hip_ref
        hq_l, hq_r = hip_angles_rad
        tq, tqd, tqdd = tail_ref
        # plain floats from here on (the same IEEE arithmetic as on the arrays, without the per-element overhead)
        a_l, a_r, a_t = self._angle_values
        r_l, r_r, r_t = self._rates.rate_values
        ff_h = self.belief.hip_inertia_kg_m2 * hqdd
        c = self.config
        b_l, b_r = torque_limits(c.hip_motor, r_l), torque_limits(c.hip_motor, r_r)
        b_t = torque_limits(c.tail_motor, r_t)
        t_l = g.kp_nm_per_rad * (hq_l - a_l) + g.kd_nms_per_rad * (hqd - r_l) + ff_h
        t_r = g.kp_nm_per_rad * (hq_r - a_r) + g.kd_nms_per_rad * (hqd - r_r) + ff_h
        t_t = gt.kp_nm_per_rad * (tq - a_t) + gt.kd_nms_per_rad * (tqd - r_t) + self.belief.tail_inertia_kg_m2 * tqdd
        t_l, t_r, t_t = min(max(t_l, b_l[0]), b_l[1]), min(max(t_r, b_r[0]), b_r[1]), min(max(t_t, b_t[0]), b_t[1])
        return (t_l, t_r, t_t), (b_l, b_r, b_t)

    # ------------------------------------------------------------------ references
    def _references(self, t: float) -> tuple[Reference, Reference]:
        """(hip, tail) references at time ``t`` [s] for the phase (the mode may override the tail's)."""
        e = self.entry
        if self.phase.phase == STANCE and self._stance_t0 is not None:
            tau = t - self._stance_t0
            q = e.leg_stance
            hip = (
                q.position(tau),
                q.velocity(tau) if tau < q.duration_s else 0.0,
                q.acceleration(tau) if tau < q.duration_s else 0.0,
            )
            tail = self._tail_stance.state(tau) if self._tail_stance else (e.settings.tail_start_rad, 0.0, 0.0)
        elif self._leg_flight is None or self._flight_t0 is None:  # before the first touchdown: hold the landing angle
            hip = (e.leg_stance.position(0.0), 0.0, 0.0)
            tail = (e.settings.tail_start_rad, 0.0, 0.0)
        else:
            tau = t - self._flight_t0
            hip = self._leg_flight.state(t - self._leg_flight_t0)
            q = self._flight_tail
            tail = (
                q.position(tau) + self._flight_tail_offset,
                q.velocity(tau) if tau < q.duration_s else 0.0,
                q.acceleration(tau) if tau < q.duration_s else 0.0,
            )
        return hip, self.mode.tail_reference(tail, e.settings.tail_start_rad)

    def _on_event(self, ev: PhaseEvent, t_now: float) -> None:
        """A detected touchdown or lift-off (estimated at ``ev.t_s``, confirmed at ``t_now`` [s])."""
        if self.safe_stop.in_control:  # sitting: the gait's phases no longer matter
            self.events.append(ControllerEvent(ev.t_s, f"{ev.kind} (safe stop)"))
            return
        if ev.cancels_liftoff:
            self._message("touchdown: lift-off cancelled", ev.t_s)
            self._cancel_liftoff()
            return
        self.events.append(ControllerEvent(ev.t_s, ev.kind))
        if ev.kind == "touchdown":
            self._on_touchdown(ev.t_s)
            self.safe_stop.on_touchdown(ev.t_s, float(np.mean(self._angles[:2])), float(self._angles[2]))
        else:
            self._on_liftoff(ev.t_s, t_now)

    def _cancel_liftoff(self) -> None:
        """The legs are on the ground again inside the minimum flight time: the last lift-off was false. The
        stance it ended resumes (its start, entry and references: past its end the leg reference holds the
        stance's last angle, the hips weak under the pitch QP) and the per-stride updates of that lift-off are
        undone, so the real lift-off runs them once. The flight's fast leg swing never starts against the ground."""
        self.cancelled_liftoffs += 1
        self.liftoffs -= 1
        snap = self._liftoff_snapshot
        if snap is not None:
            self.mode.restore_stride_state(snap.mode_state)
            if self._speed_loop is not None:
                self._speed_loop.integral_rad = snap.speed_integral_rad
            del self.landing_angles[snap.n_landing_angles :]
            self._next_entry = snap.next_entry
            self._liftoff_snapshot = None
        self._flight_t0 = None
        self._leg_flight = None
        self._flight_plan = None

    def _on_touchdown(self, t_event: float) -> None:
        """Play the condition chosen at lift-off; start the stance's forward-speed samples and tail return."""
        self.touchdowns += 1
        self._stance_t0 = t_event
        self._flight_plan = None
        self.entry = e = self._next_entry
        self._speed.start(t_event)
        self.phase.expected_stance_s, self.phase.expected_flight_s = e.stance_time_s, e.flight_time_s
        start = e.settings.tail_start_rad
        qt, qdt = self.mode.stance_tail_start(self._angles[2], self._rates.rate[2], self._tail_ref_rate, start)
        duration = self.mode.stance_tail_duration(e.stance_time_s, self.phase.measured_stance_s)
        self._tail_stance = TailStanceProfile(
            qt, qdt, self.mode.stance_tail_target(qt, start), duration, e.settings.tail_stance_slow_fraction
        )

    def _on_liftoff(self, t_event: float, t_now: float) -> None:
        """Estimate the forward speed, run the per-stride loops, choose the coming touchdown and plan the flight."""
        e = self.entry
        self.liftoffs += 1
        self._liftoff_snapshot = _StrideSnapshot(
            self.mode.stride_state(),
            self._speed_loop.integral_rad if self._speed_loop is not None else 0.0,
            len(self.landing_angles),
            self._next_entry,
        )
        self._flight_t0 = self._leg_flight_t0 = t_event
        self.last_forward_speed_estimate = self._com_forward_speed()
        self.mode.on_liftoff(self._estimate, self._pitch_error())
        if self.lateral is not None:
            speed = self.last_forward_speed_estimate
            self.lateral.on_liftoff(t_event, speed if speed is not None else self.entry.mean_forward_speed_m_per_s)
        qh = self.mode.liftoff_hip_angle(float(np.mean(self._angles[:2])), self._estimate, self._pitch_error())
        qdh = float(np.mean(self._rates.rate[:2]))
        self._flight_tail = e.tail_flight  # the tail law of the stride that just lifted off
        self._flight_tail_offset = self.mode.flight_tail_offset(self._angles[2], e.tail_flight.position(0.0))
        braking = self.safe_stop.on_liftoff(self._stop_forward_speed())
        if self.safe_stop.stage == STOP_SLOWING:
            self._slow_for_stop()
        nxt = self._choose_next_entry()
        if braking:
            nxt = self._braking_entry(nxt)
        remaining = e.flight_time_s - (t_now - t_event)
        remaining = self.mode.flight_time(remaining, self._predicted_flight_time(remaining))
        try:
            self._leg_flight = LegFlightProfile(
                qh,
                qdh,
                nxt.leg_stance.position(0.0),
                self.config.servo.touchdown_leg_rate_scale * nxt.leg_stance.velocity(0.0),
                remaining,
                e.settings.flight_profile,
            )
        except (ParameterError, ControlError):
            self._leg_flight = e.leg_flight()

    def _choose_next_entry(self) -> GaitEntry:
        """The database entry for the coming touchdown: the commanded one, or (gait law) the one for the predicted
        touchdown angle at the landing angle that brings the next touchdown angle back, plus the speed loop's
        change (it comes on top of the angle law's limited one: it needs that authority)."""
        self._next_entry = self.nominal_entry
        st, est = self.stabilizer, self._estimate
        if st is None or est is None or self._speed_loop is None:
            return self._next_entry
        if self._authority < 1.0 and not self.config.health.gait_law_when_degraded:
            return self._next_entry
        pred = st.predicted_touchdown(
            est.height_m, est.vertical_velocity_m_per_s, self._imu_touchdown_height_m, self.belief.gravity_m_per_s2
        )
        if pred is None:
            return self._next_entry
        speed, alpha = pred
        speed_term = self._speed_loop.update(self.last_forward_speed_estimate)
        beta = st.landing_angle(alpha) + speed_term
        try:
            self._next_entry = self.database.lookup(speed, alpha, beta, "interpolate", clamp=True)
        except DatabaseError:
            self._message("gait: predicted condition not playable, commanded one kept", est.t_s)
        self.landing_angles.append(self._next_entry.beta_rad)
        if self._flight_dv is not None:
            self._flight_dv.start()
            self._flight_plan = FlightPlan.from_condition(speed, alpha, speed_term)
        return self._next_entry

    def _replan_in_flight(self, sample: SensorSample, est: PitchEstimate, t: float) -> None:
        """A flight tick of the re-plan (:mod:`.push_replan`): integrate a push's readings; when their step exceeds
        the departure, re-choose the landing for the touchdown predicted now and shift the leg's swing to it."""
        plan, dv, swing = self._flight_plan, self._flight_dv, self._leg_flight
        if plan is None or dv is None or not isinstance(swing, LegFlightProfile | SwingShift):
            return
        if sample.imu is None or FLAG_IMU_MISSING in est.flags or not est.ok or self.safe_stop.stage != STOP_IDLE:
            return
        f = sample.imu.accel_m_per_s2
        dv.add(float(est.pitch_rad), float(f[0]), float(f[2]), float(est.accel_bias_z_m_per_s2))
        change, rc = dv.change, self.config.replan
        if change.magnitude_m_per_s < rc.departure_m_per_s or self.stabilizer is None:
            return
        g, h_td = self.belief.gravity_m_per_s2, self._imu_touchdown_height_m
        vz_td = touchdown_vertical_speed(est.height_m, est.vertical_velocity_m_per_s, h_td, g)
        left = time_to_touchdown_s(est.height_m, est.vertical_velocity_m_per_s, h_td, g)
        if vz_td is None or left is None or left < rc.min_flight_left_s:
            return
        dvx = change.dvx_m_per_s
        new = replanned_touchdown(self.stabilizer, self._replan_sigma, plan, dvx, vz_td)
        now = t - self._leg_flight_t0
        end = swing.end_s if isinstance(swing, SwingShift) else swing.flight_time_s
        duration = min(end, now + left) - now
        if duration < rc.min_flight_left_s:
            return
        old = self._next_entry
        try:
            entry = self.database.lookup(new.speed_m_per_s, new.alpha_rad, new.beta_rad, "interpolate", clamp=True)
        except DatabaseError:
            return
        want = entry.leg_stance.position(0.0) - old.leg_stance.position(0.0)
        shift = limited_shift_rad(want, duration, self.belief.hip_inertia_kg_m2, rc.max_swing_torque_nm)
        if shift != want and want != 0.0:  # the swing cannot reach it: the landing angle it does reach
            beta = old.beta_rad + (shift / want) * (entry.beta_rad - old.beta_rad)
            try:
                entry = self.database.lookup(new.speed_m_per_s, new.alpha_rad, beta, "interpolate", clamp=True)
            except DatabaseError:
                return
            shift = entry.leg_stance.position(0.0) - old.leg_stance.position(0.0)
        self._leg_flight = SwingShift(swing, shift, now, duration)
        self._next_entry, self._flight_plan = entry, new.plan
        if self.landing_angles:
            self.landing_angles[-1] = entry.beta_rad
        dv.start()
        self.replans += 1
        self._message(
            f"replan: dv_x {dvx:+.3f} m/s ({change.saturated_samples} saturated), alpha "
            f"{math.degrees(new.alpha_rad):.1f} deg, beta {math.degrees(old.beta_rad):.1f} -> "
            f"{math.degrees(entry.beta_rad):.1f} deg over {duration * 1e3:.0f} ms",
            t,
        )

    def _brake_this_flight(self, t: float) -> None:
        """A stop requested in flight: if enough of the flight is left for the leg to swing, re-plan its swing to
        the braking landing now (else the stop waits for the next lift-off)."""
        if self._leg_flight is None or self._flight_t0 is None:
            return
        if self.safe_stop.must_slow(self._stop_forward_speed()):
            return  # too fast to brake: the stop slows the gait from the next lift-off
        remaining = self.entry.flight_time_s - (t - self._flight_t0)
        if remaining < self.config.safe_stop.min_flight_left_s:
            return
        c = self.config.safe_stop
        swing_s = min(c.brake_swing_s, max(remaining - 0.5 * c.min_flight_left_s, 0.5 * c.min_flight_left_s))
        brake_hip = hip_angle_for_landing_angle(c.brake_beta_rad)
        profile = QuinticSwing(
            float(np.mean(self._angles[:2])), float(np.mean(self._rates.rate[:2])), brake_hip, swing_s
        )
        self._leg_flight, self._leg_flight_t0 = profile, t
        self.safe_stop.on_liftoff()  # the braking flight starts now

    def _stop_forward_speed(self) -> float | None:
        """The flight's forward speed a stop decides to slow on [m/s]: the COM's, estimated at the lift-off; None
        (brake at once) while the estimate's authority is not full (the gait cannot slow on a degraded estimate)."""
        return self.last_forward_speed_estimate if self._authority >= 1.0 else None

    def _slow_for_stop(self) -> None:
        """A stop that slows first: the gait's speed set-point down to ``safe_stop.slow_to_speed_m_per_s`` (if
        above it), played from this lift-off (the commanded landing angle and trim kept)."""
        target = self.config.safe_stop.slow_to_speed_m_per_s
        if self.speed_setpoint_m_per_s <= target:
            return
        try:
            self._set_command(target, self.landing_trim_rad)
        except ControlError as exc:  # the database cannot play it: the stop brakes at the next lift-off instead
            self.safe_stop.slowing_strides = self.config.safe_stop.max_slowing_strides
            self._message(f"safe stop: cannot slow: {exc}")
            return
        self._message(f"safe stop: slowing to {target:g} m/s")

    def _braking_entry(self, entry: GaitEntry) -> GaitEntry:
        """The safe stop's braking touchdown: ``entry``'s speed and velocity angle at the stop's landing angle.

        Where the database cannot play that (steep velocity angles at the lowest landing angles: a slowing gait's
        flights reach 60-70 deg), the velocity angle nearest ``entry``'s, stepping towards the commanded one, that
        it can play: only the entry's touchdown (hip angle and rate) is used, the stop drives the joints from there,
        and a gait landing in its place bounces the sitting robot into a flight (docs/control.md)."""
        c = self.config
        beta = c.safe_stop.brake_beta_rad
        for k in range(BRAKING_ALPHA_STEPS + 1):
            alpha = entry.alpha_rad + (k / BRAKING_ALPHA_STEPS) * (c.alpha_rad - entry.alpha_rad)
            try:
                self._next_entry = self.database.lookup(entry.speed_m_per_s, alpha, beta, "interpolate", clamp=True)
            except DatabaseError:
                continue
            if k:
                self._message(
                    f"safe stop: braking entry at alpha {math.degrees(alpha):.1f} deg "
                    f"({math.degrees(entry.alpha_rad):.1f} deg not playable)"
                )
            return self._next_entry
        self._message("safe stop: no braking entry")
        return self._next_entry

    def _message(self, text: str, t_s: float | None = None) -> None:
        """A controller message ("topic: what") in :attr:`events`, at ``t_s`` [s] (None: the estimate's time, 0
        before any)."""
        if t_s is None:
            t_s = self._estimate.t_s if self._estimate else 0.0
        self.events.append(ControllerEvent(t_s, "message", text))

    def _com_forward_speed(self) -> float | None:
        """Horizontal COM velocity now [m/s], or None: the IMU's (:mod:`kangaroo_pin.control.forward_speed`)
        plus the COM's velocity relative to the IMU (:meth:`BeliefModel.com_forward_speed`)."""
        v_imu = self._speed.estimate()
        est = self._estimate
        if v_imu is None or est is None:
            return None
        q, v = self.belief.estimated_configuration(
            est,
            self._angles,
            self._rates.rate,
            self.phase.phase == STANCE,
            self._spring_est,
            self.entry.mean_forward_speed_m_per_s,
        )
        return self.belief.com_forward_speed(v_imu, q, v)

    def _predicted_flight_time(self, nominal_s: float) -> float:
        """Time until the IMU descends to its touchdown height, from the estimated height and vertical velocity
        (ballistic), clamped to [0.5, 1.5] x nominal; the nominal if the estimate is unusable [s]."""
        est = self._estimate
        if est is None or not (math.isfinite(est.height_m) and math.isfinite(est.vertical_velocity_m_per_s)):
            return nominal_s
        g = self.belief.gravity_m_per_s2
        disc = est.vertical_velocity_m_per_s**2 + 2.0 * g * (est.height_m - self._imu_touchdown_height_m)
        if disc < 0:
            return nominal_s
        t = (est.vertical_velocity_m_per_s + math.sqrt(disc)) / g
        return min(max(t, 0.5 * nominal_s), 1.5 * nominal_s)

    def _pitch_error(self) -> float:
        """Estimated pitch minus its target [rad], times the authority the estimate's health leaves; 0 without a
        usable estimate."""
        est = self._estimate
        if est is None or not est.ok:
            return 0.0
        return self._authority * float(est.pitch_rad - self.config.pitch_target_rad)

    def health_authority(self, est: PitchEstimate) -> float:
        """How much of the corrections a tick with this estimate may use (:class:`HealthPolicyConfig`): 1 when ok
        (and while the filter converges at the start, the state the loop is tuned in), ``imu_missing_authority``
        without an IMU reading, ``degraded_authority`` otherwise when degraded."""
        h = self.config.health
        if FLAG_IMU_MISSING in est.flags:
            return h.imu_missing_authority
        if est.health.level == HEALTH_OK or est.health.reasons == ("initialising",):
            return 1.0
        return h.degraded_authority
