"""`kangaroo rslip ...` through kangaroo_pin.cli.main: tables, one JSON object with unit-suffixed keys, errors."""

from __future__ import annotations

import json

import pytest

from kangaroo_pin.cli import main


def test_stride_json(capsys):
    assert main(["rslip", "stride", "--speed", "1.5", "--alpha", "44", "--beta", "58", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["ok"] is True
    assert out["stance_time_s"] == pytest.approx(0.143955, abs=2e-6)
    assert out["liftoff_angle_deg"] == pytest.approx(79.116, abs=2e-3)
    assert out["alpha_deg"] == pytest.approx(44.0)
    for key in out:
        if key not in ("schema", "ok", "failure_cause"):
            assert key.endswith(("_s", "_deg", "_m", "_m_per_s", "_n")), key


def test_stride_table_and_failure_exit_code(capsys):
    assert main(["rslip", "stride", "--speed", "1.5", "--alpha", "44", "--beta", "58"]) == 0
    text = capsys.readouterr().out
    assert "stance_time_s" in text and "0.143955" in text
    assert main(["rslip", "stride", "--speed", "0.5", "--alpha", "80", "--beta", "58", "--json"]) == 1
    assert json.loads(capsys.readouterr().out)["failure_cause"] == "motion_reversed"


def test_fixed_points_table_and_json(capsys):
    assert main(["rslip", "fixed-points", "--speed", "1.8", "--beta", "53.5", "58"]) == 0
    text = capsys.readouterr().out
    assert "alpha_star_deg" in text and "eigenvalue" in text and "stable" in text
    assert main(["rslip", "fixed-points", "--speed", "1.5", "--beta", "58", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    (fp,) = out["fixed_points"]
    assert fp["alpha_star_deg"] == pytest.approx(41.793, abs=2e-3)
    assert fp["stable"] is False


def test_map_writes_png(tmp_path, capsys):
    png = tmp_path / "fig3.png"
    assert main(["rslip", "map", "--speeds", "1.5", "2.5", "--n-betas", "5", "--out", str(png), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert png.exists() and out["figure_path"] == str(png)
    assert out["n_fixed_points"] == len(out["fixed_points"])


def test_invalid_input_is_a_clean_error(capsys):
    assert main(["rslip", "stride", "--speed", "-1"]) == 2
    err = capsys.readouterr().err
    assert "valid range" in err and "m/s" in err
    assert main(["rslip", "stride", "--beta", "95"]) == 2
    assert "arc cannot touch down" in capsys.readouterr().err
