"""A run log's fields as named, united columns: units from the project's name suffixes, and channels as flat tables.

Every field of a log carries its unit (dataset attribute ``unit``; a vector of mixed units also ``column_units``)
and, for arrays, the names of its columns (``columns``: one list for a vector, one list per axis for a matrix).
The unit comes from the field name's suffix (the project's convention: ``pitch_rad``, ``t_s``, ``hip_torque_nm``)
unless the writer described the field itself (:meth:`kangaroo_pin.runlog.RunLogWriter.describe`).

>>> unit_from_name("pitch_rate_rad_per_s")
'rad/s'
>>> flat_columns("q", (8,), {"columns": ["x_m", "z_m", ...]})   # ['q_x_m', 'q_z_m', ...]
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

__all__ = ["UNIT_SUFFIXES", "unit_from_name", "flat_columns", "flat_table"]

UNIT_SUFFIXES: tuple[tuple[str, str], ...] = (
    ("_rad_per_s2", "rad/s^2"),
    ("_rad_per_s", "rad/s"),
    ("_m_per_s2", "m/s^2"),
    ("_m_per_s", "m/s"),
    ("_deg", "deg"),
    ("_rad", "rad"),
    ("_nm", "N m"),
    ("_ns", "N s"),
    ("_n", "N"),
    ("_j", "J"),
    ("_v", "V"),
    ("_a", "A"),
    ("_m", "m"),
    ("_s", "s"),
    ("volts", "V"),
    ("_percent", "%"),
)
"""(name suffix, unit) in the order they are tried (longest first where one suffix ends another)."""


def unit_from_name(name: str) -> str:
    """The unit a field's name says by its suffix (``""``: none, e.g. a count, a flag or a code)."""
    for suffix, unit in UNIT_SUFFIXES:
        if name.endswith(suffix):
            return unit
    return ""


def flat_columns(name: str, shape: Sequence[int], attrs: Mapping[str, Any]) -> list[str]:
    """The flat column names of field ``name`` of per-row ``shape``: the field's own name for a scalar, else
    ``name_<column>`` per element in C order, from the ``columns`` attribute (one list for a vector, one per axis)
    or the element's indices."""
    if not shape:
        return [name]
    columns = attrs.get("columns")
    if columns and len(shape) == 1 and isinstance(columns[0], str):
        per_axis: list[list[str]] = [list(columns)]
    elif columns and len(columns) == len(shape) and all(len(c) == n for c, n in zip(columns, shape)):
        per_axis = [list(c) for c in columns]
    else:
        per_axis = [[str(i) for i in range(n)] for n in shape]
    if [len(c) for c in per_axis] != list(shape):
        per_axis = [[str(i) for i in range(n)] for n in shape]
    return [f"{name}_{'_'.join(parts)}" for parts in itertools.product(*per_axis)]


def flat_table(
    fields: Mapping[str, np.ndarray], attrs: Mapping[str, Mapping[str, Any]] | None = None
) -> dict[str, np.ndarray]:
    """One channel's fields (time along axis 0) as flat 1-D columns (:func:`flat_columns` names), in field order."""
    attrs = attrs or {}
    out: dict[str, np.ndarray] = {}
    for name, values in fields.items():
        arr = np.asarray(values)
        shape = arr.shape[1:]
        names = flat_columns(name, shape, attrs.get(name, {}))
        flat = arr.reshape(len(arr), -1) if shape else arr.reshape(len(arr), 1)
        for i, col in enumerate(names):
            out[col] = flat[:, i]
    return out
