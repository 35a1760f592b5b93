"""Guards on the test suite itself: on a fresh clone, the README's test command (`pip install -e ".[test,sweep]"`,
then `pytest`) runs every test module: none may skip for a package the extras do not install, and every package a
test imports is declared. Also: the scripts under benchmarks/ print their help and change nothing."""

from __future__ import annotations

import ast
import hashlib
import importlib.metadata as md
import re
import subprocess
import sys
from pathlib import Path

import pytest
import tomllib

ROOT = Path(__file__).resolve().parent.parent
TESTS = sorted((ROOT / "tests").glob("test_*.py"))
FIRST_PARTY = {"kangaroo_pin", "control", "estimation", "tests", "conftest", "_results"} | {
    p.stem
    for p in Path(__file__).parent.glob("*.py")  # a test may import a sibling: a test module or a helper of tests/
}


def _declared() -> set[str]:
    """Distribution names (normalised) in the dependencies and the test and sweep extras."""
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    reqs = (
        project["dependencies"] + project["optional-dependencies"]["test"] + project["optional-dependencies"]["sweep"]
    )
    return {_norm(re.split(r"[<>=!~;\[ ]", r, maxsplit=1)[0]) for r in reqs}


def _installed_by(declared: set[str]) -> set[str]:
    """``declared`` and, recursively, what those distributions require (without their own extras): what the README's
    install command brings."""
    out, todo = set(), list(declared)
    while todo:
        name = todo.pop()
        if name in out:
            continue
        out.add(name)
        try:
            reqs = md.requires(name) or []
        except md.PackageNotFoundError:
            continue
        todo += [_norm(re.split(r"[<>=!~;\[ (]", r, maxsplit=1)[0]) for r in reqs if "extra ==" not in r]
    return out


IMPORT_NAMES = {"pinocchio": "pin", "example_robot_data": "example-robot-data-loaders"}
"""Import names whose distribution does not record them (installed without a top-level list)."""


def _norm(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return names


def test_every_package_a_test_imports_is_declared() -> None:
    declared = _installed_by(_declared())
    providers = md.packages_distributions()
    undeclared = {}
    for path in TESTS:
        for name in sorted(_imports(path) - FIRST_PARTY):
            if name in sys.stdlib_module_names:
                continue
            dists = {_norm(d) for d in providers.get(name, [])} | (
                {IMPORT_NAMES[name]} if name in IMPORT_NAMES else set()
            )
            if not dists & declared:
                undeclared.setdefault(path.name, []).append(f"{name} ({', '.join(sorted(dists)) or 'not installed'})")
    assert not undeclared, f"imported by tests but not in pyproject's dependencies or test/sweep extras: {undeclared}"


def test_no_test_module_skips_itself_for_a_missing_package() -> None:
    offenders = []
    for path in TESTS:
        text = path.read_text()
        if path.name != Path(__file__).name and ("importorskip" in text or "allow_module_level" in text):
            offenders.append(path.name)
    assert not offenders, f"these modules can skip on a fresh clone instead of running: {offenders}"


def test_every_test_module_collects_without_skipping() -> None:
    """What a fresh clone runs: collection alone, in a subprocess; a skipped or failing module shows here."""
    proc = subprocess.run(
        [sys.executable, "-m", "pytest", "--collect-only", "-q", "-p", "no:cacheprovider", str(ROOT / "tests")],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    collected = {line.split("::")[0].rsplit("/", 1)[-1] for line in proc.stdout.splitlines() if "::" in line}
    missing = sorted(p.name for p in TESTS if p.name not in collected)
    assert not missing, f"modules that collected no test: {missing}\n{proc.stdout[-2000:]}"
    assert "skipped" not in proc.stdout.splitlines()[-1], proc.stdout[-2000:]


SCRIPTS = sorted(p for p in (ROOT / "benchmarks").glob("*.py") if not p.name.startswith("_"))


def _fingerprint() -> dict[str, str]:
    """Hashes of what the scripts write: README.md and benchmarks/results/*."""
    files = [ROOT / "README.md", *sorted((ROOT / "benchmarks" / "results").glob("*"))]
    return {str(p): hashlib.sha256(p.read_bytes()).hexdigest() for p in files if p.is_file()}


@pytest.mark.parametrize("script", SCRIPTS, ids=[p.name for p in SCRIPTS])
def test_scripts_print_help_and_change_nothing(script: Path, tmp_path: Path) -> None:
    before = _fingerprint()
    proc = subprocess.run(
        [sys.executable, str(script), "--help"], capture_output=True, text=True, cwd=tmp_path, timeout=120
    )
    assert proc.returncode == 0 and "usage:" in proc.stdout, proc.stdout + proc.stderr
    assert _fingerprint() == before, f"{script.name} --help changed committed files"
    assert not list(tmp_path.iterdir()), f"{script.name} --help wrote files"
