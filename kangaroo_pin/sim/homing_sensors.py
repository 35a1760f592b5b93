"""The simulated homing switches (two hall sensors, the tail's photo interrupter) and the encoders' unknown zero.

:class:`HomingSensors` runs inside the :class:`~kangaroo_pin.sim.sensors.SensorSuite` when its config has a
``homing`` part (off by default: then the encoders read the true joint angles and no switch is reported, as before).
With it, every tick:

* each encoder reads the joint's true angle minus the board's power-up offset
  (``HomingSensorsConfig.encoder_offsets_rad``: the angle the joint had when the board powered up; it stays the same
  across episodes, as an incremental encoder's count does while nobody power-cycles the board);
* each switch (:data:`~kangaroo_pin.robot.homing_switches.HOMING_SWITCHES`: where it triggers, on which side) is a
  Schmitt trigger on the true angle plus white noise: it turns on once the noisy angle is ``hysteresis/2`` past
  the trigger on its on side and off once it is ``hysteresis/2`` back on the other side. A ``dead`` switch never
  turns on (a cut wire, a sensor out of place).

The figures (our choice; a hall switch on a diametral magnet, a slotted photo interrupter): hysteresis 0.02 rad
(hall) and 0.01 rad (photo), trigger noise 0.002 rad and 0.0005 rad (1 sigma per reading). Not modelled: a
trigger's temperature drift, contact bounce (neither sensor has contacts).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kangaroo_pin.errors import ParameterError, check_range
from kangaroo_pin.robot.conventions import ACTUATED_JOINTS
from kangaroo_pin.robot.homing_switches import HOMING_SWITCHES, SWITCH_NAMES, SwitchSpec
from kangaroo_pin.robot.samples import EncoderSample, SwitchSample

__all__ = ["HomingSensorsConfig", "HomingSensors", "random_encoder_offsets"]


@dataclass(frozen=True)
class HomingSensorsConfig:
    """The simulated switches and the encoders' power-up offsets (SI units).

    Attributes:
        encoder_offsets_rad: per actuated joint (ACTUATED_JOINTS order), its angle at power-up: the encoder reads
            angle - offset [rad].
        switches: the switches' mounting (default the shipped robot's).
        hysteresis_rad: (switch name, its hysteresis band [rad]) pairs (default 0.02 hall, 0.01 photo).
        noise_rad: (switch name, the white noise on the angle it senses, 1 sigma per reading [rad]) pairs.
        dead: names of switches that never trigger.
    """

    encoder_offsets_rad: tuple[float, float, float] = (0.0, 0.0, 0.0)
    switches: tuple[SwitchSpec, ...] = HOMING_SWITCHES
    hysteresis_rad: tuple[tuple[str, float], ...] = (("hall_left", 0.02), ("hall_right", 0.02), ("tail_photo", 0.01))
    noise_rad: tuple[tuple[str, float], ...] = (("hall_left", 0.002), ("hall_right", 0.002), ("tail_photo", 0.0005))
    dead: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if len(self.encoder_offsets_rad) != len(ACTUATED_JOINTS):
            raise ParameterError(f"encoder_offsets_rad needs one offset per joint of {ACTUATED_JOINTS}")
        for off in self.encoder_offsets_rad:
            check_range("encoder_offsets_rad", off, -10.0, 10.0, "rad")
        names = {s.name for s in self.switches}
        for name in self.dead:
            if name not in names:
                raise ParameterError(f"dead switch {name!r} is not one of {sorted(names)}")
        for s in self.switches:
            check_range(f"hysteresis_rad[{s.name}]", self.hysteresis(s.name), 0.0, 0.5, "rad")
            check_range(f"noise_rad[{s.name}]", self.noise(s.name), 0.0, 0.1, "rad")

    def hysteresis(self, name: str) -> float:
        """The hysteresis band of switch ``name`` [rad] (0 if not given)."""
        return dict(self.hysteresis_rad).get(name, 0.0)

    def noise(self, name: str) -> float:
        """The trigger noise of switch ``name``, 1 sigma [rad] (0 if not given)."""
        return dict(self.noise_rad).get(name, 0.0)


def random_encoder_offsets(
    rng: np.random.Generator, hip_range_rad: float = 2.5, tail_range_rad: tuple[float, float] = (0.05, 1.5)
) -> tuple[float, float, float]:
    """Power-up joint angles drawn uniformly: hips in +-``hip_range_rad``, tail within ``tail_range_rad`` [rad]."""
    hips = rng.uniform(-hip_range_rad, hip_range_rad, 2)
    return float(hips[0]), float(hips[1]), float(rng.uniform(*tail_range_rad))


class HomingSensors:
    """The switches' Schmitt triggers and the encoders' offsets, one :meth:`apply` per tick (module docstring).

    The noise comes from ``rng`` (the sensor suite's: a seed reproduces the episode).
    """

    def __init__(self, config: HomingSensorsConfig, rng: np.random.Generator) -> None:
        self.config = config
        self._rng = rng
        self._offsets = np.asarray(config.encoder_offsets_rad, dtype=float)
        self._state: dict[str, bool | None] = {s.name: None for s in config.switches}

    def apply(
        self, t_s: float, joint_angles_rad: dict[str, float], encoders: EncoderSample | None
    ) -> tuple[EncoderSample | None, SwitchSample]:
        """The encoder reading counted from power-up, and the switches' states at ``t_s`` [s] for the true joint
        angles ``joint_angles_rad`` [rad]."""
        states = {name: False for name in SWITCH_NAMES}
        for spec in self.config.switches:
            states[spec.name] = self._switch(spec, joint_angles_rad.get(spec.joint, 0.0))
        switches = SwitchSample(t_s, states["hall_left"], states["hall_right"], states["tail_photo"])
        if encoders is None:
            return None, switches
        o = self._offsets
        shifted = EncoderSample(
            encoders.t_s, encoders.hip_left_rad - o[0], encoders.hip_right_rad - o[1], encoders.tail_rad - o[2]
        )
        return shifted, switches

    def _switch(self, spec: SwitchSpec, angle_rad: float) -> bool:
        cfg = self.config
        if spec.name in cfg.dead:
            return False
        noise = cfg.noise(spec.name)
        sensed = angle_rad + (float(self._rng.normal(0.0, noise)) if noise > 0.0 else 0.0)
        past = (sensed - spec.trigger_rad) if spec.on_above else (spec.trigger_rad - sensed)  # > 0: the on side
        half = 0.5 * cfg.hysteresis(spec.name)
        state = self._state[spec.name]
        if state is None:  # power-up: the side the joint is on
            state = past > 0.0
        elif state and past < -half:
            state = False
        elif not state and past > half:
            state = True
        self._state[spec.name] = state
        return state
