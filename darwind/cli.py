"""`darwind` entry point: one subcommand per job, each registered by the module that owns it.

Every module listed in COMMAND_MODULES defines ``register(subparsers)``, which adds its
subcommand(s) and sets ``func`` on the parser; ``func(args)`` returns the exit code. Modules are
imported when the CLI starts, so they must import optional extras (OpenCV, MuJoCo, matplotlib)
inside ``func``, where a missing one becomes an error naming the extra to install.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys

from darwind import __version__
from darwind.sim import register_url_handler

COMMAND_MODULES = (
    "darwind.daemon",          # run
    "darwind.sim.cli",         # sim-bus
    "darwind.bus.cli",         # capture, replay
    "darwind.cpg.trace",       # cpg-trace
    "darwind.calibrate.cli",   # calibrate
    "darwind.feet",            # feet
    "darwind.motion.cli",      # motion
    "darwind.vision.cli",      # vision
    "darwind.telemetry.plot",  # plot
    "darwind.bench",           # bench
    "darwind.experiments",     # experiment
)


def build_parser() -> argparse.ArgumentParser:
    register_url_handler()   # every --port also takes dxlsim://, the simulated robot in process
    parser = argparse.ArgumentParser(prog="darwind", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"darwind {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
    )
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
