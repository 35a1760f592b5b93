"""The experiment runner: judged and logged through the backend's truth interface only, its config stored as JSON
objects and shown back as TOML, the judge's stride and failure rules."""

from __future__ import annotations

import json
import math

import h5py
import numpy as np
import pytest

from kangaroo_pin.cli import main
from kangaroo_pin.config_io import apply_overrides, from_json, from_toml, load_config
from kangaroo_pin.experiment import ExperimentConfig, Judge, run_experiment
from kangaroo_pin.experiment.config import experiment_config_from_log_dict
from kangaroo_pin.runlog import RunLogWriter, read_run_log
from kangaroo_pin.sim.backend_sim import SimBackend
from kangaroo_pin.sim.plant import CANDIDATE_NAMES
from kangaroo_pin.sim.truth import TruthBackend, TruthState


class PlantHidingBackend(SimBackend):
    """A SimBackend whose ``plant`` cannot be read from outside: a runner must use the truth interface."""

    impulses: list[np.ndarray]

    @property
    def plant(self):
        raise AssertionError("the runner reached into backend.plant")

    def apply_impulse(self, impulse_world_ns: np.ndarray) -> None:
        self.impulses = getattr(self, "impulses", []) + [np.array(impulse_world_ns)]
        super().apply_impulse(impulse_world_ns)


# pushes (apply_impulse) within a 1.2 s time limit, logged (truth_detail): every truth path of the runner
PUSHED = apply_overrides(ExperimentConfig(strides=20, seed=2, max_time_s=1.2), {"disturbances.pushes": True})


def test_the_runner_never_touches_the_plant(tmp_path):
    made = []

    def factory(*args, **kwargs):
        made.append(PlantHidingBackend(*args, **kwargs))
        return made[-1]

    hidden = run_experiment(PUSHED, tmp_path / "hidden", progress=False, backend_factory=factory)
    assert isinstance(made[0], TruthBackend) and len(made[0].impulses) == 1
    plain = run_experiment(PUSHED, None, progress=False)
    drop = ("wall_time_s", "real_time_factor", "out_dir")
    assert {k: v for k, v in hidden.summary().items() if k not in drop} == {
        k: v for k, v in plain.summary().items() if k not in drop
    }
    assert hidden.failure_cause == "time limit reached before the requested strides"
    assert hidden.sim_time_s == pytest.approx(1.2, abs=0.002) and hidden.strides_completed >= 2
    log = read_run_log(tmp_path / "hidden")
    assert [k for _, k, _ in log.events()].count("push") == 1
    truth = log.channel("truth")
    assert truth["q"].shape[0] == round(hidden.sim_time_s / 0.002) and np.all(np.isfinite(truth["energy_j"]))


def test_run_with_a_config_file_stores_it_and_config_show_prints_it_back(tmp_path, capsys):
    cfg_file = tmp_path / "exp.toml"
    cfg_file.write_text(
        "seed = 1\nlog_every_ticks = 5\n[controller.qp]\nw_tail = 0.2\n[plant]\nbody_mass_scale = 1.05\n"
    )
    out = tmp_path / "run"
    assert (
        main(
            [
                "run",
                "--config",
                str(cfg_file),
                "--strides",
                "2",
                "--beta",
                "57",
                "--set",
                "controller.qp.w_hip=0.12",
                "--out",
                str(out),
                "--no-plots",
                "--json",
            ]
        )
        == 0
    )
    summary = json.loads(capsys.readouterr().out)
    expected = apply_overrides(
        load_config(ExperimentConfig, str(cfg_file)),
        {"strides": 2, "controller.beta_rad": math.radians(57.0), "controller.qp.w_hip": 0.12},
    )
    assert summary["strides_requested"] == 2 and summary["seed"] == 1
    run = read_run_log(out, channels=False)
    assert run.format_version == 3 and run.channels == {}
    assert isinstance(run.config["controller"]["qp"], dict)  # JSON objects, not a repr
    stored, note = experiment_config_from_log_dict(run.config, run.format_version)
    assert stored == expected and note == ""
    assert main(["config", "show", str(out)]) == 0
    assert from_toml(ExperimentConfig, capsys.readouterr().out) == expected
    assert main(["config", "show", str(out / "log.h5"), "--json"]) == 0
    assert from_json(ExperimentConfig, capsys.readouterr().out) == expected
    assert main(["config", "defaults"]) == 0
    assert from_toml(ExperimentConfig, capsys.readouterr().out) == ExperimentConfig()


def test_config_show_reads_a_format_1_log(tmp_path, capsys):
    flat = {
        "controller": "tail-feedforward",
        "strides": 9,
        "seed": 4,
        "speed_m_per_s": 1.5,
        "alpha_rad": 0.75,
        "beta_rad": 1.0,
        "body_mass_scale": 0.9,
        "leg_stiffness_scale": 1.0,
        "terrain_amplitude_m": 0.0,
        "pushes": True,
        "push_impulse_ns": 0.5,
        "sensor_faults": False,
        "max_time_s": None,
        "log_every_ticks": 1,
        "controller_config": "ControllerConfig(mode='tail-feedforward', ...)",
    }
    path = tmp_path / "old.h5"
    with RunLogWriter(path, flat):
        pass
    with h5py.File(path, "a") as f:
        f.attrs["format_version"] = 1
    assert main(["config", "show", str(path)]) == 0
    captured = capsys.readouterr()
    cfg = from_toml(ExperimentConfig, captured.out)
    assert (cfg.controller.mode, cfg.strides, cfg.seed, cfg.controller.alpha_rad) == ("tail-feedforward", 9, 4, 0.75)
    assert cfg.plant.body_mass_scale == 0.9 and cfg.disturbances.pushes is True
    assert "format-1 log" in captured.err


def test_config_errors_exit_2_with_the_message(tmp_path, capsys):
    assert main(["run", "--set", "controller.qp.w_tal=1"]) == 2
    assert "has no field 'w_tal'" in capsys.readouterr().err
    bad = tmp_path / "bad.toml"
    bad.write_text("[plant]\nbody_mass_scale = 'heavy'\n")
    assert main(["run", "--config", str(bad)]) == 2
    assert "plant.body_mass_scale: expected float, got str 'heavy'" in capsys.readouterr().err


# ---------------------------------------------------------------- the judge on synthetic truth
def _state(t, x=0.0, z=0.3, pitch=0.0, vx=1.0, contacts=()):
    active = np.array([n in contacts for n in CANDIDATE_NAMES])
    return TruthState(
        t_s=t, x_m=x, z_m=z, pitch_rad=pitch, vx_m_per_s=vx, q=np.zeros(9), v=np.zeros(8), contact_active=active
    )


def test_judge_counts_strides_from_touchdown_to_touchdown():
    judge = Judge(CANDIDATE_NAMES, stride_period_s=0.4, flight_time_s=0.2)
    legs = ("arc_left",)
    seq = [
        _state(0.0),
        _state(0.1, x=0.1, contacts=legs),
        _state(0.2, x=0.2, z=0.2, contacts=legs),
        _state(0.3, x=0.3, z=0.35),
        _state(0.5, x=0.5, pitch=0.02, contacts=("arc_right",)),
    ]
    flags = [judge.observe(s, pitch_estimate_rad=0.01) for s in seq]
    assert flags == [(False, False), (True, False), (False, False), (False, True), (True, False)]
    assert judge.strides == 1
    row = judge.rows[0]
    assert (row.touchdown_s, row.stance_time_s, row.flight_time_s) == pytest.approx((0.1, 0.2, 0.2))
    assert row.forward_speed_m_per_s == pytest.approx(0.4 / 0.4)
    assert row.apex_height_m == 0.35 and row.pitch_at_touchdown_deg == pytest.approx(math.degrees(0.02))
    assert judge.estimate_errors_rad[-1] == pytest.approx(0.01 - 0.02)


def test_judge_takes_a_short_break_in_the_contact_for_a_bounce_not_a_stride():
    """A break shorter than a quarter of the gait's flight (0.05 s here) continues the stance: no stride, and the
    stride that follows has the whole stance and its own flight; the stall rule counts from the stride's touchdown."""
    judge = Judge(CANDIDATE_NAMES, stride_period_s=0.4, flight_time_s=0.2)
    legs = ("arc_left",)
    seq = [
        _state(0.0, z=0.3),
        _state(0.10, contacts=legs),  # the first touchdown
        _state(0.12),  # a 30 ms break: a bounce
        _state(0.15, contacts=legs),
        _state(0.30, x=0.3, z=0.3),  # lift-off
        _state(0.34, x=0.34, contacts=legs),  # after 40 ms: a bounce too
        _state(0.36, x=0.36, z=0.3),
        _state(0.56, x=0.56, contacts=legs),  # after a 0.2 s flight: the stride
    ]
    for st in seq:
        judge.observe(st, 0.0)
    assert judge.strides == 1 and judge.bounces == 2
    row = judge.rows[0]
    assert (row.touchdown_s, row.stance_time_s, row.flight_time_s) == pytest.approx((0.10, 0.26, 0.20))
    assert judge.failure(_state(0.56 + 1.7)) is None  # 1.7 s from the stride's touchdown, not from a bounce's
    assert judge.failure(_state(0.56 + 1.71)) is not None
    chatter = Judge(CANDIDATE_NAMES, stride_period_s=0.4, flight_time_s=0.2)
    for k in range(200):  # 2 ms on, 2 ms off for 0.8 s: the contact chattering on a yielding ground
        chatter.observe(_state(0.002 * k, contacts=legs if k % 2 else ()), 0.0)
    assert chatter.strides == 0 and chatter.bounces == 99


def test_judge_failure_rules():
    judge = Judge(CANDIDATE_NAMES, stride_period_s=0.4, flight_time_s=0.2)
    assert judge.failure(_state(0.0)) is None
    assert judge.failure(_state(0.0, pitch=math.radians(46))) == "body pitch beyond 45 deg (46.0 deg)"
    assert (
        judge.failure(_state(0.0, contacts=("arc_left", "tail_tip", "body_rear_bottom")))
        == "body_rear_bottom, tail_tip hit the ground"
    )
    assert judge.failure(_state(0.0, vx=-0.21)) == "the robot moves backwards"
    judge.observe(_state(1.0, contacts=("arc_left",)), 0.0)
    assert judge.failure(_state(2.7)) is None  # 3 x 0.4 s + 0.5 s = 1.7 s after the touchdown at 1.0 s
    assert judge.failure(_state(2.71)) == "stalled: no touchdown for 3 stride periods"


def test_scripted_speed_changes_are_checked_before_the_run_and_logged(tmp_path):
    from kangaroo_pin.errors import ConfigError, ControlError

    with pytest.raises(ConfigError, match=r"speed_changes\[1\] at 0.5 s comes before the one before it"):
        ExperimentConfig(speed_changes=((1.0, 1.7), (0.5, 1.6)))
    with pytest.raises(ConfigError, match=r"speed_changes\[0\] = \(1.0,\): must be a \(t_s, speed_m_per_s\) pair"):
        ExperimentConfig(speed_changes=((1.0,),))  # type: ignore[arg-type]
    with pytest.raises(ControlError, match=r"speed_changes\[0\] \(9 m/s at 0.5 s\).*outside the database"):
        run_experiment(ExperimentConfig(strides=2, speed_changes=((0.5, 9.0),)), tmp_path / "bad", progress=False)
    assert not (tmp_path / "bad" / "log.h5").exists()  # refused before anything ran or was written
    cfg = apply_overrides(ExperimentConfig(strides=4), ["speed_changes=[[0.3, 1.7]]"])
    run_experiment(cfg, tmp_path / "ok", progress=False)
    events = read_run_log(tmp_path / "ok" / "log.h5").events()
    changes = [(t, d) for t, kind, d in events if kind == "speed_setpoint"]
    assert len(changes) == 1 and changes[0][0] == pytest.approx(0.3, abs=0.002) and changes[0][1].startswith("1.7 m/s")
