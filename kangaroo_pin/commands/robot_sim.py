"""``kangaroo robot-sim``: the simulation served as the robot's I/O board over UDP (the wire protocol of
docs/hardware.md), paced to the wall clock, with an impaired link (latency, jitter, loss).

The stack drives it with ``kangaroo run --backend udp://HOST:PORT``; each reset carries the experiment, so the plant
is the one the runner asks for. It prints ``robot-sim: serving on udp://HOST:PORT`` once it listens, and one line
per finished episode on stderr.
"""

from __future__ import annotations

import argparse
import sys

from kangaroo_pin.commands._common import add_json_flag, bounded, print_json


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "robot-sim",
        help="serve the simulated robot over UDP (the robot's wire protocol), paced to the wall clock",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n"
        "  kangaroo robot-sim --port 9750 --latency-ms 1 --loss 0.01 &\n"
        "  kangaroo run --backend udp://127.0.0.1:9750 --strides 20\n",
    )
    p.add_argument("--port", type=bounded(int, 0, 65535), required=True, help="UDP port (0: a free one, printed)")
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default loopback only)")
    p.add_argument(
        "--latency-ms", type=bounded(float, 0.0, 1000.0, "ms"), default=0.0, help="one-way delay of each packet [ms]"
    )
    p.add_argument(
        "--jitter-ms",
        type=bounded(float, 0.0, 1000.0, "ms"),
        default=0.0,
        help="a further uniform random delay in [0, J] per packet [ms]",
    )
    p.add_argument(
        "--loss", type=bounded(float, 0.0, 1.0), default=0.0, help="probability a sensor or command packet is lost"
    )
    p.add_argument("--link-seed", type=bounded(int, 0, 2**32 - 1), default=0, help="seed of the link's draws")
    p.add_argument(
        "--episodes", type=bounded(int, 1, 10**9), default=None, help="exit after this many episodes (default: never)"
    )
    p.add_argument("--urdf", default=None, metavar="FILE", help="robot description for the plant")
    p.add_argument(
        "--lockstep",
        action="store_true",
        help="simulation only, for tests on a loaded machine: step when the stack has answered the last sensor packet "
        "(or after 20 ms), not on the wall clock, playing the command --lockstep-delay-ticks back (pair with the "
        "runner's lock-step)",
    )
    p.add_argument(
        "--lockstep-delay-ticks",
        type=bounded(int, 0, 100),
        default=2,
        help="in lock-step, the sample-to-command delay in ticks (default 2: a 2 ms loop with 1 ms latency)",
    )
    p.add_argument(
        "--homing-sensors",
        action="store_true",
        help="simulate the hall sensors and the tail's photo interrupter, and encoders that count from power-up "
        "offsets (drawn from --homing-seed): the stack must home (kangaroo run --home) before it runs",
    )
    p.add_argument(
        "--homing-seed", type=bounded(int, 0, 2**32 - 1), default=0, help="seed of the power-up joint angles"
    )
    p.add_argument(
        "--dead-sensor",
        action="append",
        default=[],
        choices=("hall_left", "hall_right", "tail_photo"),
        help="a homing switch that never triggers (repeatable; with --homing-sensors)",
    )
    add_json_flag(p)
    p.set_defaults(func=_serve)


def _serve(args: argparse.Namespace) -> int:
    # imported when the command runs: the experiment loads the simulator and the controller (about 2 s), and cli.py
    # imports every command module to build its parser
    import numpy as np

    from kangaroo_pin.experiment.robot_sim import LinkImpairment, RobotSimServer
    from kangaroo_pin.sim.homing_sensors import HomingSensorsConfig, random_encoder_offsets

    impairment = LinkImpairment(args.latency_ms * 1e-3, args.jitter_ms * 1e-3, args.loss, args.link_seed)
    homing = None
    if args.homing_sensors:
        offsets = random_encoder_offsets(np.random.default_rng(args.homing_seed))
        homing = HomingSensorsConfig(encoder_offsets_rad=offsets, dead=tuple(args.dead_sensor))
    server = RobotSimServer(
        args.port,
        args.host,
        impairment=impairment,
        urdf=args.urdf,
        log=sys.stderr,
        homing_sensors=homing,
        lockstep_delay_ticks=args.lockstep_delay_ticks if args.lockstep else None,
    )
    server.warm_up()  # the plants' compiled kernels, before the first reset waits on them
    print(f"robot-sim: serving on udp://{server.host}:{server.port}", flush=True)
    try:
        reports = server.serve(args.episodes)
    finally:
        server.close()
    if args.json:
        print_json({"episodes": [vars(r) for r in reports]})
    return 0
