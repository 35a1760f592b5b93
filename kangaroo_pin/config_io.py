"""Typed configs as plain data: frozen dataclasses <-> dicts <-> TOML and JSON, driven by the fields' type hints.

>>> from kangaroo_pin.config_io import to_toml, from_toml, apply_overrides
>>> text = to_toml(ExperimentConfig())                       # every field, nested groups as [tables]
>>> cfg = from_toml(ExperimentConfig, "strides = 5\\n[controller.qp]\\nw_tail = 2\\n")
>>> cfg = apply_overrides(cfg, ["controller.qp.w_tail=2", "seed=3"])

Nothing here knows a particular config: any dataclass whose fields are typed with ``bool``, ``int``, ``float``,
``str``, ``Literal[...]``, ``X | None``, ``tuple[X, ...]`` / ``tuple[X, Y]``, ``list[X]``, ``dict[str, X]`` or
another dataclass (nested to any depth) is read and written.

Rules:

* **Units**: files carry the SI field names and values as they are (``alpha_rad = 0.7679``); there are no
  ``_deg`` aliases, so a file means exactly what the dataclass means. Degrees are for the CLI's flags only.
* **Missing keys** take the dataclass's defaults, so a file need only say what differs.
* **Unknown keys** are refused (``ConfigError``) with the list of the valid ones at that level.
* **Types**: a value of the wrong type is refused with the expected type and the dotted field name. An int is
  accepted for a float field and a float of integral value for an int field (``2`` and ``2.0`` mean the same);
  ``true``/``false`` are never numbers. Lists become tuples where the field is a tuple.
* **Values** the dataclass refuses (its ``__post_init__`` raises a ``ParameterError``) come back as
  ``ConfigError`` prefixed with the dotted name of the group that refused them.
* **None**: JSON writes ``null``. TOML has no null: a ``None`` field is left out (so it reads back as its default,
  which must then be ``None``), and the string ``"none"`` is read as None for an optional non-string field
  (``max_time_s = "none"``, or ``max_time_s=none`` as an override).
* **Overrides** ``"a.b.c=VALUE"``: VALUE is read as a TOML value (``2``, ``1.5e-3``, ``true``, ``"text"``,
  ``[0.1, 0.2]``), or taken as a bare string if it is not one (``controller.mode=open-loop``).
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
import sys
import types
import typing
from collections.abc import Iterable, Mapping
from typing import Any, Literal, TypeVar, Union

from kangaroo_pin.errors import ConfigError, ParameterError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = [
    "to_dict",
    "from_dict",
    "to_json",
    "from_json",
    "to_toml",
    "from_toml",
    "load_config",
    "apply_overrides",
    "parse_override",
    "field_paths",
    "ConfigError",
]

T = TypeVar("T")
_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


# ---------------------------------------------------------------------------------------------------- dicts
_HINTS: dict[type, dict[str, Any]] = {}


def _hints(cls: type) -> dict[str, Any]:
    """The resolved type hints of a dataclass's init fields (cached: one ``get_type_hints`` per class)."""
    hints = _HINTS.get(cls)
    if hints is None:
        resolved = typing.get_type_hints(cls)
        hints = _HINTS[cls] = {f.name: resolved[f.name] for f in dataclasses.fields(cls) if f.init}
    return hints


def _is_dataclass_type(tp: Any) -> bool:
    return isinstance(tp, type) and dataclasses.is_dataclass(tp)


def to_dict(obj: Any) -> Any:
    """A dataclass (nested) as plain data: dicts, lists, numbers, strings, booleans and None."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {name: to_dict(getattr(obj, name)) for name in _hints(type(obj))}
    if isinstance(obj, (tuple, list)):
        return [to_dict(v) for v in obj]
    if isinstance(obj, Mapping):
        return {str(k): to_dict(v) for k, v in obj.items()}
    return obj


def from_dict(cls: type[T], data: Mapping[str, Any], *, path: str = "") -> T:
    """Build ``cls`` from plain data, checking every key and value against the fields' type hints.

    Raises:
        ConfigError: an unknown key (the valid ones are listed), a value of the wrong type (the expected type is
            named), or a value the dataclass refuses; the message names the dotted field.
    """
    if not isinstance(data, Mapping):
        raise ConfigError(f"{path or cls.__name__}: expected a table of {cls.__name__}'s fields, got {_describe(data)}")
    hints = _hints(cls)
    unknown = [k for k in data if k not in hints]
    if unknown:
        where = f"{path}: " if path else ""
        raise ConfigError(
            f"{where}unknown key(s) {', '.join(map(repr, unknown))} for {cls.__name__}; valid keys: {', '.join(hints)}"
        )
    kwargs = {k: _convert(v, hints[k], _join(path, k)) for k, v in data.items()}
    try:
        return cls(**kwargs)
    except ConfigError:
        raise
    except ParameterError as exc:
        raise ConfigError(f"{path + ': ' if path else ''}{exc}") from exc


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


def _describe(value: Any) -> str:
    return f"{type(value).__name__} {value!r:.80}"


def _type_name(tp: Any) -> str:
    if tp is type(None):
        return "none"
    if isinstance(tp, type):
        return tp.__name__
    return str(tp).replace("typing.", "")


def _convert(value: Any, tp: Any, path: str) -> Any:
    """``value`` as the field type ``tp`` (see the module's rules), or ConfigError naming ``path``."""
    origin = typing.get_origin(tp)
    if tp is Any or tp is object:
        if value is None:
            return None
        raise ConfigError(
            f"{path}: the field is typed {_type_name(tp)}, which a config file cannot set; only its "
            f"default (None) can be read"
        )
    if origin in (Union, types.UnionType):
        return _convert_union(value, typing.get_args(tp), path)
    if origin is Literal:
        choices = typing.get_args(tp)
        if value in choices and any(type(value) is type(c) for c in choices):
            return value
        raise ConfigError(f"{path}: {value!r} is not valid; expected one of {', '.join(map(repr, choices))}")
    if _is_dataclass_type(tp):
        if isinstance(value, tp):
            return value
        return from_dict(tp, value, path=path)
    if origin in (tuple, list):
        return _convert_sequence(value, tp, path)
    if origin is dict:
        if not isinstance(value, Mapping):
            raise ConfigError(f"{path}: expected a table ({_type_name(tp)}), got {_describe(value)}")
        _, vt = typing.get_args(tp) or (str, Any)
        return {str(k): _convert(v, vt, _join(path, str(k))) for k, v in value.items()}
    return _convert_scalar(value, tp, path)


def _convert_union(value: Any, arms: tuple[Any, ...], path: str) -> Any:
    if value is None and type(None) in arms:
        return None
    if isinstance(value, str) and value.lower() == "none" and type(None) in arms and str not in arms:
        return None
    real = [a for a in arms if a is not type(None)]
    if len(real) == 1:  # X | None: X's own message (it names what is wrong inside a table or an array)
        return _convert(value, real[0], path)
    for arm in real:
        try:
            return _convert(value, arm, path)
        except ConfigError:
            pass
    raise ConfigError(f"{path}: expected {' or '.join(_type_name(a) for a in arms)}, got {_describe(value)}")


def _convert_sequence(value: Any, tp: Any, path: str) -> Any:
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if not isinstance(value, (list, tuple)):
        raise ConfigError(f"{path}: expected an array ({_type_name(tp)}), got {_describe(value)}")
    if origin is list or (len(args) == 2 and args[1] is Ellipsis) or not args:
        item = args[0] if args else Any
        items = [_convert(v, item, f"{path}[{i}]") for i, v in enumerate(value)]
    else:
        if len(value) != len(args):
            raise ConfigError(f"{path}: expected {len(args)} values ({_type_name(tp)}), got {len(value)}")
        items = [_convert(v, a, f"{path}[{i}]") for i, (v, a) in enumerate(zip(value, args, strict=True))]
    return items if origin is list else tuple(items)


def _convert_scalar(value: Any, tp: Any, path: str) -> Any:
    if tp is bool:
        if isinstance(value, bool):
            return value
    elif tp is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        if isinstance(value, float) and value.is_integer():
            return int(value)
    elif tp is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
    elif tp is str:
        if isinstance(value, str):
            return value
    else:
        raise ConfigError(
            f"{path}: the field's type {_type_name(tp)} is not one a config file can set (bool, int, "
            f"float, str, Literal, X | None, tuple, list, dict, dataclass)"
        )
    raise ConfigError(f"{path}: expected {_type_name(tp)}, got {_describe(value)}")


# ---------------------------------------------------------------------------------------------------- overrides
def field_paths(cls: type) -> list[str]:
    """Every settable dotted field name of ``cls`` (nested dataclasses expanded), e.g. ``controller.qp.w_tail``."""
    out = []
    for name, tp in _hints(cls).items():
        arms = [a for a in typing.get_args(tp)] if typing.get_origin(tp) in (Union, types.UnionType) else [tp]
        nested = [a for a in arms if _is_dataclass_type(a)]
        if nested:
            out += [f"{name}.{p}" for p in field_paths(nested[0])]
        else:
            out.append(name)
    return out


def parse_override(text: str) -> tuple[str, Any]:
    """``"a.b=VALUE"`` -> (``"a.b"``, value): VALUE read as a TOML value, else kept as a bare string."""
    name, sep, raw = text.partition("=")
    name = name.strip()
    if not sep or not name:
        raise ConfigError(f"override {text!r}: write DOTTED.NAME=VALUE (e.g. controller.qp.w_tail=2)")
    return name, parse_value(raw)


def parse_value(raw: str) -> Any:
    """One value as a TOML value (``2``, ``1.5``, ``true``, ``"s"``, ``[1, 2]``), else the stripped text."""
    raw = raw.strip()
    try:
        return tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        return raw


def apply_overrides(config: T, overrides: Mapping[str, Any] | Iterable[str]) -> T:
    """``config`` with dotted fields replaced: a mapping ``{"controller.qp.w_tail": 2.0}`` or strings
    ``"controller.qp.w_tail=2"``. Every name and value is checked as :func:`from_dict` checks a file."""
    items = overrides.items() if isinstance(overrides, Mapping) else (parse_override(s) for s in overrides)
    data = to_dict(config)
    cls = type(config)
    for name, value in items:
        _set_dotted(data, cls, name, value)
    return from_dict(cls, data)


def _set_dotted(data: dict[str, Any], cls: type, name: str, value: Any) -> None:
    parts = name.split(".")
    node, node_cls = data, cls
    done: list[str] = []
    for key in parts[:-1]:
        hints = _hints(node_cls)
        sub = _nested_type(hints.get(key))
        if key not in hints or sub is None:
            raise ConfigError(
                f"{_join('.'.join(done), key)}: not a group of {node_cls.__name__}; its groups: "
                f"{', '.join(k for k, t in hints.items() if _nested_type(t)) or '(none)'}"
            )
        if not isinstance(node.get(key), dict):  # an optional group that is None: start from its defaults
            node[key] = to_dict(sub())
        node, node_cls = node[key], sub
        done.append(key)
    hints = _hints(node_cls)
    if parts[-1] not in hints:
        where = ".".join(done)
        raise ConfigError(
            f"{name}: {node_cls.__name__} has no field {parts[-1]!r}; valid"
            f"{' under ' + where if where else ''}: {', '.join(hints)}"
        )
    node[parts[-1]] = to_dict(value)


def _nested_type(tp: Any) -> type | None:
    if _is_dataclass_type(tp):
        return tp
    if typing.get_origin(tp) in (Union, types.UnionType):
        nested = [a for a in typing.get_args(tp) if _is_dataclass_type(a)]
        return nested[0] if nested else None
    return None


# ---------------------------------------------------------------------------------------------------- JSON
def to_json(config: Any, *, indent: int | None = 2) -> str:
    """The config as a JSON object (None as null; inf/nan as JSON's Infinity/NaN extension)."""
    return json.dumps(to_dict(config), indent=indent)


def from_json(cls: type[T], text: str) -> T:
    """``cls`` from a JSON object (rules of :func:`from_dict`)."""
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError(f"not valid JSON: {exc}") from exc
    return from_dict(cls, data)


# ---------------------------------------------------------------------------------------------------- TOML
def from_toml(cls: type[T], text: str) -> T:
    """``cls`` from TOML text (rules of :func:`from_dict`)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"not valid TOML: {exc}") from exc
    return from_dict(cls, data)


def load_config(cls: type[T], path: str) -> T:
    """``cls`` from a ``.toml`` or ``.json`` file (by its suffix)."""
    try:
        with open(path, encoding="utf-8") as f:
            text = f.read()
    except OSError as exc:
        raise ConfigError(f"cannot read the config file {path}: {exc}") from exc
    reader = from_json if str(path).endswith(".json") else from_toml
    try:
        return reader(cls, text)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from exc


def to_toml(config: Any, *, header: str = "") -> str:
    """The config as TOML: scalars first, then each nested dataclass as a ``[dotted.table]``.

    Raises:
        ConfigError: a None field whose default is not None (TOML has no null to write it with).
    """
    lines = [f"# {line}" if line else "#" for line in header.splitlines()]
    _toml_table(config, "", lines)
    return "\n".join(lines).strip("\n") + "\n"


def _toml_table(obj: Any, path: str, lines: list[str]) -> None:
    defaults = {f.name: f for f in dataclasses.fields(obj)}
    tables = []
    for name in _hints(type(obj)):
        value = getattr(obj, name)
        if dataclasses.is_dataclass(value):
            tables.append((name, value))
        elif value is None:
            f = defaults[name]
            default = (
                f.default
                if f.default is not dataclasses.MISSING
                else (f.default_factory() if f.default_factory is not dataclasses.MISSING else dataclasses.MISSING)
            )
            if default is not None:
                raise ConfigError(
                    f"{_join(path, name)} is None but its default is {default!r}: TOML has no null; "
                    f"write this config as JSON"
                )
        else:
            lines.append(f"{_toml_key(name)} = {_toml_value(to_dict(value), _join(path, name))}")
    for name, value in tables:
        sub = _join(path, name)
        lines += ["", f"[{sub}]"]
        _toml_table(value, sub, lines)


def _toml_key(key: str) -> str:
    return key if _BARE_KEY.match(key) else json.dumps(key)


def _toml_value(v: Any, path: str) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)  # a JSON string is a TOML basic string (same escapes)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x, f"{path}[{i}]") for i, x in enumerate(v)) + "]"
    if isinstance(v, dict):
        return (
            "{ "
            + ", ".join(f"{_toml_key(k)} = {_toml_value(x, _join(path, k))}" for k, x in v.items() if x is not None)
            + " }"
        )
    raise ConfigError(f"{path}: {_describe(v)} cannot be written as TOML")
