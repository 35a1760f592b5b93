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
