"""Config I/O: typed dataclasses <-> dicts <-> TOML / JSON, dotted overrides, and the errors for bad input."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import pytest

from kangaroo_pin import config_io
from kangaroo_pin.config_io import (
    apply_overrides,
    field_paths,
    from_dict,
    from_json,
    from_toml,
    load_config,
    parse_override,
    to_dict,
    to_json,
    to_toml,
)
from kangaroo_pin.errors import ConfigError, ParameterError
from kangaroo_pin.experiment import ExperimentConfig


def _non_default() -> ExperimentConfig:
    return apply_overrides(
        ExperimentConfig(),
        {
            "strides": 7,
            "seed": 3,
            "max_time_s": 4.5,
            "controller.mode": "open-loop",
            "controller.alpha_rad": math.radians(43.0),
            "controller.qp.w_tail": 0.25,
            "controller.phase.confirm_samples": 3,
            "controller.gait.alpha_range_rad": (0.5, 0.9),
            "controller.gait.speed_integral_limit_rad": 0.1,
            "controller.servo.tail_gains.kp_nm_per_rad": 35.0,
            "plant.body_mass_scale": 1.1,
            "disturbances.pushes": True,
            "disturbances.push_impulse_ns": 0.75,
        },
    )


@pytest.mark.parametrize("make", [ExperimentConfig, _non_default], ids=["default", "non-default"])
def test_experiment_config_round_trips_through_toml_and_json(make):
    cfg = make()
    assert from_toml(ExperimentConfig, to_toml(cfg)) == cfg
    assert from_json(ExperimentConfig, to_json(cfg)) == cfg
    assert from_dict(ExperimentConfig, to_dict(cfg)) == cfg


def test_non_default_values_land_in_their_nested_fields():
    cfg = _non_default()
    assert cfg.controller.mode == "open-loop" and cfg.controller.qp.w_tail == 0.25
    assert cfg.controller.gait.alpha_range_rad == (0.5, 0.9)  # a list in the file, a tuple in the dataclass
    assert cfg.plant.body_mass_scale == 1.1 and cfg.disturbances.pushes is True and cfg.max_time_s == 4.5
    text = to_toml(cfg)
    data = config_io.tomllib.loads(text)  # tomllib, or tomli on Python 3.10
    assert data["controller"]["qp"]["w_tail"] == 0.25 and data["strides"] == 7
    assert "[controller.qp]" in text and "[plant]" in text and "[disturbances]" in text


def test_a_file_need_only_say_what_differs_and_none_is_left_out():
    cfg = from_toml(ExperimentConfig, "strides = 5\n[controller.qp]\nw_tail = 2\n")
    assert cfg == apply_overrides(ExperimentConfig(), {"strides": 5, "controller.qp.w_tail": 2.0})
    assert "max_time_s" not in to_toml(ExperimentConfig())  # None: TOML has no null
    assert from_toml(ExperimentConfig, 'max_time_s = "none"').max_time_s is None
    assert from_json(ExperimentConfig, '{"max_time_s": null}').max_time_s is None


def test_ints_and_floats_of_the_same_value_are_alike():
    a = from_toml(ExperimentConfig, "strides = 5.0\n[controller.qp]\nw_tail = 2\n")
    b = from_toml(ExperimentConfig, "strides = 5\n[controller.qp]\nw_tail = 2.0\n")
    assert a == b and type(a.strides) is int and type(a.controller.qp.w_tail) is float


def test_dotted_overrides_from_strings():
    cfg = apply_overrides(
        ExperimentConfig(),
        [
            "controller.qp.w_tail=2",
            "controller.mode=open-loop",
            "seed=4",
            "disturbances.sensor_faults=true",
            "max_time_s=none",
            "controller.gait.alpha_range_rad=[0.6, 0.8]",
        ],
    )
    assert cfg.controller.qp.w_tail == 2.0 and cfg.controller.mode == "open-loop" and cfg.seed == 4
    assert cfg.disturbances.sensor_faults is True and cfg.max_time_s is None
    assert cfg.controller.gait.alpha_range_rad == (0.6, 0.8)
    assert parse_override(' controller.mode = "closed-loop" ') == ("controller.mode", "closed-loop")
    assert "controller.qp.w_tail" in field_paths(ExperimentConfig) and "plant.body_mass_scale" in field_paths(
        ExperimentConfig
    )


def test_unknown_keys_are_refused_with_the_valid_ones():
    with pytest.raises(ConfigError, match=r"unknown key\(s\) 'stride' for ExperimentConfig; valid keys: strides, "):
        from_toml(ExperimentConfig, "stride = 5")
    with pytest.raises(ConfigError, match=r"controller\.qp: unknown key\(s\) 'w_tal'.*valid keys: .*w_tail"):
        from_toml(ExperimentConfig, "[controller.qp]\nw_tal = 2")
    with pytest.raises(ConfigError, match=r"PitchQpConfig has no field 'w_tal'; valid under controller\.qp: .*w_tail"):
        apply_overrides(ExperimentConfig(), ["controller.qp.w_tal=1"])
    with pytest.raises(ConfigError, match=r"strides: not a group of ExperimentConfig; its groups: controller, plant"):
        apply_overrides(ExperimentConfig(), ["strides.x=1"])


def test_wrong_types_are_refused_with_the_expected_type():
    with pytest.raises(ConfigError, match=r"controller\.qp\.w_tail: expected float, got str 'abc'"):
        apply_overrides(ExperimentConfig(), ["controller.qp.w_tail=abc"])
    with pytest.raises(ConfigError, match=r"^strides: expected int, got float 2\.5"):
        from_toml(ExperimentConfig, "strides = 2.5")
    with pytest.raises(ConfigError, match=r"^seed: expected int, got bool True"):
        from_toml(ExperimentConfig, "seed = true")
    with pytest.raises(ConfigError, match=r"disturbances\.pushes: expected bool, got int 1"):
        from_toml(ExperimentConfig, "[disturbances]\npushes = 1")
    with pytest.raises(ConfigError, match=r"^plant: expected a table of PlantSetup's fields, got float"):
        from_toml(ExperimentConfig, "plant = 1.0")
    with pytest.raises(ConfigError, match=r"controller\.gait\.alpha_range_rad: expected 2 values"):
        apply_overrides(ExperimentConfig(), ["controller.gait.alpha_range_rad=[0.5]"])
    with pytest.raises(ConfigError, match=r"controller\.mode: 'fast' is not valid; expected one of 'open-loop'"):
        apply_overrides(ExperimentConfig(), ["controller.mode=fast"])
    with pytest.raises(ConfigError, match="not valid TOML"):
        from_toml(ExperimentConfig, "strides = = 2")


def test_bad_values_are_refused_by_the_dataclass_with_the_group_named():
    with pytest.raises(ConfigError, match=r"strides = 0 is outside its valid range \[1, 100000\]"):
        apply_overrides(ExperimentConfig(), {"strides": 0})
    with pytest.raises(ConfigError, match=r"^plant: body_mass_scale = 3\.0 is outside its valid range") as info:
        from_toml(ExperimentConfig, "[plant]\nbody_mass_scale = 3")
    assert isinstance(info.value, ParameterError)  # ConfigError is a ParameterError: one except catches both


def test_load_config_reads_toml_and_json_files(tmp_path):
    cfg = _non_default()
    (tmp_path / "a.toml").write_text(to_toml(cfg, header="a header\nof two lines"))
    (tmp_path / "a.json").write_text(to_json(cfg))
    assert load_config(ExperimentConfig, str(tmp_path / "a.toml")) == cfg
    assert load_config(ExperimentConfig, str(tmp_path / "a.json")) == cfg
    (tmp_path / "bad.toml").write_text("seed = 'x'")
    with pytest.raises(ConfigError, match=r"bad\.toml: seed: expected int"):
        load_config(ExperimentConfig, str(tmp_path / "bad.toml"))
    with pytest.raises(ConfigError, match="cannot read the config file"):
        load_config(ExperimentConfig, str(tmp_path / "missing.toml"))


# ---------------------------------------------------------------- generic: any typed frozen dataclass
@dataclass(frozen=True)
class _Item:
    name: str = 'a "quoted" name\twith a tab'
    weight: float = math.inf


@dataclass(frozen=True)
class _Group:
    kind: Literal["x", "y"] = "x"
    items: tuple[_Item, ...] = (_Item(), _Item("b", 2.0))
    sizes: list[int] = field(default_factory=lambda: [1, 2, 3])
    table: dict[str, float] = field(default_factory=lambda: {"k": 0.5})
    inner: _Item | None = None
    when: float | None = None


@dataclass(frozen=True)
class _Top:
    group: _Group = field(default_factory=_Group)
    flag: bool = False


def test_generic_dataclasses_round_trip_with_tuples_of_tables_optionals_and_strings():
    for cfg in (_Top(), _Top(_Group("y", (_Item("c", -1.5),), [4], {"z": 1.0}, _Item("i", 3.0), 0.25), True)):
        assert from_toml(_Top, to_toml(cfg)) == cfg
        assert from_json(_Top, to_json(cfg)) == cfg
    # an optional group that is None is started from its defaults by an override of one of its fields
    assert apply_overrides(_Top(), ["group.inner.weight=4"]).group.inner == _Item(weight=4.0)
