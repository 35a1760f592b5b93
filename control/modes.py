"""The controller's modes as small policy objects: what each mode decides, in one place per mode.

The mode string stays the config's key (``ControllerConfig.mode``); :func:`make_mode` turns it into a policy.

* ``open-loop`` (:class:`OpenLoop`): plays the leg; the tail is held at its nominal (flight-start) angle.
* ``tail-feedforward`` (:class:`TailFeedforward`): plays the leg and the database's tail trajectories (the
  paper's robot).
* ``closed-loop`` (:class:`ClosedLoop`): the feed-forward playback plus regulation on the estimate: leg references
  held in the world frame, the pitch QP's torque corrections (tail in flight, hips in stance after the stiff
  part), a gentler tail return, the stride-level stance pitch integral, the flight re-planned over the predicted
  flight time, and the gait law (landing angle and forward speed) at each lift-off.

Every mode runs the EKF (so every run logs the estimate); only the closed loop acts on it. A policy holds no
per-run state except :class:`ClosedLoop`'s stance pitch integral (reset with the run).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from kangaroo_pin.control.belief import BeliefModel, Estimate
from kangaroo_pin.control.config import ControllerConfig, StanceConfig
from kangaroo_pin.control.flight_budget import (
    FlightTailBudgetModel,
    SpringRate,
    liftoff_pitch_target_shift,
    tail_overflow_rad,
)
from kangaroo_pin.control.pitch_observer import PitchDisturbanceObserver
from kangaroo_pin.control.pitch_qp import PitchQp, QpResult
from kangaroo_pin.control.tail_return import StanceTailReturn
from kangaroo_pin.errors import ParameterError
from kangaroo_pin.estimation.imu_input import FLAG_IMU_MISSING

Reference = tuple[float, float, float]  # (angle [rad], rate [rad/s], acceleration [rad/s^2])
Bounds = tuple[float, float]  # (min, max) torque [N m]


class TickContext:
    """What the closed loop's correction reads of the controller's tick besides the estimate (the controller
    sets it each tick): the encoders' (hip left, hip right, tail) angles [rad] and rates [rad/s], the solved
    spring deflection [rad] (0 in flight), the forward speed the model's root takes [m/s], the authority the
    estimate's health leaves the corrections (1 ok; :class:`~kangaroo_pin.control.config.HealthPolicyConfig`),
    and of the stride being played: the time since the touchdown [s] (None in flight), the expected stance and
    flight times [s] and the hip angle at the coming touchdown [rad]."""

    __slots__ = (
        "joint_angles_rad",
        "joint_rates_rad_per_s",
        "spring_rad",
        "forward_speed_m_per_s",
        "authority",
        "time_in_stance_s",
        "expected_stance_s",
        "expected_flight_s",
        "landing_hip_rad",
    )

    def __init__(self) -> None:
        self.joint_angles_rad: np.ndarray = np.zeros(3)
        self.joint_rates_rad_per_s: np.ndarray = np.zeros(3)
        self.spring_rad = 0.0
        self.forward_speed_m_per_s = 0.0
        self.authority = 1.0
        self.time_in_stance_s: float | None = None
        self.expected_stance_s = 0.0
        self.expected_flight_s = 0.0
        self.landing_hip_rad = 0.0


class TailFeedforward:
    """Playback of the database's leg and tail trajectories; the base of the other modes."""

    name = "tail-feedforward"
    #: the leg references are held in the world frame (shifted by the estimated pitch error)
    world_frame_legs = False
    #: the gait law chooses each touchdown's condition
    uses_gait_law = False

    def __init__(self, config: ControllerConfig, belief: BeliefModel, qp: PitchQp) -> None:
        """Playback needs none of its arguments (the same signature for every mode: :func:`make_mode`)."""

    def reset(self) -> None:
        """Start of a run."""

    def tail_reference(self, reference: Reference, tail_start_rad: float) -> Reference:
        """The tail reference the servo tracks, given the trajectory's."""
        return reference

    def stance_tail_start(
        self, tail_rad: float, tail_rate_rad_per_s: float, tail_reference_rate_rad_per_s: float, tail_start_rad: float
    ) -> tuple[float, float]:
        """(angle [rad], rate [rad/s]) the stance tail return starts from at a touchdown: the measured ones."""
        return tail_rad, tail_rate_rad_per_s

    def stance_tail_target(self, tail_rad: float, tail_start_rad: float) -> float:
        """Where the stance tail return ends [rad]: the flight-start angle."""
        return tail_start_rad

    def flight_tail_offset(self, tail_rad: float, law_start_rad: float) -> float:
        """Offset added to the flight tail law [rad]: none (the law is played as stored)."""
        return 0.0

    def stance_tail_duration(self, database_stance_s: float, measured_stance_s: float | None) -> float:
        """How long the stance tail return lasts [s]: the database's stance time."""
        return database_stance_s

    def hips_stiff(self, stance: bool, time_in_stance_s: float | None, expected_stance_s: float) -> bool:
        """Whether the hips use the stiff gains this tick: always in playback."""
        return True

    def on_liftoff(self, est: Estimate | None, pitch_error_rad: float) -> None:
        """Per-stride update at a detected lift-off: none."""

    def stride_state(self) -> float:
        """The per-stride state :meth:`on_liftoff` changes (to undo a false lift-off's update): none, 0."""
        return 0.0

    def restore_stride_state(self, state: float) -> None:
        """Set the per-stride state back to ``state`` (from :meth:`stride_state`): nothing to restore."""

    def liftoff_hip_angle(self, hip_rad: float, est: Estimate | None, pitch_error_rad: float) -> float:
        """The hip angle the flight profile is planned from [rad]: the measured one."""
        return hip_rad

    def flight_time(self, remaining_s: float, predicted_s: float) -> float:
        """The flight time the leg profile is planned over [s]: what remains of the database's."""
        return remaining_s

    def correct(
        self,
        est: Estimate,
        torques_nm: tuple[float, float, float],
        bounds_nm: tuple[Bounds, Bounds, Bounds],
        stance: bool,
        stiff: bool,
        context: TickContext,
    ) -> tuple[tuple[float, float, float], QpResult | None]:
        """The servos' torques (hip left, hip right, tail) [N m] after the mode's correction, and the QP's result
        (None: no QP in this mode)."""
        return torques_nm, None


class OpenLoop(TailFeedforward):
    """Plays the leg; the tail stays at its flight-start angle."""

    name = "open-loop"

    def tail_reference(self, reference: Reference, tail_start_rad: float) -> Reference:
        return (tail_start_rad, 0.0, 0.0)

    def stance_tail_start(
        self, tail_rad: float, tail_rate_rad_per_s: float, tail_reference_rate_rad_per_s: float, tail_start_rad: float
    ) -> tuple[float, float]:
        return tail_start_rad, 0.0


class ClosedLoop(TailFeedforward):
    """Regulation on the estimate (module docstring)."""

    name = "closed-loop"
    world_frame_legs = True
    uses_gait_law = True

    def __init__(self, config: ControllerConfig, belief: BeliefModel, qp: PitchQp) -> None:
        self.config = config
        self.stance: StanceConfig = config.stance
        self.belief = belief
        self.qp = qp
        self.pitch_integral_rad = 0.0  # the stance pitch target's shift [rad]
        self.budget = FlightTailBudgetModel(belief) if config.stance.liftoff_momentum_gain > 0.0 else None
        self.spring_rate = SpringRate()
        st = config.stance
        self.tail_return = StanceTailReturn(
            st.tail_return_limit_rad, st.tail_return_mean_gain, st.tail_return_deviation_limit_rad
        )
        self.liftoff_shift_rad = 0.0  # the lift-off momentum target's shift of the stance pitch target [rad]
        obs = config.observer  # None when off in both phases: the tick then does none of its work
        self.observer = PitchDisturbanceObserver(obs, config.control_period_s) if (obs.stance or obs.flight) else None

    def reset(self) -> None:
        self.pitch_integral_rad = 0.0
        self.liftoff_shift_rad = 0.0
        self.spring_rate.reset()
        self.tail_return.reset()
        if self.observer is not None:
            self.observer.reset()

    def stance_tail_start(
        self, tail_rad: float, tail_rate_rad_per_s: float, tail_reference_rate_rad_per_s: float, tail_start_rad: float
    ) -> tuple[float, float]:
        # the reference rate: the measured one rings at the impact
        return tail_rad, tail_reference_rate_rad_per_s

    def stance_tail_target(self, tail_rad: float, tail_start_rad: float) -> float:
        # a far-off tail returns over several strides, gently; the mean of the recent offsets (stance config)
        return self.tail_return.target_rad(tail_rad, tail_start_rad)

    def flight_tail_offset(self, tail_rad: float, law_start_rad: float) -> float:
        # the law's shape, from where the tail is (the QP corrects on top)
        return float(tail_rad) - law_start_rad

    def stance_tail_duration(self, database_stance_s: float, measured_stance_s: float | None) -> float:
        # ends before an earlier lift-off than the template's (stance.tail_return_measured_fraction)
        f = self.stance.tail_return_measured_fraction
        if f <= 0.0 or measured_stance_s is None or not measured_stance_s > 0.0:
            return database_stance_s
        return f * min(database_stance_s, measured_stance_s)

    def hips_stiff(self, stance: bool, time_in_stance_s: float | None, expected_stance_s: float) -> bool:
        # stiff in flight and in the first part of the stance; then weak, so that the QP's hip torque turns the body
        return not stance or (
            time_in_stance_s is not None and time_in_stance_s < self.stance.stiff_fraction * expected_stance_s
        )

    def on_liftoff(self, est: Estimate | None, pitch_error_rad: float) -> None:
        if est is not None and est.ok:
            lim = self.stance.pitch_integral_limit_rad
            self.pitch_integral_rad = min(
                max(self.pitch_integral_rad + self.stance.pitch_integral_gain * pitch_error_rad, -lim), lim
            )

    def stride_state(self) -> float:
        return self.pitch_integral_rad  # [rad]

    def restore_stride_state(self, state: float) -> None:
        self.pitch_integral_rad = state

    def liftoff_hip_angle(self, hip_rad: float, est: Estimate | None, pitch_error_rad: float) -> float:
        return hip_rad + pitch_error_rad if est is not None else hip_rad  # planned in the world frame

    def flight_time(self, remaining_s: float, predicted_s: float) -> float:
        return predicted_s

    def correct(
        self,
        est: Estimate,
        torques_nm: tuple[float, float, float],
        bounds_nm: tuple[Bounds, Bounds, Bounds],
        stance: bool,
        stiff: bool,
        context: TickContext,
    ) -> tuple[tuple[float, float, float], QpResult | None]:
        """The pitch QP's corrections on the servos' torques: the tail in flight, the hips in stance after the
        stiff part (one actuator per phase); none when the QP is not solved (the fallback)."""
        res = self._solve(est, torques_nm, bounds_nm, stance, hip_correction=not (stance and stiff), ctx=context)
        if not res.solved:
            return torques_nm, res
        x_t, x_h = res.x.tolist()
        t_l, t_r, t_t = torques_nm
        return (t_l + x_h, t_r + x_h, t_t + x_t), res

    def _solve(
        self,
        est: Estimate,
        tau_nominal: tuple[float, float, float],
        bounds: tuple[Bounds, Bounds, Bounds],
        stance: bool,
        hip_correction: bool,
        ctx: TickContext,
    ) -> QpResult:
        c = self.config
        b = self.belief
        q, v = b.estimated_configuration(
            est, ctx.joint_angles_rad, ctx.joint_rates_rad_per_s, stance, ctx.spring_rad, ctx.forward_speed_m_per_s
        )
        model = b.pitch_model(q, v, tau_nominal, stance, ctx.spring_rad)
        d = 0.0
        if self.observer is not None:
            measured = FLAG_IMU_MISSING not in getattr(est, "flags", ())
            d = self.observer.update(stance, float(est.pitch_rate_rad_per_s) if measured else None)
            if d != 0.0:
                model = replace(model, g0=model.g0 + d)
        # in flight the legs track their profile; in the stiff part of the stance the servo puts energy in
        lim = c.qp.hip_correction_limit_nm if (stance and hip_correction) else 0.0
        hip_lo = max(bounds[0][0] - tau_nominal[0], bounds[1][0] - tau_nominal[1], -lim)
        hip_hi = min(bounds[0][1] - tau_nominal[0], bounds[1][1] - tau_nominal[1], lim)
        if hip_lo > hip_hi:  # a hip already at its drive limit: no correction there
            hip_lo = hip_hi = 0.0
        # in stance the tail follows its return profile, in flight it corrects the pitch
        tail_b = (0.0, 0.0) if stance else (bounds[2][0] - tau_nominal[2], bounds[2][1] - tau_nominal[2])
        a = ctx.authority
        if a < 1.0:  # a degraded estimate: the corrections' bounds shrink towards none (the nominal torques)
            hip_lo, hip_hi = (min(a * hip_lo, 0.0), max(a * hip_hi, 0.0)) if hip_lo <= 0.0 <= hip_hi else (0.0, 0.0)
            tail_b = (min(a * tail_b[0], 0.0), max(a * tail_b[1], 0.0)) if tail_b[0] <= 0.0 <= tail_b[1] else (0.0, 0.0)
        target = c.pitch_target_rad
        if not stance:
            self.spring_rate.reset()
        if stance:
            if self.budget is not None and ctx.time_in_stance_s is not None:
                self.spring_rate.update(ctx.time_in_stance_s, ctx.spring_rad)
            self.liftoff_shift_rad = self._liftoff_shift(q, v, ctx) if hip_correction else 0.0
            target += self.liftoff_shift_rad - self.pitch_integral_rad
        res = self.qp.solve(
            model,
            pitch_rad=float(est.pitch_rad),
            pitch_rate_rad_per_s=float(est.pitch_rate_rad_per_s),
            target_rad=target,
            tail_rad=float(ctx.joint_angles_rad[2]),
            tail_rate_rad_per_s=float(ctx.joint_rates_rad_per_s[2]),
            tail_limits_rad=b.tail_limits_rad,
            tail_torque_bounds_nm=tail_b,
            hip_torque_bounds_nm=(hip_lo, hip_hi),
            control_period_s=c.control_period_s,
            stance=stance,
        )
        if self.observer is not None:  # what the raw model predicts for the torques applied (nominal if not solved)
            self.observer.record((res.pitch_acc_predicted_rad_per_s2 if res.solved else model.g0) - d)
        return res

    def _liftoff_shift(self, q: np.ndarray, v: np.ndarray, ctx: TickContext) -> float:
        """The stance pitch target's shift [rad] for the lift-off momentum the coming flight's tail can take
        (:mod:`kangaroo_pin.control.flight_budget`; ``stance.liftoff_momentum_gain``): 0 when off, before
        ``stance.liftoff_momentum_from_fraction`` of the expected stance, or while the predicted tail stays
        within its band."""
        s = self.stance
        t = ctx.time_in_stance_s
        if self.budget is None or t is None or t < s.liftoff_momentum_from_fraction * ctx.expected_stance_s:
            return 0.0
        flight_s = ctx.expected_flight_s
        if s.flight_budget_spring_rate:  # the springs' release: momentum no encoder sees (SpringRate)
            v = v.copy()
            v[list(self.belief.spring_v_indices)] = self.spring_rate.rate_rad_per_s
        b = self.budget.budget(
            q,
            v,
            pitch_target_rad=self.config.pitch_target_rad,
            landing_hip_rad=ctx.landing_hip_rad,
            flight_time_s=flight_s,
        )
        over = tail_overflow_rad(b.tail_end_rad + s.flight_tail_bias_rad, s.flight_tail_band_rad)
        qp = self.qp.config
        shift = liftoff_pitch_target_shift(b, over, flight_s, qp.kp_per_s2, qp.kd_per_s, s.liftoff_momentum_gain)
        lim = s.liftoff_momentum_shift_limit_rad * ctx.authority
        return min(max(shift, -lim), lim)


ModePolicy = TailFeedforward  # every mode's policy is one (OpenLoop and ClosedLoop derive from it)
_POLICIES: dict[str, type[TailFeedforward]] = {
    "open-loop": OpenLoop,
    "tail-feedforward": TailFeedforward,
    "closed-loop": ClosedLoop,
}


def make_mode(config: ControllerConfig, belief: BeliefModel, qp: PitchQp) -> ModePolicy:
    """The policy for ``config.mode`` (its key in :data:`kangaroo_pin.control.config.MODES`)."""
    policy = _POLICIES.get(config.mode)
    if policy is None:
        raise ParameterError(f"mode = {config.mode!r}; valid modes: {', '.join(_POLICIES)}")
    return policy(config, belief, qp)
