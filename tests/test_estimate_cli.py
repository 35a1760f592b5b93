"""Rebuild and re-estimate a logged run: ``kangaroo run --from-log [--replay]`` reproduces its summary exactly,
``kangaroo estimate`` its estimate error exactly (and another EKF config gives other figures), from the log alone."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from kangaroo_pin.cli import main
from kangaroo_pin.experiment.backend_replay import ReplayBackend
from kangaroo_pin.experiment.rebuild import RUN_DEPENDENT_KEYS, logged_config, summary_differences
from kangaroo_pin.experiment.reestimate import reestimate
from kangaroo_pin.robot.backend import Backend
from kangaroo_pin.runlog import RunLogError, read_run_log
from kangaroo_pin.sim.truth import TruthBackend

V2_FIXTURE = Path(__file__).parent / "data" / "runlog_v2.h5"


def _json(capsys: pytest.CaptureFixture[str], argv: list[str]) -> dict:
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


@pytest.fixture(scope="module")
def logged(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("estimate") / "run"
    # seed 5: the first touchdown bounces (lift-off and touchdown again within 4 ms), a case for exact judging
    assert main(["run", "--strides", "2", "--seed", "5", "--out", str(out), "--no-plots", "--json"]) == 0
    return out


def test_run_from_log_reproduces_the_summary(logged: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    capsys.readouterr()
    new = _json(
        capsys, ["run", "--from-log", str(logged / "log.h5"), "--out", str(tmp_path / "new"), "--no-plots", "--json"]
    )
    assert new["reproduces_log"] is True and new["differences"] == {}
    old = read_run_log(logged, channels=False).summary
    assert old is not None
    for key in ("estimate_rms_error_deg", "pitch_rms_deg", "forward_speed_m_per_s", "qp_solves", "sim_time_s"):
        assert new[key] == old[key]  # exactly
    # the new log is a complete log of its own, with the same sensor samples
    a, b = read_run_log(logged), read_run_log(tmp_path / "new")
    for k, v in a.channel("sensors").items():
        np.testing.assert_array_equal(v, b.channel("sensors")[k])


def test_a_replay_feeds_the_logged_samples_and_gets_the_logged_commands(
    logged: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    capsys.readouterr()
    argv = ["run", "--from-log", str(logged), "--replay", "--out", str(tmp_path / "replay"), "--no-plots", "--json"]
    new = _json(capsys, argv)
    assert new["reproduces_log"] is True, new["differences"]
    assert new["replay_max_command_difference_v"] == 0.0  # the controller computed the very same voltages
    run = read_run_log(logged)
    backend = ReplayBackend(run)
    assert isinstance(backend, Backend) and isinstance(backend, TruthBackend)
    assert backend.has_truth and backend.n_samples == len(run.channel("sensors")["t_s"])
    first = backend.reset(0)
    assert first.t_s == run.channel("sensors")["stamps_s"][0][0]


def test_estimate_gives_the_runs_estimate_error_exactly(logged: Path, capsys: pytest.CaptureFixture[str]) -> None:
    capsys.readouterr()
    out = _json(capsys, ["estimate", str(logged), "--json"])
    run = read_run_log(logged)
    assert out["schema"] == "kangaroo.estimate/2" and out["ekf_config"] == "the run's"
    assert out["identical_to_run"] is True and out["difference_deg"] == 0.0
    assert out["reestimate"]["estimate_rms_error_deg"] == run.summary["estimate_rms_error_deg"]  # type: ignore[index]
    again = reestimate(run)
    np.testing.assert_array_equal(again.pitch_rad, run.channel("estimate")["pitch_rad"])  # the run's estimates
    np.testing.assert_array_equal(again.pitch_std_rad, run.channel("estimate")["pitch_std_rad"])
    assert again.n_scored_ticks == again.n_ticks == len(run.channel("truth")["t_s"])


def test_estimate_with_another_config_compares(logged: Path, capsys: pytest.CaptureFixture[str]) -> None:
    capsys.readouterr()
    # a 5x wider IR noise floor than the run's: the same samples give another estimate error
    base = logged_config(read_run_log(logged, channels=False)).controller.ekf.ir_sigma_floor_m
    argv = ["estimate", str(logged), "--set", f"controller.ekf.ir_sigma_floor_m={base * 5}", "--json"]
    out = _json(capsys, argv)
    assert out["ekf_config"] == "changed" and out["identical_to_run"] is False
    rms = out["reestimate"]["estimate_rms_error_deg"]
    assert np.isfinite(rms) and 0.01 < rms < 10.0 and abs(out["difference_deg"]) > 1e-3
    assert main(["estimate", str(logged)]) == 0
    assert "identical to the run's" in capsys.readouterr().out


def test_rebuild_errors_say_what_is_needed(logged: Path, capsys: pytest.CaptureFixture[str]) -> None:
    capsys.readouterr()
    assert main(["estimate", str(V2_FIXTURE)]) == 2
    assert "no sensors channel" in capsys.readouterr().err
    with pytest.raises(RunLogError, match="no sensors channel"):
        ReplayBackend(read_run_log(V2_FIXTURE))
    assert main(["run", "--replay", "--strides", "1"]) == 2
    assert "--from-log" in capsys.readouterr().err
    assert main(["run", "--from-log", str(logged), "--config", "x.toml"]) == 2
    assert "pass one of them" in capsys.readouterr().err


def test_summary_differences_compare_exactly() -> None:
    logged = {"a": 1.0, "b": float("nan"), "rows": [[1, 2]], "wall_time_s": 3.0, "old_key": 1}
    assert summary_differences(logged, {"a": 1.0, "b": float("nan"), "rows": [(1, 2)], "wall_time_s": 9.0}) == {}
    assert summary_differences(logged, {"a": 1.0 + 1e-15, "b": float("nan"), "rows": [(1, 2)]}) == {
        "a": (1.0, 1.0 + 1e-15)
    }
    assert "wall_time_s" in RUN_DEPENDENT_KEYS
