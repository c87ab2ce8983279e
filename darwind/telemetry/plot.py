"""`darwind plot FILE -o out.png`: a recorded walk at a glance.

Panels, like the paper's Fig. 11 and 17: leg joint targets against measured positions, foot
forces with the phase-regulation events marked, the CPG phases, and loop timing. matplotlib is
an optional extra (`pip install 'darwind[plot]'`).
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from darwind.telemetry.record import EVENT_BITS, FAULT_BITS, names_of

# Servo IDs of the leg joints shown, right and left interleaved as the joint table lists them.
_LEG_PANELS = (("hip roll", (9, 10)), ("hip pitch", (11, 12)), ("knee", (13, 14)),
               ("ankle pitch", (15, 16)))


def draw(records: np.ndarray, out: str, title: str = "") -> None:
    """Draw the panels for `records` (telemetry DTYPE) into the PNG `out`."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = records["t"] - records["t"][0]
    fig, axes = plt.subplots(len(_LEG_PANELS) + 3, 1, figsize=(11, 2.0 * (len(_LEG_PANELS) + 3)),
                             sharex=True)
    for ax, (label, ids) in zip(axes, _LEG_PANELS):
        for sid, colour in zip(ids, ("tab:red", "tab:blue")):
            side = "R" if sid % 2 else "L"
            ax.plot(t, records["target"][:, sid - 1], color=colour, lw=1.0, label=f"{side} target")
            ax.plot(t, records["measured"][:, sid - 1], color=colour, lw=0.8, ls="--",
                    label=f"{side} measured")
        ax.set_ylabel(f"{label}\n(deg)")
        ax.legend(loc="upper right", fontsize=7, ncol=4)
        ax.grid(alpha=0.3)

    ax = axes[len(_LEG_PANELS)]
    ax.plot(t, records["load"][:, 0], color="tab:blue", label="left foot")
    ax.plot(t, records["load"][:, 1], color="tab:red", label="right foot")
    for name, bit in EVENT_BITS.items():
        hit = (records["events"] & bit) != 0
        if hit.any():
            leg = 0 if name.endswith("_L") else 1
            ax.scatter(t[hit], records["load"][hit, leg], marker="^" if "adv" in name else "s",
                       s=30, zorder=3, label=name.replace("_", " "))
    ax.set_ylabel("foot load (N)")
    ax.legend(loc="upper right", fontsize=7, ncol=3)
    ax.grid(alpha=0.3)

    ax = axes[len(_LEG_PANELS) + 1]
    ax.plot(t, records["phase"][:, 0], color="tab:blue", lw=0.8, label="phase L")
    ax.plot(t, records["phase"][:, 1], color="tab:red", lw=0.8, label="phase R")
    ax.set_ylabel("phase (rad)")
    ax.legend(loc="upper right", fontsize=7)
    ax.grid(alpha=0.3)

    ax = axes[-1]
    ax.plot(t, records["lateness_us"] / 1000.0, lw=0.6, label="lateness")
    ax.plot(t, records["cpu_us"] / 1000.0, lw=0.6, label="CPU per cycle")
    ax.set_ylabel("ms")
    ax.set_xlabel("time (s)")
    ax.legend(loc="upper right", fontsize=7)
    ax.grid(alpha=0.3)
    faults = int(np.bitwise_or.reduce(records["faults"])) if len(records) else 0
    fig.suptitle(title + (f"   faults seen: {', '.join(names_of(faults, FAULT_BITS))}"
                          if faults else ""))
    fig.tight_layout()
    fig.savefig(out, dpi=90)
    plt.close(fig)


def _run(args: argparse.Namespace) -> int:
    from darwind.telemetry.recorder import load
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        print("darwind plot needs matplotlib: pip install 'darwind[plot]'", file=sys.stderr)
        return 2
    try:
        records = load(args.file)
    except (OSError, ValueError) as exc:
        print(f"cannot read telemetry file {args.file}: {exc}", file=sys.stderr)
        return 2
    if args.seconds is not None and len(records):
        records = records[records["t"] - records["t"][0] <= args.seconds]
    if len(records) < 2:
        print(f"{args.file} holds {len(records)} records; nothing to plot", file=sys.stderr)
        return 2
    draw(records, args.output, title=args.title or args.file)
    print(args.output)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("plot", help="draw a telemetry recording (--record FILE) to PNG")
    p.add_argument("file", help="telemetry file written by `darwind run --record FILE`")
    p.add_argument("-o", "--output", default="telemetry.png", help="PNG to write")
    p.add_argument("--seconds", type=float, help="plot only the first N seconds")
    p.add_argument("--title", help="figure title (default: the file name)")
    p.set_defaults(func=_run)
