"""The ``kangaroo`` command line: ``kangaroo <noun> <verb> [options]``.

Degrees at the CLI, radians inside. Every command that prints figures takes ``--json``.
Each noun lives in its own module under ``kangaroo_pin.commands`` with a ``register(subparsers)`` function;
add a noun by adding its module name to ``COMMAND_MODULES``.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from kangaroo_pin.errors import KangarooError

COMMAND_MODULES: list[str] = [
    "kangaroo_pin.commands.model",
    "kangaroo_pin.commands.rslip",
    "kangaroo_pin.commands.database",
    "kangaroo_pin.commands.sim",
    "kangaroo_pin.commands.run",
    "kangaroo_pin.commands.config",
    "kangaroo_pin.commands.viz",
    "kangaroo_pin.commands.sweep",
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="kangaroo", description=__doc__.splitlines()[0])
    from kangaroo_pin import __version__

    parser.add_argument("--version", action="version", version=f"kangaroo-pin {__version__}")
    sub = parser.add_subparsers(dest="noun", metavar="<noun>")
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:  # a noun not built yet
            if exc.name == name:
                continue
            raise
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        if args.noun is None and "kangaroo_pin.commands.run" in sys.modules:
            # no arguments at all: the project's main job, a closed-loop run on the defaults
            args = parser.parse_args(["run"])
        else:
            parser.print_help()
            return 2
    try:
        return int(args.func(args) or 0)
    except KangarooError as exc:
        print(f"kangaroo: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
