"""The ground as data and back: a run log stores its terrain's definition (``provenance_json["terrain"]``), and the
plots and viewers rebuild the ground from it.

>>> terrain_definition(SumOfSinesGround(0.002, (17.0,), (0.3,)))   # {"type": "SumOfSinesGround", "amplitude_m": ...}
>>> terrain_from_definition(run.provenance.get("terrain"))          # the same ground, or None
"""

from __future__ import annotations

import dataclasses
from typing import Any

from kangaroo_pin.sim.terrain import FlatGround, SumOfSinesGround, SumOfSinesGround2D, Terrain

__all__ = ["terrain_definition", "terrain_from_definition"]


def terrain_definition(terrain: Terrain | None) -> dict[str, Any]:
    """The ground as data: its class and fields (``{"type": "FlatGround", "height": 0.0}``, the sines' amplitude,
    wavenumbers [rad/m], phases [rad], ramp and slope); a ground defined by a Python function says so."""
    if terrain is None:
        return {"type": "unknown"}
    out: dict[str, Any] = {"type": type(terrain).__name__}
    if dataclasses.is_dataclass(terrain):
        for f in dataclasses.fields(terrain):
            value = getattr(terrain, f.name)
            if callable(value):
                out[f.name] = f"a Python function ({getattr(value, '__qualname__', type(value).__name__)})"
            elif isinstance(value, tuple):
                out[f.name] = list(value)
            else:
                out[f.name] = value
    return out


def terrain_from_definition(definition: dict[str, Any] | None) -> Terrain | None:
    """The ground a :func:`terrain_definition` describes (flat ground, the sum of sines with its ramp and slope, or
    the 3-D model's sums of sines in x and y);
    None for a ground it cannot rebuild (a height function, an unknown class, no definition)."""
    if not definition:
        return None
    kind = definition.get("type")
    fields = {k: v for k, v in definition.items() if k not in ("type", "is_flat", "flat_height_m")}
    try:
        if kind == "FlatGround":
            return FlatGround(**fields)
        if kind == "SumOfSinesGround":
            for key in ("wavenumbers_per_m", "phases_rad"):
                fields[key] = tuple(fields.get(key, ()))
            return SumOfSinesGround(**fields)
        if kind == "SumOfSinesGround2D":
            for key in ("wavenumbers_x_per_m", "phases_x_rad", "wavenumbers_y_per_m", "phases_y_rad"):
                fields[key] = tuple(fields.get(key, ()))
            return SumOfSinesGround2D(**fields)
    except (TypeError, ValueError):
        return None
    return None
