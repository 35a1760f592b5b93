"""`kangaroo model` prints DoFs, joints with limits, link masses, total mass and COM."""

from __future__ import annotations

import json

from kangaroo_pin.cli import main


def test_model_summary_text(capsys):
    assert main(["model"]) == 0
    out = capsys.readouterr().out
    for word in ("nq = 8", "hip_left", "spring_right", "tail", "total mass: 5.400 kg", "COM in world"):
        assert word in out


def test_model_summary_json(capsys):
    assert main(["model", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["total_mass_kg"] == 5.4
    assert data["n_v"] == 8
    tail = next(j for j in data["joints"] if j["name"] == "tail")
    assert tail["lower_rad"] == 0.0 and abs(tail["upper_rad"] - 1.5707963267948966) < 1e-12


def test_model_free_flyer_and_urdf_check(capsys):
    assert main(["model", "--root", "free-flyer", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["n_q"] == 12
    assert main(["model", "urdf", "--check"]) == 0


def test_bad_urdf_is_an_error_exit(tmp_path, capsys):
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'>")
    assert main(["model", "--urdf", str(bad)]) == 2
    assert "malformed XML" in capsys.readouterr().err
