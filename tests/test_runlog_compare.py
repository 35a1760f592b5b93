"""``kangaroo compare``: the runs' summaries side by side, the config fields they differ in, an overlay figure."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from kangaroo_pin.cli import main
from kangaroo_pin.compare import SUMMARY_COLUMNS, compare_runs
from kangaroo_pin.runlog import RunLogWriter


def _log(path: Path, w_tail: float, seed: int, pitch_amplitude_rad: float) -> Path:
    config = {"seed": seed, "strides": 3, "controller": {"mode": "closed-loop", "qp": {"w_tail": w_tail}}}
    t = np.arange(0.0, 1.0, 0.002)
    pitch = pitch_amplitude_rad * np.sin(2 * np.pi * t)
    with RunLogWriter(path / "log.h5", config) as log:
        for ti, p in zip(t, pitch):
            log.append("truth", {"t_s": ti, "pitch_rad": p, "com_m": np.array([ti, 0.0, 0.2 + 0.05 * np.cos(ti)])})
            log.append("estimate", {"t_s": ti, "pitch_rad": p + 0.001})
        rows = [
            {"index": i, "forward_speed_m_per_s": 1.0 + 0.01 * i, "pitch_at_touchdown_deg": 0.1 * i} for i in (1, 2)
        ]
        log.set_summary(
            {"controller": "closed-loop", "seed": seed, "strides_completed": 2, "failure_cause": None}
            | {"pitch_rms_deg": float(np.degrees(np.sqrt(np.mean(pitch**2)))), "per_stride": rows}
        )
    return path


def test_compare_tabulates_summaries_and_config_differences(tmp_path: Path) -> None:
    a = _log(tmp_path / "a", 1.0, 0, 0.01)
    b = _log(tmp_path / "b", 2.0, 0, 0.02)
    cmp = compare_runs([a, b / "log.h5"])
    assert cmp.names == ["a", "b"]
    rms = [np.degrees(amplitude) / np.sqrt(2) for amplitude in (0.01, 0.02)]  # of a sine over whole periods
    assert [r["pitch_rms_deg"] for r in cmp.rows] == pytest.approx(rms, rel=1e-3)
    assert set(cmp.rows[0]) == {"run", *SUMMARY_COLUMNS} and cmp.rows[0]["qp_failures"] is None  # absent: None
    assert cmp.config_differences == {"controller.qp.w_tail": [1.0, 2.0]}


def test_compare_command_writes_the_figure_and_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    a, b, c = (_log(tmp_path / n, 1.0, seed, 0.01) for n, seed in (("a", 0), ("b", 1), ("c", 2)))
    fig = tmp_path / "figs" / "cmp.png"
    assert main(["compare", str(a), str(b), str(c), "--out", str(fig), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["schema"] == "kangaroo.compare/2" and out["figure_path"] == str(fig)
    assert [r["seed"] for r in out["summaries"]] == [0, 1, 2] and out["config_differences"] == {"seed": [0, 1, 2]}
    assert fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and fig.stat().st_size > 20_000
    assert main(["compare", str(a), str(a), "--no-plot"]) == 0
    text = capsys.readouterr().out
    assert "the runs have the same config" in text and "closed-loop" in text
    assert main(["compare", str(a)]) == 2
    assert "at least two runs" in capsys.readouterr().err
