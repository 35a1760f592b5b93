"""A regular (non-editable) install works: build the wheel, install it into a fresh virtual environment, and
import the three packages and the robot model (the URDF ships as package data) from there."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

CHECK = r"""
import pathlib, sys
import kangaroo_pin, kangaroo_pin.estimation, kangaroo_pin.control, kangaroo_pin.sim
from kangaroo_pin import load_robot
venv = pathlib.Path(sys.prefix).resolve()
for m in (kangaroo_pin, kangaroo_pin.estimation, kangaroo_pin.control):
    assert venv in pathlib.Path(m.__file__).resolve().parents, (m.__name__, m.__file__, venv)
robot = load_robot()
assert venv in robot.urdf_path.resolve().parents, robot.urdf_path
assert abs(robot.total_mass_kg - 5.4) < 1e-9
from kangaroo_pin.control.database import default_database_path, load_default_database
assert venv in default_database_path().resolve().parents, default_database_path()
db = load_default_database()  # the shipped gait database is package data too
from kangaroo_pin.control.controller import Controller
Controller()
print("wheel ok", robot.urdf_path)
"""


@pytest.mark.skipif(os.environ.get("KANGAROO_SKIP_WHEEL_TEST") == "1", reason="KANGAROO_SKIP_WHEEL_TEST=1")
def test_wheel_installs_into_a_fresh_venv(tmp_path):
    dist = tmp_path / "dist"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(dist), str(ROOT)], check=True)
    wheels = list(dist.glob("kangaroo_pin-*.whl"))
    assert len(wheels) == 1, wheels
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    py = venv / "bin" / "python"
    subprocess.run([str(py), "-m", "pip", "install", "-q", "--disable-pip-version-check", str(wheels[0])], check=True)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH",)}
    out = subprocess.run([str(py), "-c", CHECK], check=True, capture_output=True, text=True, cwd=tmp_path, env=env)
    assert "wheel ok" in out.stdout
    cli = subprocess.run(
        [str(venv / "bin" / "kangaroo"), "model", "--json"],
        check=True,
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env=env,
    )
    assert '"total_mass_kg": 5.4' in cli.stdout
