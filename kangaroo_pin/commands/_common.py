"""Helpers shared by the CLI commands: JSON output, degree/radian edges, progress bars, error exits."""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Iterable, Iterator
from typing import Any, TypeVar

import numpy as np
from tqdm import tqdm

from kangaroo_pin.jsonutil import jsonable

T = TypeVar("T")


def print_json(obj: dict[str, Any]) -> None:
    """Print one JSON object (keys carry their unit, e.g. ``stance_time_s``) on stdout."""
    print(json.dumps(jsonable(obj), indent=2, sort_keys=False))


def add_json_flag(parser: Any) -> None:
    parser.add_argument("--json", action="store_true", help="print the figures as one JSON object")


def progress(iterable: Iterable[T], *, total: int | None = None, desc: str = "", enabled: bool = True) -> Iterator[T]:
    """A tqdm progress bar on stderr (so ``--json`` output on stdout stays clean)."""
    if not enabled:
        yield from iterable
        return
    yield from tqdm(iterable, total=total, desc=desc, file=sys.stderr, dynamic_ncols=True, leave=False)


def deg(x_rad: float) -> float:
    return math.degrees(x_rad)


def rad(x_deg: float) -> float:
    return math.radians(x_deg)


def print_table(rows: list[dict[str, Any]], columns: list[str] | None = None, floatfmt: str = ".4g") -> None:
    """Print rows of dicts as an aligned text table."""
    if not rows:
        print("(no rows)")
        return
    cols = columns or list(rows[0].keys())

    def fmt(v: Any) -> str:
        if isinstance(v, (float, np.floating)):
            return format(float(v), floatfmt)
        return str(v)

    cells = [[fmt(r.get(c, "")) for c in cols] for r in rows]
    widths = [max(len(c), *(len(row[i]) for row in cells)) for i, c in enumerate(cols)]
    print("  ".join(c.rjust(w) for c, w in zip(cols, widths)))
    for row in cells:
        print("  ".join(v.rjust(w) for v, w in zip(row, widths)))
