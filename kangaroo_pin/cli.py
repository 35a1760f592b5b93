"""The ``kangaroo`` command line: ``kangaroo <noun> <verb> [options]``.

Degrees at the CLI, radians inside. Every command that prints figures takes ``--json``.
Each noun lives in its own module under ``kangaroo_pin.commands`` with a ``register(subparsers)`` function;
add a noun by adding its module name to ``COMMAND_MODULES``.
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
from typing import NoReturn

from kangaroo_pin import __version__, interrupts
from kangaroo_pin.commands._common import begin_command
from kangaroo_pin.errors import KangarooError
from kangaroo_pin.interrupts import Terminated

COMMAND_MODULES: list[str] = [
    "kangaroo_pin.commands.model",
    "kangaroo_pin.commands.rslip",
    "kangaroo_pin.commands.database",
    "kangaroo_pin.commands.sim",
    "kangaroo_pin.commands.run",
    "kangaroo_pin.commands.robot_sim",
    "kangaroo_pin.commands.config",
    "kangaroo_pin.commands.viz",
    "kangaroo_pin.commands.estimate",
    "kangaroo_pin.commands.export",
    "kangaroo_pin.commands.compare",
    "kangaroo_pin.commands.sweep",
]


class _Parser(argparse.ArgumentParser):
    """argparse's parser, with its errors on one line (the usage is one ``--help`` away)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="kangaroo", description=__doc__.splitlines()[0])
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
    """Run one command; the exit status: 0 done, 1 the work failed, 2 bad input (the message says what is
    valid), 130 Ctrl-C, 143 SIGTERM (a run's log is closed as ``interrupted`` and its path printed)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version (0) or a usage error (2, already printed on one line)
        return int(exc.code or 0) if not isinstance(exc.code, str) else 2
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    begin_command(args)  # --json output names its schema after the command
    try:
        with interrupts.install():  # Ctrl-C and SIGTERM close a run's log as interrupted (kangaroo_pin.interrupts)
            return int(args.func(args) or 0)
    except KangarooError as exc:
        print(f"kangaroo: error: {exc}", file=sys.stderr)
        return int(getattr(exc, "exit_code", 2))
    except KeyboardInterrupt as exc:
        signum = exc.signum if isinstance(exc, Terminated) else signal.SIGINT
        print(f"kangaroo: interrupted ({signal.Signals(signum).name})", file=sys.stderr)
        return 128 + int(signum)
    except BrokenPipeError:  # the reader of stdout went away (`kangaroo ... | head`): nothing more to say
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # Python's own flush at exit must not fail again
        return 1
    except MemoryError:
        print(
            "kangaroo: error: out of memory; ask for less (a shorter run, fewer frames, a lower --dpi)", file=sys.stderr
        )
        return 1
    except OSError as exc:  # the environment refused (a full disk, a permission): not a bug of the command
        print(f"kangaroo: error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
