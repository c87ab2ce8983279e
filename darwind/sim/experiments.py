"""`darwind experiment NAME [--quick] [-o DIR]`: the paper's experiments on the physics robot.

Each runs the CPG (darwind.cpg.Cpg) against darwind.sim.physics.body.PhysicsBody in process, in
lockstep (one 8 ms cycle: read both FSR boards, step the CPG with the foot loads, encode its 12
leg targets with the daemon's darwind.robot.convert.ServoMap, step the physics 8 ms): the real
stack minus the wire. Each writes NAME.csv and NAME.png (matplotlib, imported when plotting)
into the output directory and prints what it found. Ground truth (torso position, heading,
uprightness) measures the walk; "fell" is the torso tilted past 60 degrees.

- compass: forward speed and step length against A_compass 0..14, Table 1 parameters (or
  --preset table2), with and without phase regulation (the paper's Fig. 7);
- turn: angular velocity against A_turn 0..7 at A_compass 8, without phase regulation, and a
  top-down plot of the paths (Figs. 8-9).
Walks that fall are marked: their speed is the fall's, not a gait's.
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import time
from dataclasses import asdict, dataclass, fields
from typing import Any, Callable, Sequence

CYCLE_S = 0.008
SETTLE_S = 1.0
FALLEN_UPRIGHT = 0.5


@dataclass(frozen=True, slots=True)
class Walk:
    """One walk's outcome, from the physics body's ground truth."""

    a_compass: float
    a_turn: float
    regulation: bool
    seconds: float
    forward_m: float
    speed_m_s: float
    step_length_m: float
    yaw_rate_deg_s: float
    fell_at_s: float | None


def walk(params: dict[str, Any], seconds: float,
         path: list[tuple[float, float]] | None = None) -> Walk:
    """Stand, start the CPG, walk `seconds` (or until the fall); the torso path into `path`."""
    from darwind.cpg import Cpg
    from darwind.robot.convert import ServoMap
    from darwind.robot.joints import CPG_TARGET_JOINTS, JOINTS, LEFT, RIGHT
    from darwind.sim.physics.body import PhysicsBody, standing_pose

    cpg = Cpg(params)
    pose = standing_pose(cpg)
    body = PhysicsBody(pose=pose)
    goals = body.counts_for(pose)
    gains, torque = [32] * len(JOINTS), [True] * len(JOINTS)
    for _ in range(round(SETTLE_S / CYCLE_S)):
        body.step(CYCLE_S, goals, gains, torque)
    legs = ServoMap(CPG_TARGET_JOINTS, {})
    slots = [j.id - 1 for j in CPG_TARGET_JOINTS]
    x0, y0, _ = body.truth_torso_position()
    yaw = body.truth_yaw()
    turned = 0.0
    cpg.start()
    fell_at, t = None, 0.0
    for _ in range(round(seconds / CYCLE_S)):
        left = sum(body.fsr(LEFT).cells) / 1000.0
        right = sum(body.fsr(RIGHT).cells) / 1000.0
        legs.encode(cpg.step(CYCLE_S, left, right).targets)
        for slot, goal in zip(slots, legs.goals):
            goals[slot] = goal
        body.step(CYCLE_S, goals, gains, torque)
        t += CYCLE_S
        now = body.truth_yaw()
        turned += math.remainder(now - yaw, 2 * math.pi)
        yaw = now
        x, y, _ = body.truth_torso_position()
        if path is not None:
            path.append((x - x0, y - y0))
        if body.truth_upright() < FALLEN_UPRIGHT:
            fell_at = t
            break
    x, y, _ = body.truth_torso_position()
    forward = x - x0
    speed = forward / t
    period = 2 * math.pi / float(params["omega"])
    return Walk(float(params["A_compass"]), float(params["A_turn"]), bool(params["regulation"]),
                t, forward, speed, speed * period / 2.0, math.degrees(turned) / t, fell_at)


def _write_csv(path: str, rows: Sequence[Walk]) -> None:
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=[fl.name for fl in fields(Walk)])
        writer.writeheader()
        for row in rows:
            writer.writerow(asdict(row))


def compass(args: argparse.Namespace) -> list[str]:
    """Speed and step length vs A_compass, Table 1, phase regulation on and off."""
    from darwind.cpg import load_preset
    values = (0, 4, 8, 12) if args.quick else tuple(range(15))
    seconds = 6.0 if args.quick else 20.0
    rows = [walk(dict(load_preset(args.preset), A_compass=float(a), regulation=reg), seconds)
            for reg in (False, True) for a in values]
    _write_csv(os.path.join(args.output, "experiment-compass.csv"), rows)
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    for reg, style in ((False, "o-"), (True, "s--")):
        sel = [r for r in rows if r.regulation == reg]
        label = f"phase regulation {'on' if reg else 'off'}"
        ax1.plot([r.a_compass for r in sel], [r.speed_m_s * 100 for r in sel], style, label=label)
        ax2.plot([r.a_compass for r in sel], [r.step_length_m * 100 for r in sel], style,
                 label=label)
        for r in sel:
            if r.fell_at_s is not None:
                ax1.annotate("fell", (r.a_compass, r.speed_m_s * 100), fontsize=7, color="red")
    ax1.set(xlabel="A_compass (deg)", ylabel="forward speed (cm/s)",
            title=f"{args.preset}, {seconds:g} s walks (physics)")
    ax2.set(xlabel="A_compass (deg)", ylabel="step length (cm)", title="step length")
    for ax in (ax1, ax2):
        ax.grid(True, alpha=0.3)
        ax.legend()
    fig.tight_layout()
    png = os.path.join(args.output, "experiment-compass.png")
    fig.savefig(png, dpi=100)
    plt.close(fig)
    lines = [f"A_compass {r.a_compass:4.0f} regulation {'on ' if r.regulation else 'off'}: "
             f"{r.speed_m_s * 100:+6.2f} cm/s, step {r.step_length_m * 100:+5.2f} cm, "
             + (f"fell at {r.fell_at_s:.2f} s" if r.fell_at_s is not None else "did not fall")
             for r in rows]
    return lines


def turn(args: argparse.Namespace) -> list[str]:
    """Angular velocity vs A_turn at A_compass 8, Table 1, phase regulation off; paths."""
    from darwind.cpg import load_preset
    values = (0, 2, 4, 6) if args.quick else tuple(range(8))
    seconds = 6.0 if args.quick else 20.0
    rows, paths = [], []
    for a in values:
        path: list[tuple[float, float]] = []
        rows.append(walk(dict(load_preset(args.preset), A_compass=8.0, A_turn=float(a),
                              regulation=False), seconds, path))
        paths.append(path)
    _write_csv(os.path.join(args.output, "experiment-turn.csv"), rows)
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    ax1.plot([r.a_turn for r in rows], [r.yaw_rate_deg_s for r in rows], "o-")
    ax1.set(xlabel="A_turn (deg)", ylabel="angular velocity (deg/s)",
            title=f"{args.preset}, A_compass 8, regulation off, {seconds:g} s")
    for r, path in zip(rows, paths):
        ax2.plot([p[0] for p in path], [p[1] for p in path],
                 label=f"A_turn {r.a_turn:g}" + (" (fell)" if r.fell_at_s is not None else ""))
    ax2.set(xlabel="x (m)", ylabel="y (m)", title="torso paths, top view", aspect="equal")
    for ax in (ax1, ax2):
        ax.grid(True, alpha=0.3)
    ax2.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(os.path.join(args.output, "experiment-turn.png"), dpi=100)
    plt.close(fig)
    return [f"A_turn {r.a_turn:3.0f}: {r.yaw_rate_deg_s:+6.2f} deg/s, forward "
            f"{r.forward_m:+.3f} m, "
            + (f"fell at {r.fell_at_s:.2f} s" if r.fell_at_s is not None else "did not fall")
            for r in rows]


EXPERIMENTS: dict[str, Callable[[argparse.Namespace], list[str]]] = {
    "compass": compass, "turn": turn}


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `experiment` subcommand."""
    parser = subparsers.add_parser(
        "experiment", help="run one of the paper's experiments on the physics robot",
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("name", choices=sorted(EXPERIMENTS))
    parser.add_argument("--quick", action="store_true",
                        help="fewer settings and 6 s walks instead of 20 s")
    parser.add_argument("--preset", default="table1", choices=("table1", "table2"),
                        help="the paper's parameter table (default table1, as the paper)")
    parser.add_argument("-o", "--output", default=".", metavar="DIR",
                        help="directory for NAME.csv and NAME.png (default .)")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the experiment; 0 when done, 2 without the [sim] extra."""
    from darwind.sim import physics
    if not physics.available():
        print(f"darwind experiment: needs MuJoCo: {physics.INSTALL_HINT}")
        return 2
    os.makedirs(args.output, exist_ok=True)
    start = time.perf_counter()
    for line in EXPERIMENTS[args.name](args):
        print(line)
    print(f"wrote experiment-{args.name}.csv and .png in {args.output} "
          f"({time.perf_counter() - start:.0f} s)")
    return 0
