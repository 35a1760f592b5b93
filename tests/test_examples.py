"""Every script in examples/ runs headless with a small size and exits 0.

Scripts listed in EXAMPLES run with their small arguments; any other ``examples/*.py`` runs with
``--duration 0.2`` (so a new example is tested as soon as it is added). A script whose dependency module is
not importable yet is skipped with the reason.
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES_DIR = Path(__file__).resolve().parent.parent / "examples"
DEFAULT_ARGS = ["--duration", "0.2"]

# script -> (arguments, modules it needs, output files relative to --out / cwd it must write)
EXAMPLES: dict[str, tuple[list[str], tuple[str, ...], tuple[str, ...]]] = {
    "load_model.py": (["--samples", "5"], ("kangaroo_pin.model",), ()),
    "rslip_stride.py": (
        ["--speed", "1.5", "--alpha-deg", "30", "--beta-deg", "60", "--plot", "{out}/stride.png"],
        ("kangaroo_pin.rslip.stride",),
        ("stride.png",),
    ),
    "replay.py": (
        ["--duration", "0.4", "--fps", "20", "--out", "{out}"],
        ("kangaroo_pin.viz",),
        ("log.h5", "replay.html", "figures/pitch.png"),
    ),
    "closed_loop_run.py": (DEFAULT_ARGS, ("kangaroo_pin.control",), ()),
}


def _scripts() -> list[str]:
    found = sorted(p.name for p in EXAMPLES_DIR.glob("*.py"))
    return found


def _importable(mod: str) -> bool:
    try:
        return importlib.util.find_spec(mod) is not None
    except (ImportError, ValueError):
        return False


def test_the_promised_examples_exist() -> None:
    assert {"load_model.py", "rslip_stride.py", "replay.py"} <= set(_scripts())


@pytest.mark.parametrize("script", _scripts())
def test_example_runs(script: str, tmp_path: Path) -> None:
    args, needs, outputs = EXAMPLES.get(script, (DEFAULT_ARGS, (), ()))
    missing = [mod for mod in needs if not _importable(mod)]
    assert not missing, f"{script} needs {missing}: install the test extra"
    argv = [a.replace("{out}", str(tmp_path)) for a in args]
    res = subprocess.run(
        [sys.executable, str(EXAMPLES_DIR / script), *argv],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
        env={**__import__("os").environ, "MPLBACKEND": "Agg"},
    )
    assert res.returncode == 0, f"{script} failed:\n{res.stdout[-2000:]}\n{res.stderr[-4000:]}"
    for rel in outputs:
        assert (tmp_path / rel).is_file(), f"{script} did not write {rel}"
