"""Every command's ``--json``, run on small inputs, checked against the key convention of docs/cli.md:

* stdout is one JSON object and nothing else, its first key ``schema`` = ``kangaroo.<noun>[.<verb>]/2``;
* a file's path is under a ``*_path`` key, a list of files ``*_paths``, a folder ``*_dir``;
* a time is in seconds under ``*_s`` (no ``*_ms`` / ``*_us``); a count is an integer under ``n_*`` (counts per
  category in a ``n_*_by_*`` mapping); no failure is ``null``;
* none of the keys the convention renamed is left.

Stored records embedded as they are (the run summary, a log's ``summary_json``; per-stride rows; sweep records; config
values) keep the log format's names (docs/runlog.md) and are not walked.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import pytest

from kangaroo_pin.cli import main
from kangaroo_pin.runlog import read_run_log

SCHEMA_RE = re.compile(r"^kangaroo\.[a-z_]+(\.[a-z_]+)?/2$")
RECORDS = frozenset({"per_stride", "summaries", "results", "config_differences", "params", "fixed_points"})
"""Keys whose values are stored records or data rows, not the command's own keys."""
NOT_COUNTS = frozenset({"seed", "index", "idx_q", "idx_v"})
"""Integer keys that are not counts (identifiers and indices)."""
UNIT_SUFFIXES = ("_bytes", "_s", "_m", "_deg", "_rad")
RENAMED = frozenset(
    {
        "html", "frames", "log", "plots", "figures", "figure", "runs", "mcap", "messages", "topics", "out",
        "conditions", "status_counts", "urdf", "nq", "nv", "dt_ms", "contact_steps", "slip_steps", "store", "file",
        "rows", "from_log", "ticks", "scored_ticks", "health_ticks", "refusals", "reinitialisations", "out_path",
        "n_points", "n_stable", "skipped_cached", "ran_now", "stale_rerun", "stale_reused", "stale_reasons",
    }
)  # fmt: skip
"""The keys of schema 1 that schema 2 renamed (docs/cli.md lists old -> new; the sweep summary's ``items``, ``ok``,
``failed`` and ``errors`` are caught as counts: ``rslip stride``'s ``ok`` is a yes/no)."""


def _is_path(value: Any, roots: tuple[str, ...]) -> bool:
    return isinstance(value, str) and (value.startswith(roots) or (value.startswith("/") and Path(value).exists()))


def violations(obj: dict[str, Any], roots: tuple[str, ...], exempt: frozenset[str] = frozenset()) -> list[str]:
    """What in ``obj`` breaks the convention, as ``key: why`` lines ([] if nothing)."""
    bad: list[str] = []

    def walk(d: dict[str, Any], where: str, counts_map: bool) -> None:
        for key, value in d.items():
            at = f"{where}{key}"
            if key in RECORDS or (where == "" and key in exempt):
                continue
            if counts_map:  # a n_*_by_* mapping: category -> count
                if not (isinstance(value, int) and not isinstance(value, bool)):
                    bad.append(f"{at}: a n_*_by_* mapping holds counts, not {value!r}")
                continue
            if key in RENAMED:
                bad.append(f"{at}: a schema-1 key (renamed in schema 2)")
            if key.endswith(("_ms", "_us")):
                bad.append(f"{at}: times are in seconds (*_s)")
            if re.search(r"time|duration|elapsed", key) and not key.endswith(("_s", "_factor")):
                bad.append(f"{at}: a time must be in seconds under *_s")
            if _is_path(value, roots) and not key.endswith(("_path", "_dir")):
                bad.append(f"{at}: a file's path goes under *_path (a folder's *_dir)")
            if isinstance(value, list) and value and all(_is_path(v, roots) for v in value):
                if not key.endswith(("_paths", "_dirs")):
                    bad.append(f"{at}: a list of files goes under *_paths")
            if isinstance(value, int) and not isinstance(value, bool):
                if not key.startswith("n_") and key not in NOT_COUNTS and not key.endswith(UNIT_SUFFIXES):
                    bad.append(f"{at}: a count goes under n_* (got {value})")
            if isinstance(value, dict):
                walk(value, at + ".", counts_map=key.startswith("n_") and "_by_" in key)
            elif isinstance(value, list):
                for i, item in enumerate(value):
                    if isinstance(item, dict):
                        walk(item, f"{at}[{i}].", counts_map=False)

    walk(obj, "", counts_map=False)
    return bad


def _json(capsys: pytest.CaptureFixture[str], argv: list[str], status: int = 0) -> dict[str, Any]:
    code = main(argv)
    out = capsys.readouterr().out
    assert code == status, f"kangaroo {' '.join(argv)} exited {code}"
    obj = json.loads(out)  # the whole of stdout is one JSON object: anything else printed there fails here
    assert isinstance(obj, dict)
    return obj


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Two one-stride runs (the second from the first's log) and a sweep store, made once for the module."""
    root = tmp_path_factory.mktemp("json")
    a, b = root / "a", root / "b"
    assert main(["run", "--strides", "1", "--out", str(a), "--no-plots"]) == 0
    assert main(["run", "--from-log", str(a), "--out", str(b), "--no-plots"]) == 0
    return {"root": root, "a": a, "b": b}


def _cases(root: Path, a: Path, b: Path) -> list[tuple[list[str], str]]:
    t = str(root)
    return [
        (["run", "--strides", "1", "--out", f"{t}/c", "--json"], "kangaroo.run/2"),
        (["run", "--from-log", str(a), "--out", f"{t}/d", "--no-plots", "--json"], "kangaroo.run/2"),
        (["replay", str(a), "--html", f"{t}/a.html", "--fps", "5", "--json"], "kangaroo.replay/2"),
        (["plot", str(a), "--out", f"{t}/fig", "--dpi", "30", "--json"], "kangaroo.plot/2"),
        (["estimate", str(a), "--json"], "kangaroo.estimate/2"),
        (["export", str(a), "--mcap", f"{t}/a.mcap", "--json"], "kangaroo.export/2"),
        (["compare", str(a), str(b), "--out", f"{t}/cmp.png", "--dpi", "30", "--json"], "kangaroo.compare/2"),
        (["model", "--json"], "kangaroo.model/2"),
        (["model", "show", "--json"], "kangaroo.model.show/2"),
        (["rslip", "stride", "--json"], "kangaroo.rslip.stride/2"),
        (["rslip", "fixed-points", "--beta", "58", "--json"], "kangaroo.rslip.fixed_points/2"),
        (
            ["rslip", "map", "--speeds", "1.5", "--n-betas", "3", "--out", f"{t}/fig3.png", "--json"],
            "kangaroo.rslip.map/2",
        ),
        (["database", "show", "--json"], "kangaroo.database.show/2"),
        (
            ["database", "build", "--speeds", "1.5", "1.5", "0.1", "--alphas", "44", "44", "1", "--betas", "58", "58"]
            + ["1", "--workers", "1", "--out", f"{t}/db.npz", "--json"],
            "kangaroo.database.build/2",
        ),
        (["sim", "drop", "--duration", "0.05", "--json"], "kangaroo.sim.drop/2"),
        (["sim", "stance", "--json"], "kangaroo.sim.stance/2"),
        (["sweep", "check", "--param", "x=1,2", "--workers", "0", "--store", f"{t}/s", "--json"], "kangaroo.sweep/2"),
        (["sweep", "export", f"{t}/s", "--csv", "--json"], "kangaroo.sweep/2"),
    ]


def test_every_json_output_follows_the_convention(runs: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    root, a, b = runs["root"], runs["a"], runs["b"]
    summary_keys = frozenset((read_run_log(a, channels=False).summary or {}).keys())
    roots = (str(root), str(Path.cwd()))
    problems: dict[str, list[str]] = {}
    for argv, schema in _cases(root, a, b):
        out = _json(capsys, argv)
        assert next(iter(out)) == "schema" and out["schema"] == schema and SCHEMA_RE.match(schema), argv
        bad = violations(out, roots, exempt=summary_keys if argv[0] == "run" else frozenset())
        if bad:
            problems[" ".join(argv[:2])] = bad
        if "failure_cause" in out:
            assert out["failure_cause"] is None  # none of these runs fails
    assert not problems, json.dumps(problems, indent=1)


def test_the_checker_catches_each_kind_of_offence(tmp_path: Path) -> None:
    f = tmp_path / "x.png"
    f.touch()
    roots = (str(tmp_path),)
    assert violations({"schema": "kangaroo.x/2", "figure_path": str(f), "n_frames": 3, "t_s": 0.1}, roots) == []
    found = violations(
        {"figure": str(f), "plots": [str(f)], "frames": 3, "dt_ms": 0.5, "build_time": 1.0, "n_x_by_y": {"a": "b"}},
        roots,
    )
    keys = sorted(line.split(":")[0] for line in found)
    # figure, plots and frames: renamed, and a path / paths / a count; dt_ms: renamed, and not seconds; build_time;
    # the mapping's entry that is not a count
    assert keys == [
        "build_time",
        "dt_ms",
        "dt_ms",
        "figure",
        "figure",
        "frames",
        "frames",
        "n_x_by_y.a",
        "plots",
        "plots",
    ]
