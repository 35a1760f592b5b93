"""Malformed robot descriptions are rejected with an error naming the file, the element and what is valid."""

from __future__ import annotations

import re

import pytest

from kangaroo_pin import load_robot
from kangaroo_pin.errors import ModelError
from kangaroo_pin.model import default_urdf_path
from kangaroo_pin.validation import validate_urdf

GOOD = default_urdf_path().read_text()


def _write(tmp_path, text):
    p = tmp_path / "broken.urdf"
    p.write_text(text)
    return p


def _tail_inertial(text, new):
    """Replace the tail link's <inertial> block."""
    return re.sub(r'(<link name="tail_link">)<inertial>.*?</inertial>', r"\1" + new, text, count=1, flags=re.S)


CASES = {
    "malformed XML": (lambda t: t.replace("</robot>", ""), r"malformed XML"),
    "missing mass": (
        lambda t: _tail_inertial(
            t, '<inertial><inertia ixx="1e-3" ixy="0" ixz="0" iyy="1e-3" iyz="0" izz="1e-3"/></inertial>'
        ),
        r"tail_link.*<mass> is missing",
    ),
    "non-numeric mass": (
        lambda t: _tail_inertial(
            t,
            '<inertial><mass value="five"/><inertia ixx="1e-3" ixy="0" '
            'ixz="0" iyy="1e-3" iyz="0" izz="1e-3"/></inertial>',
        ),
        r"tail_link.*mass.*'five' is not numeric",
    ),
    "zero mass": (
        lambda t: _tail_inertial(
            t,
            '<inertial><mass value="0"/><inertia ixx="1e-3" ixy="0" ixz="0" iyy="1e-3" iyz="0" izz="1e-3"/></inertial>',
        ),
        r"must be positive",
    ),
    "negative mass": (
        lambda t: _tail_inertial(
            t,
            '<inertial><mass value="-0.3"/><inertia ixx="1e-3" ixy="0" '
            'ixz="0" iyy="1e-3" iyz="0" izz="1e-3"/></inertial>',
        ),
        r"must be positive",
    ),
    "inertia not positive definite": (
        lambda t: _tail_inertial(
            t,
            '<inertial><mass value="0.371"/><inertia ixx="1e-3" ixy="2e-3" ixz="0" '
            'iyy="1e-3" iyz="0" izz="1e-3"/></inertial>',
        ),
        r"not positive definite",
    ),
    "triangle inequality": (
        lambda t: _tail_inertial(
            t,
            '<inertial><mass value="0.371"/><inertia ixx="1e-4" ixy="0" ixz="0" '
            'iyy="1e-4" iyz="0" izz="1e-2"/></inertial>',
        ),
        r"triangle inequality",
    ),
    "box without size": (
        lambda t: t.replace('<box size="0.46 0.205 0.08"/>', "<box/>", 1),
        r"base_link.*box.*size.*missing",
    ),
    "missing joint": (
        lambda t: t.replace('name="tail" type="revolute"', 'name="tail_renamed" type="revolute"'),
        r"required joint.*'tail'",
    ),
    "missing frame": (
        lambda t: t.replace('<link name="imu"/>', '<link name="imu_moved"/>').replace(
            'child link="imu"', 'child link="imu_moved"'
        ),
        r"required frame.*'imu'",
    ),
    "actuated joint without limits": (
        lambda t: re.sub(
            r'(<joint name="hip_left" type=)"revolute"(.*?)<limit[^>]*/>', r'\1"continuous"\2', t, count=1, flags=re.S
        ),
        r"hip_left.*<limit> is missing",
    ),
    "IMU on the tail link": (
        lambda t: t.replace(
            '<joint name="imu_joint" type="fixed"><parent link="base_link"/>',
            '<joint name="imu_joint" type="fixed"><parent link="tail_link"/>',
        ),
        r"imu.*moves with joint 'tail'",
    ),
    "tail axis along x": (
        lambda t: re.sub(
            r'(<joint name="tail" type="revolute">.*?)<axis xyz="0.0 1.0 0.0"/>',
            r'\1<axis xyz="1.0 0.0 0.0"/>',
            t,
            count=1,
            flags=re.S,
        ),
        r"joint\[@name='tail'\]/axis.*along y",
    ),
    "absurd mass": (
        lambda t: t.replace('<mass value="0.371"/>', '<mass value="1e30"/>'),
        r"tail_link.*mass 1e\+30 kg must be positive and at most 100.0 kg",
    ),
    "limits reversed": (
        lambda t: t.replace('lower="0.0" upper="1.5707963267948966"', 'lower="1.5707963267948966" upper="0.0"'),
        r"tail.*lower=.*below upper",
    ),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_broken_model_is_rejected_with_a_clear_error(tmp_path, case):
    mutate, pattern = CASES[case]
    broken = mutate(GOOD)
    assert broken != GOOD, "the mutation did not apply: the test would prove nothing"
    path = _write(tmp_path, broken)
    with pytest.raises(ModelError) as info:
        load_robot(urdf_path=path)
    message = str(info.value)
    assert str(path) in message
    assert re.search(pattern, message, flags=re.S), message


def test_shipped_model_is_valid():
    validate_urdf(default_urdf_path())


def test_missing_file_is_a_clear_error(tmp_path):
    with pytest.raises(ModelError, match="cannot read"):
        load_robot(urdf_path=tmp_path / "nope.urdf")


def test_kangaroo_run_takes_a_urdf(tmp_path, capsys):
    """`kangaroo run --urdf` plays the given robot (here the shipped one, copied) and refuses a broken one."""
    import json

    from kangaroo_pin.cli import main

    good = _write(tmp_path, GOOD)
    assert (
        main(["run", "--strides", "1", "--urdf", str(good), "--out", str(tmp_path / "r"), "--no-plots", "--json"]) == 0
    )
    assert json.loads(capsys.readouterr().out)["strides_completed"] == 1
    bad = tmp_path / "tail_imu.urdf"
    bad.write_text(CASES["IMU on the tail link"][0](GOOD))
    assert main(["run", "--strides", "1", "--urdf", str(bad), "--out", str(tmp_path / "b"), "--json"]) == 2
    err = capsys.readouterr().err
    assert "moves with joint 'tail'" in err and not (tmp_path / "b" / "log.h5").exists()
