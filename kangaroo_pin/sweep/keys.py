"""An item's identity: the key of (task name, parameters), numbers compared by value, and the grid of items."""

from __future__ import annotations

import hashlib
import itertools
import json
from collections.abc import Iterable
from typing import Any

from kangaroo_pin.errors import KangarooError
from kangaroo_pin.jsonutil import jsonable

__all__ = ["SweepError", "canonical", "params_key", "digest", "grid", "describe"]


class SweepError(KangarooError):
    """A sweep cannot be run as asked (unknown task, bad parameters, unusable store or scheduler)."""


def canonical(value: Any) -> Any:
    """``value`` with every number as a float (booleans kept), lists and dicts recursively: equal values, one key."""
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return value
    if isinstance(value, (int, float)):
        return float(value)
    if isinstance(value, dict):
        return {str(k): canonical(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [canonical(v) for v in value]
    return value


def digest(data: Any, n_hex: int = 16) -> str:
    """The first ``n_hex`` hex digits of SHA-256 over ``data`` as canonical JSON (sorted keys, numbers as floats)."""
    blob = json.dumps(canonical(jsonable(data)), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode("utf-8")).hexdigest()[:n_hex]


def params_key(params: dict[str, Any], task_name: str = "") -> str:
    """Stable 16-hex-digit key of (task_name, params): same params (any key order; ``1`` and ``1.0`` alike) give the
    same key."""
    return digest({"task": task_name, "params": params})


def grid(**axes: Iterable[Any]) -> list[dict[str, Any]]:
    """Cartesian product of parameter values: ``grid(a=[1, 2], b=[0.1])`` -> [{a: 1, b: 0.1}, {a: 2, b: 0.1}]."""
    names = list(axes)
    values = [list(v) for v in axes.values()]
    for n, v in zip(names, values):
        if not v:
            raise SweepError(f"parameter {n!r} has no values")
    return [dict(zip(names, combo)) for combo in itertools.product(*values)]


def describe(params: dict[str, Any]) -> str:
    """``seed=3, x=1.0``: an item's parameters, for messages."""
    return ", ".join(f"{k}={v}" for k, v in params.items()) or "(none)"
