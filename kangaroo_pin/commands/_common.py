"""Helpers shared by the CLI commands: JSON output, degree/radian edges, progress bars, bounded arguments, error
exits."""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
from tqdm import tqdm

from kangaroo_pin.errors import KangarooError
from kangaroo_pin.interrupts import Terminated as Terminated  # re-exported: the commands' name for it
from kangaroo_pin.jsonutil import jsonable

T = TypeVar("T")


class CommandFailed(KangarooError):
    """The command's input was valid but its work failed (the CLI exits 1, not 2)."""

    exit_code = 1


def bounded(kind: type, low: float, high: float, unit: str = "", *, low_open: bool = False) -> Callable[[str], Any]:
    """An argparse ``type``: a finite ``kind`` (int or float) in [low, high] (``(low, high]`` with ``low_open``);
    the error names the valid range and the unit."""

    def parse(text: str) -> Any:
        lb = "(" if low_open else "["
        u = f" {unit}" if unit else ""
        what = "an integer" if kind is int else "a number"
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {what}; valid: {lb}{low}, {high}]{u}") from None
        ok = math.isfinite(value) and (value > low if low_open else value >= low) and value <= high
        if not ok:
            raise argparse.ArgumentTypeError(f"{text}{u} is outside the valid range {lb}{low}, {high}]{u}")
        return value

    parse.__name__ = kind.__name__  # argparse names the type in its messages
    return parse


def finite_float(text: str) -> float:
    """An argparse ``type``: a finite float (no nan / inf)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text} is not a finite number")
    return value


def check_writable_dir(directory: Path, what: str) -> None:
    """KangarooError unless a file can be created in ``directory`` (created if missing): checked before the work
    that would write there starts."""
    try:
        directory.mkdir(parents=True, exist_ok=True)
        probe = directory / f".kangaroo-write-check-{os.getpid()}"
        probe.touch(exist_ok=False)
        probe.unlink()
    except OSError as exc:
        raise KangarooError(f"cannot write the {what} to {directory}: {exc.strerror or exc}") from None


JSON_SCHEMA_VERSION: int = 2
"""The version in every ``--json`` object's ``schema`` key (``kangaroo.<noun>[.<verb>]/2``): 2 is the key
convention of docs/cli.md (``*_path`` / ``*_paths`` / ``*_dir`` for files and folders, ``*_s`` for times, ``n_*`` for
counts)."""
_json_schema: str = f"kangaroo/{JSON_SCHEMA_VERSION}"


def begin_command(args: argparse.Namespace) -> None:
    """Note the command being run (``args.noun``, ``args.verb``): :func:`print_json` names its schema after it."""
    global _json_schema
    parts = [p for p in (getattr(args, "noun", None), getattr(args, "verb", None)) if p]
    _json_schema = f"kangaroo.{'.'.join(str(p).replace('-', '_') for p in parts)}/{JSON_SCHEMA_VERSION}"


def print_json(obj: dict[str, Any]) -> None:
    """Print one JSON object on stdout, and nothing else there: keys carry their unit (``stance_time_s``), files
    ``*_path``, counts ``n_*``, no failure is ``null``, and the first key, ``schema``, names the command and the
    version of its output (``kangaroo.rslip.stride/2``; an object that has a ``schema`` keeps it). docs/cli.md."""
    out = {"schema": obj.get("schema", _json_schema), **{k: v for k, v in obj.items() if k != "schema"}}
    print(json.dumps(jsonable(out), indent=2, sort_keys=False))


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
