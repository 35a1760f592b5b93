"""Shared by the benchmark scripts: their command line, and writing a result dict to benchmarks/results/NAME.json."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"


def write_results(name: str, result: dict) -> dict:
    RESULTS.mkdir(parents=True, exist_ok=True)
    text = json.dumps(result, indent=2)
    (RESULTS / f"{name}.json").write_text(text)
    print(text)
    return result


def parse_cli(doc: str | None, argv: list[str] | None = None) -> argparse.Namespace:
    """The command line of a script that takes no options: ``--help`` prints its docstring and exits before anything
    runs or is written; anything else is a usage error (exit 2)."""
    parser = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    return parser.parse_args(argv)
