"""``kangaroo config``: experiment configs as TOML (or JSON).

``kangaroo config show RUN`` prints the config a run was made with (RUN: a run directory or its log.h5);
``kangaroo config defaults`` prints the default experiment, every field, as a starting point for
``kangaroo run --config FILE.toml``. Values are SI (radians, metres, seconds), as the fields' names say.
"""

from __future__ import annotations

import argparse
import sys

from kangaroo_pin.config_io import to_json, to_toml

HEADER = "kangaroo-pin experiment config (SI units: radians, metres, seconds); kangaroo run --config FILE.toml"


def _show(args: argparse.Namespace) -> int:
    # imported when the command runs: see kangaroo_pin.commands.run.experiment_config_from_args
    from kangaroo_pin.experiment.config import experiment_config_from_log_dict
    from kangaroo_pin.runlog import read_run_log

    run = read_run_log(args.run, channels=False)
    cfg, note = experiment_config_from_log_dict(run.config, run.format_version)
    if note:
        print(f"kangaroo config show: note: {note}", file=sys.stderr)
    if args.json:
        print(to_json(cfg))
    else:
        print(
            to_toml(
                cfg,
                header=f"{HEADER}\nfrom {run.path} (kangaroo-pin {run.software_version}, "
                f"log format {run.format_version})",
            ),
            end="",
        )
    return 0


def _defaults(args: argparse.Namespace) -> int:
    from kangaroo_pin.experiment import ExperimentConfig  # see _show

    print(
        to_json(ExperimentConfig()) if args.json else to_toml(ExperimentConfig(), header=HEADER),
        end="\n" if args.json else "",
    )
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "config",
        help="experiment configs: a run's config, or the defaults, as TOML or JSON",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n"
        "  kangaroo config show runs/closed-loop-20260101-120000\n"
        "  kangaroo config show runs/demo/log.h5 --json\n"
        "  kangaroo config defaults > exp.toml\n",
    )
    verbs = p.add_subparsers(dest="verb", metavar="<verb>", required=True)
    show = verbs.add_parser("show", help="print the config a run was made with")
    show.add_argument("run", help="a run directory (holding log.h5) or the .h5 log")
    show.add_argument("--json", action="store_true", help="print JSON instead of TOML")
    show.set_defaults(func=_show)
    defaults = verbs.add_parser("defaults", help="print the default experiment config (every field)")
    defaults.add_argument("--json", action="store_true", help="print JSON instead of TOML")
    defaults.set_defaults(func=_defaults)
