"""`darwind experiment NAME|all [--quick] [--preset P] [--regulation on|off] [-o DIR]`: the
paper's experiments, run by the daemon as shipped on the physics robot.

Each experiment runs darwind.daemon.Daemon's own start-up and loop against the MuJoCo robot
behind the in-process simulated bus, in lockstep on a simulated clock (darwind.experiments.rig):
the loop's foot decoders, calibration, supervision, fall detection, behaviour and CPG are the
ones that run on the robot. It writes experiment-NAME.csv and experiment-NAME.png (matplotlib,
imported when plotting) into the output directory and prints what it found. Ground truth
(torso position, heading, uprightness) measures the walks; "fell" is the torso tilted past 60
degrees, and a walk that fell has the fall's numbers, not a gait's. Walks last 20 s of simulated
time (the paper's) after the daemon has stood the robot up from its crouch (3 s) and it has
stood still 1 s; --quick runs a coarser grid of shorter walks. `all` runs every one in turn
with its own preset: what regenerates docs/.

- compass: speed, step period and step length vs A_compass 0..14, regulation off and on
  (Figs. 7, 18);
- turn: angular velocity vs A_turn 0..7 at A_compass 8, and the paths (Figs. 8-9);
- slope: up 0..5 and down 0..-4 deg, regulation off and on (Fig. 19);
- regulation-range: the largest A_compass that walks without falling, off and on (Fig. 18);
- ball: following a ball with the head camera from three positions (4.4, Fig. 12);
- push: the largest trunk impulse survived, forward, backward, left, right, off and on;
- render: a strip of frames of a walk from the follow camera (walk-strip.png), and views of a
  walk with the ball and the head camera's frame (physics-walk.png);
- robot: the real robot's slopes (+4, -2.5 deg, off and on) with step period and length beside
  the paper's, and backward walks (5.3);
- sensitivity: each uncertain body parameter at the ends of its range against standing on a
  slope, walking, turning, walking backward and the slope walks (docs/physics-model.md);
- getup: pushed over forward and backward (10 seeds each), the daemon gets the robot up and it
  walks 5 s; a frame strip of one get-up (getup-strip.png, docs/motions.md).
- compare-zmp: the CPG (Table 3, open loop) against the ZMP walker (daemon.yaml gait.engine
  zmp) on the same body: work, computation per cycle, steps, FSR, COM and COP paths (4.5,
  Figs. 14-16, Table 3).
- touchdown: where the swing foot lands and which link puts it there: the CPG's rigid targets,
  the servos' sag and lag (and a diagnostic body with stiffer servos), the contact test, the
  regulation events (why regulated steps are short).
"""

from __future__ import annotations

import argparse
import logging
import time

from darwind.experiments import (ball, compare, compass, getup, push, regulation_range,
                                 render, robot, sensitivity, slope, touchdown, turn)
from darwind.experiments.harness import Experiment, Options

ALL = "all"

EXPERIMENTS: dict[str, Experiment] = {e.name: e for e in (
    compass.EXPERIMENT, turn.EXPERIMENT, slope.EXPERIMENT, regulation_range.EXPERIMENT,
    ball.EXPERIMENT, push.EXPERIMENT, render.EXPERIMENT, robot.EXPERIMENT,
    sensitivity.EXPERIMENT, getup.EXPERIMENT, compare.EXPERIMENT, touchdown.EXPERIMENT)}


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `experiment` subcommand."""
    parser = subparsers.add_parser(
        "experiment", help="run one of the paper's experiments on the physics robot",
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("name", choices=[*EXPERIMENTS, ALL],
                        help="; ".join(f"{e.name}: {e.summary}" for e in EXPERIMENTS.values())
                        + f"; {ALL}: every one in turn, each with its own preset")
    parser.add_argument("--quick", action="store_true",
                        help="a coarser grid of shorter walks (the full runs walk 20 s)")
    parser.add_argument("--preset", choices=("table1", "table2"),
                        help="the paper's parameter table (default: the paper's for the "
                             "experiment, table2 for ball, render, robot and getup, which "
                             "the paper did on the real robot, table1 for the others; "
                             "sensitivity sets its own per task)")
    parser.add_argument("--regulation", choices=("on", "off"),
                        help="phase regulation for the one-condition experiments (turn: off "
                             "unless given; ball, render: the preset's); the others run both")
    parser.add_argument("-o", "--output", default=".", metavar="DIR",
                        help="directory for the CSV and PNG (default .)")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the experiment (or all of them); 0 when done, 2 without the [sim] extra or with
    options `all` does not take."""
    from darwind.sim import physics
    if not physics.available():
        print(f"darwind experiment: needs MuJoCo: {physics.INSTALL_HINT}")
        return 2
    if args.name == ALL:
        if args.preset is not None or args.regulation is not None:
            print("darwind experiment all: runs each experiment with its own preset and "
                  "regulation, as published; give an experiment's NAME to choose them")
            return 2
        plans = [(e, Options(e.preset, args.output, e.published_regulation))
                 for e in EXPERIMENTS.values()]
    else:
        e = EXPERIMENTS[args.name]
        plans = [(e, Options(args.preset or e.preset, args.output,
                             None if args.regulation is None else args.regulation == "on"))]
    daemon_log = logging.getLogger("darwind")
    level = daemon_log.level
    if not getattr(args, "verbose", False):   # the results say when the daemon fell or stopped
        daemon_log.setLevel(logging.ERROR)
    try:
        _run_plans(plans, args.quick)
    finally:
        daemon_log.setLevel(level)
    return 0


def _run_plans(plans: list[tuple[Experiment, Options]], quick: bool) -> None:
    """Run each experiment with its options, printing its report and its run time."""
    tag = " --quick" if quick else ""
    begin = time.perf_counter()
    for experiment, options in plans:
        start = time.perf_counter()
        for line in experiment.run(experiment.quick if quick else experiment.full, options):
            print(line, flush=True)
        print(f"{experiment.name}{tag}: {time.perf_counter() - start:.0f} s", flush=True)
    if len(plans) > 1:
        print(f"{ALL}{tag}: {time.perf_counter() - begin:.0f} s")
