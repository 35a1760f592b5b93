"""The controller's configuration: nested frozen dataclasses, every field a plain typed value (float, int, bool,
str, Literal, tuple) or another such dataclass, so that a config file can set any of them by its dotted name.

Top level: the mode and the commanded touchdown condition (default: the paper's, 1.5 m/s, alpha 44 deg, beta
58 deg), then one group per concern:

* ``servo`` (:class:`ServoConfig`): the joint servos' gains and the flight profile's touchdown leg rate;
* ``stance`` (:class:`StanceConfig`): the closed loop's stance: stiff part, stride-level pitch integral, tail
  return;
* ``qp`` (:class:`~kangaroo_pin.control.pitch_qp.PitchQpConfig`): the pitch QP;
* ``observer`` (:class:`~kangaroo_pin.control.pitch_observer.PitchObserverConfig`): the disturbance observer on
  the QP's pitch model;
* ``gait`` (:class:`~kangaroo_pin.control.gait.GaitStabilizerConfig`): the landing-angle and forward-speed law;
* ``replan`` (:class:`~kangaroo_pin.control.push_replan.PushReplanConfig`): the landing re-planned in flight
  after a push;
* ``phase`` (:class:`~kangaroo_pin.control.phase.PhaseDetectorConfig`): stance / flight detection;
* ``ekf`` (:class:`~kangaroo_pin.estimation.PitchEkfConfig`): the pitch EKF;
* ``health`` (:class:`HealthPolicyConfig`): what a degraded estimate changes (the corrections' authority);
* ``safe_stop`` (:class:`~kangaroo_pin.control.safe_stop.SafeStopConfig`): the stop a lost estimate (or a request)
  starts: land, sit on the legs and the tail;
* ``lateral`` (:class:`~kangaroo_pin.control.lateral.LateralConfig`): the 3-D robot's roll damping and turning
  (off by default);
* ``hip_motor``, ``tail_motor`` (:class:`~kangaroo_pin.robot.drives.MotorParams`): the controller's own copy of
  the drives' datasheet figures (a mismatch with the plant's is possible and tested).

SI units inside (radians, seconds); the CLI converts degrees.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

from kangaroo_pin.control.gait import GaitStabilizerConfig
from kangaroo_pin.control.lateral import LateralConfig
from kangaroo_pin.control.phase import PhaseDetectorConfig
from kangaroo_pin.control.pitch_observer import PitchObserverConfig
from kangaroo_pin.control.pitch_qp import PitchQpConfig
from kangaroo_pin.control.push_replan import PushReplanConfig
from kangaroo_pin.control.safe_stop import SafeStopConfig
from kangaroo_pin.control.servo import ServoGains
from kangaroo_pin.errors import ParameterError, check_range
from kangaroo_pin.estimation import PitchEkfConfig
from kangaroo_pin.robot.conventions import PAPER_TOUCHDOWN
from kangaroo_pin.robot.drives import HIP_MOTOR, TAIL_MOTOR, MotorParams

Mode = Literal["open-loop", "tail-feedforward", "closed-loop"]
#: The modes, by the config's key: ``open-loop`` plays the leg and holds the tail at its nominal angle;
#: ``tail-feedforward`` plays the leg and the database's tail trajectories (the paper's robot); ``closed-loop``
#: adds estimation-based regulation (:mod:`kangaroo_pin.control.modes`).
MODES: tuple[str, ...] = ("open-loop", "tail-feedforward", "closed-loop")
Lookup = Literal["exact", "nearest", "interpolate"]
LOOKUPS: tuple[str, ...] = ("exact", "nearest", "interpolate")


@dataclass(frozen=True)
class ServoConfig:
    """The joint servos (PD + inertia feed-forward, :mod:`kangaroo_pin.control.servo`).

    Attributes:
        hip_gains: the hips in flight, in the stiff part of the stance and (open-loop modes) the whole stance.
        hip_stance_gains: closed loop, stance after the stiff part: the leg moves nearly passively, as the
            R-SLIP's free rod would, and the pitch QP's hip torque turns the body (a stiff position servo would
            absorb any torque correction).
        tail_gains: the tail.
        touchdown_leg_rate_scale: the flight profile ends with the leg swinging at this fraction of the
            template's touchdown leg rate (the full rate needs a saturated hip swing in the last ~15 ms of flight
            that kicks the body's pitch; none at all lands the arc sliding).
    """

    hip_gains: ServoGains = ServoGains(60.0, 1.0)
    hip_stance_gains: ServoGains = ServoGains(5.0, 5.0 / 60.0)
    tail_gains: ServoGains = ServoGains(40.0, 1.2)
    touchdown_leg_rate_scale: float = 0.25

    def __post_init__(self) -> None:
        for name in ("hip_gains", "hip_stance_gains", "tail_gains"):
            if not isinstance(getattr(self, name), ServoGains):
                raise ParameterError(f"servo.{name} = {getattr(self, name)!r}: must be a ServoGains")
        check_range("touchdown_leg_rate_scale", self.touchdown_leg_rate_scale, 0.0, 2.0)


@dataclass(frozen=True)
class StanceConfig:
    """The closed loop's stance.

    Attributes:
        stiff_fraction: the first part of the expected stance (touchdown and compression) in which the hips keep
            ``servo.hip_gains`` (the motor keeps the leg on the template's timing and puts in the energy the
            impacts take out) and get no QP correction.
        pitch_integral_gain: stride-to-stride integral on the lift-off pitch error, shifting the stance's pitch
            target [rad of shift per rad of error, per stride]: a steady nose-down (or nose-up) push of the
            stance is taken out over a few strides instead of leaving the robot in a pitched gait.
        pitch_integral_limit_rad: that shift's limit [rad].
        tail_return_limit_rad: at most this much tail return per stance [rad] (a far-off tail returns over
            several strides, gently). The return's reaction on the body is held by the stance's hips, whose
            correction pushes along the ground: 0.15 rad keeps the lighter body's and the softer legs' forward
            speed from alternating stride by stride (both then hold) with the running mean off, but fails 1.2 m/s
            (docs/control.md, "The stance tail return"); the running mean below bounds only what departs from
            the mean.
        liftoff_momentum_gain: the lift-off momentum target (:mod:`kangaroo_pin.control.flight_budget`): from
            ``liftoff_momentum_from_fraction`` of the expected stance on, where the coming flight would leave the
            tail (predicted from the centroidal angular momentum, the leg swing to the landing angle and the
            pitch target) beyond ``flight_tail_band_rad``, the stance QP's pitch target is shifted to ask for the
            momentum that keeps it inside, times this gain (0: off; the gains measured: docs/control.md).
        liftoff_momentum_from_fraction: where in the expected stance the shift starts [-].
        flight_tail_band_rad: (lower, upper) tail angle the coming flight should end within [rad].
        flight_tail_bias_rad: added to the predicted tail angle at the flight's end [rad]: the prediction's mean
            error on the nominal plant (it takes the momentum map's coefficients as constant over the flight).
        flight_budget_spring_rate: the prediction counts the springs' release rate (the solved deflection's
            difference over the stance ticks; without it the prediction is 20-29 deg low on the nominal plant).
        liftoff_momentum_shift_limit_rad: the shift's limit [rad].
        tail_return_measured_fraction: when > 0, the stance tail return lasts this fraction of the last measured
            stance (when shorter than the database's, which is the template's) instead of the database's stance
            time, so that it ends, the tail at rest, before the lift-off: a return cut short by an early lift-off
            leaves the tail moving, and its momentum (c_t times its rate) goes into the flight (0: the
            database's stance time).
        tail_return_mean_gain: when > 0, the stance returns a running mean of the touchdown offsets (the tail's
            angle at the touchdown minus its flight-start angle; this gain a touchdown) plus at most
            ``tail_return_deviation_limit_rad`` of the touchdown's departure from it, within
            ``tail_return_limit_rad`` (:mod:`kangaroo_pin.control.tail_return`): the mean the flights need
            returned, whatever its size, and their stride-to-stride alternation bounded (0: the touchdown's
            offset returned: the default, since with 0.3 the safe stop's 1 s IMU dropout falls on two tuning
            seeds; docs/control.md, "The stance tail return as a running mean").
        tail_return_deviation_limit_rad: with the running mean on, at most this much of the touchdown's departure
            from the mean is returned on top of it, either way [rad] (0.15: a touchdown within 8.6 deg of the mean
            is returned whole; 0, the mean alone, loses the softer legs).
    """

    stiff_fraction: float = 0.3
    pitch_integral_gain: float = 0.1
    pitch_integral_limit_rad: float = math.radians(5.0)
    tail_return_limit_rad: float = math.radians(25.0)
    liftoff_momentum_gain: float = 4.0
    liftoff_momentum_from_fraction: float = 0.5
    flight_tail_band_rad: tuple[float, float] = (math.radians(20.0), math.radians(70.0))
    flight_tail_bias_rad: float = math.radians(5.0)
    flight_budget_spring_rate: bool = True
    liftoff_momentum_shift_limit_rad: float = math.radians(8.0)
    tail_return_measured_fraction: float = 0.0
    tail_return_mean_gain: float = 0.0
    tail_return_deviation_limit_rad: float = 0.15

    def __post_init__(self) -> None:
        check_range("stance.stiff_fraction", self.stiff_fraction, 0.0, 1.0)
        check_range("stance.pitch_integral_gain", self.pitch_integral_gain, 0.0, 10.0)
        check_range("stance.pitch_integral_limit_rad", self.pitch_integral_limit_rad, 0.0, 0.5, "rad")
        check_range("stance.tail_return_limit_rad", self.tail_return_limit_rad, 0.0, math.pi, "rad")
        check_range("stance.liftoff_momentum_gain", self.liftoff_momentum_gain, 0.0, 20.0)
        check_range("stance.liftoff_momentum_from_fraction", self.liftoff_momentum_from_fraction, 0.0, 1.0)
        lo, hi = self.flight_tail_band_rad
        if not lo <= hi:
            raise ParameterError(f"stance.flight_tail_band_rad = {self.flight_tail_band_rad}: lower above upper")
        check_range("stance.flight_tail_bias_rad", self.flight_tail_bias_rad, -1.0, 1.0, "rad")
        check_range("stance.tail_return_measured_fraction", self.tail_return_measured_fraction, 0.0, 1.0)
        check_range("stance.tail_return_mean_gain", self.tail_return_mean_gain, 0.0, 1.0)
        check_range("stance.tail_return_deviation_limit_rad", self.tail_return_deviation_limit_rad, 0.0, math.pi, "rad")
        check_range("stance.liftoff_momentum_shift_limit_rad", self.liftoff_momentum_shift_limit_rad, 0.0, 0.5, "rad")


@dataclass(frozen=True)
class HealthPolicyConfig:
    """What the controller does with the estimator's health (:mod:`kangaroo_pin.estimation.health`).

    Attributes:
        degraded_authority: while the estimate is ``degraded``, the fraction of the pitch QP's correction bounds,
            of the world-frame leg shift and of the stance pitch integral's step that is used (1: act as if ok;
            0: play the database's trajectories, corrected by nothing).
        imu_missing_authority: the same fraction while the IMU reading is missing (absent, refused or frozen): the
            pitch rate is then a model's guess and the pitch comes from the IR ranges alone.
        gait_law_when_degraded: keep choosing each touchdown from the estimated flight (True) or play the commanded
            condition (False) while degraded.

    A lost estimate starts the safe stop (:class:`~kangaroo_pin.control.safe_stop.SafeStopConfig`).
    """

    degraded_authority: float = 0.5
    imu_missing_authority: float = 1.0
    gait_law_when_degraded: bool = True

    def __post_init__(self) -> None:
        check_range("degraded_authority", self.degraded_authority, 0.0, 1.0)
        check_range("imu_missing_authority", self.imu_missing_authority, 0.0, 1.0)


@dataclass(frozen=True)
class ControllerConfig:
    """Everything the controller is built from (SI units).

    Attributes:
        mode: ``open-loop``, ``tail-feedforward`` or ``closed-loop`` (:data:`MODES`).
        speed_m_per_s, alpha_rad, beta_rad: the commanded touchdown condition [m/s, rad, rad].
        lookup: how the gait database is read at the commanded condition.
        control_period_s: the tick [s].
        pitch_target_rad: the body pitch the closed loop holds [rad].
        servo, stance, qp, observer, gait, replan, phase, ekf, health, safe_stop, lateral: the groups (module
            docstring).
        hip_motor, tail_motor: the drives' figures as the controller knows them.
    """

    mode: Mode = "closed-loop"
    speed_m_per_s: float = PAPER_TOUCHDOWN.speed_m_per_s
    alpha_rad: float = PAPER_TOUCHDOWN.alpha_rad
    beta_rad: float = PAPER_TOUCHDOWN.beta_rad
    lookup: Lookup = "interpolate"
    control_period_s: float = 0.002
    pitch_target_rad: float = 0.0
    servo: ServoConfig = field(default_factory=ServoConfig)
    stance: StanceConfig = field(default_factory=StanceConfig)
    qp: PitchQpConfig = field(default_factory=PitchQpConfig)
    observer: PitchObserverConfig = field(default_factory=PitchObserverConfig)
    gait: GaitStabilizerConfig = field(default_factory=GaitStabilizerConfig)
    replan: PushReplanConfig = field(default_factory=PushReplanConfig)
    phase: PhaseDetectorConfig = field(default_factory=PhaseDetectorConfig)
    ekf: PitchEkfConfig = field(default_factory=PitchEkfConfig)
    health: HealthPolicyConfig = field(default_factory=HealthPolicyConfig)
    safe_stop: SafeStopConfig = field(default_factory=SafeStopConfig)
    lateral: LateralConfig = field(default_factory=LateralConfig)
    hip_motor: MotorParams = HIP_MOTOR
    tail_motor: MotorParams = TAIL_MOTOR

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ParameterError(f"mode = {self.mode!r}; valid modes: {', '.join(MODES)}")
        if self.lookup not in LOOKUPS:
            raise ParameterError(f"lookup = {self.lookup!r}; valid: {', '.join(LOOKUPS)}")
        check_range("speed_m_per_s", self.speed_m_per_s, 0.0, 10.0, "m/s", low_open=True)
        check_range("alpha_rad", self.alpha_rad, 0.0, 0.5 * math.pi, "rad")
        check_range("beta_rad", self.beta_rad, 0.0, 0.5 * math.pi, "rad")
        check_range("control_period_s", self.control_period_s, 0.0, 0.1, "s", low_open=True)
        check_range("pitch_target_rad", self.pitch_target_rad, -0.5, 0.5, "rad")
        groups = (
            ("servo", ServoConfig),
            ("stance", StanceConfig),
            ("qp", PitchQpConfig),
            ("observer", PitchObserverConfig),
            ("gait", GaitStabilizerConfig),
            ("replan", PushReplanConfig),
            ("phase", PhaseDetectorConfig),
            ("ekf", PitchEkfConfig),
            ("health", HealthPolicyConfig),
            ("safe_stop", SafeStopConfig),
            ("lateral", LateralConfig),
            ("hip_motor", MotorParams),
            ("tail_motor", MotorParams),
        )
        for name, kind in groups:
            if not isinstance(getattr(self, name), kind):
                raise ParameterError(f"{name} = {getattr(self, name)!r}: must be a {kind.__name__}")
