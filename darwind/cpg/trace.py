"""`darwind cpg-trace`: run the CPG offline and write its joints, phases and events to CSV and PNG.

The plot follows the paper's figures: joint trajectories per leg with the swing phases shaded
(Fig. 4-6), and each foot's share of the load with the contact thresholds and the regulation
mechanisms' triggers and holds (Fig. 17).
matplotlib is an optional extra (``pip install 'darwind[plot]'``) and is imported only here,
inside the command.
"""

from __future__ import annotations

import argparse
import csv
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from darwind.cpg.conventions import HALF_PI, SIDES, TARGET_NAMES, target_index
from darwind.cpg.core import MECHANISMS, Cpg, CpgEvent
from darwind.cpg.loads import SyntheticLoads
from darwind.cpg.params import ParamError, preset_names
from darwind.ticker import CYCLE_S

PLOT_EXTRA_HINT = "pip install 'darwind[plot]'"


@dataclass
class Trace:
    """A recorded run: one row per step, plus every regulation event."""

    preset: str
    loads_model: str
    thresholds: tuple[tuple[float, float], ...]  # per foot's floor: (in the air below, above), N
    shares: tuple[float, float, float, float]    # loaded above, unloaded below, bearing above,
                                                 # bearing until below: shares of both feet's load
    time: list[float] = field(default_factory=list)
    phases: list[tuple[float, float]] = field(default_factory=list)
    loads: list[tuple[float, float]] = field(default_factory=list)
    loaded: list[tuple[bool, bool]] = field(default_factory=list)
    bearing: list[tuple[bool, bool]] = field(default_factory=list)
    active: list[tuple[str, str]] = field(default_factory=list)
    targets: list[tuple[float, ...]] = field(default_factory=list)
    events: list[CpgEvent] = field(default_factory=list)


def record(cpg: Cpg, seconds: float, dt: float, loads: SyntheticLoads | None,
           warmup: float, preset: str = "") -> Trace:
    """Start the CPG, let it walk for warmup s, then record seconds of it (times from 0)."""
    feet = [(cpg.get(f"load_threshold_{s}"), cpg.get("load_hysteresis")) for s in SIDES]
    on, off, bearing_on, bearing_off = (float(cpg.get(n)) for n in (
        "load_share_on", "load_share_off", "bearing_share_on", "bearing_share_off"))
    trace = Trace(preset, "none" if loads is None else "synthetic",
                  tuple((t - h / 2, t + h / 2) for t, h in feet),
                  (on, off, bearing_on, bearing_off))
    cpg.start()
    warm_steps, steps = round(warmup / dt), round(seconds / dt)
    t0 = warm_steps * dt
    for n in range(warm_steps + steps):
        load = loads(*cpg.phases) if loads is not None else (0.0, 0.0)
        out = cpg.step(dt, *load)
        if n < warm_steps:
            continue
        trace.time.append(out.time - t0)
        trace.phases.append((out.phases[0], out.phases[1]))
        trace.loads.append(load)
        trace.loaded.append((out.loaded[0], out.loaded[1]))
        trace.bearing.append((out.bearing[0], out.bearing[1]))
        trace.active.append((out.active[0] or "", out.active[1] or ""))
        trace.targets.append(tuple(out.targets))
        trace.events.extend(CpgEvent(e.mechanism, e.leg, e.phase, e.time - t0) for e in out.events)
    return trace


def write_csv(trace: Trace, directory: Path) -> tuple[Path, Path]:
    """Write cpg-trace.csv (one row per step) and cpg-events.csv; return their paths."""
    steps, events = directory / "cpg-trace.csv", directory / "cpg-events.csv"
    with steps.open("w", newline="", encoding="utf-8") as f:
        out = csv.writer(f)
        out.writerow(["time_s", "phase_L", "phase_R", "load_L_N", "load_R_N", "loaded_L",
                      "loaded_R", "bearing_L", "bearing_R", "active_L", "active_R",
                      *(f"{n}_deg" for n in TARGET_NAMES)])
        for row in zip(trace.time, trace.phases, trace.loads, trace.loaded, trace.bearing,
                       trace.active, trace.targets):
            t, ph, ld, lo, be, ac, tg = row
            out.writerow([f"{t:.3f}", f"{ph[0]:.5f}", f"{ph[1]:.5f}", f"{ld[0]:.2f}",
                          f"{ld[1]:.2f}", int(lo[0]), int(lo[1]), int(be[0]), int(be[1]),
                          ac[0], ac[1], *(f"{v:.4f}" for v in tg)])
    with events.open("w", newline="", encoding="utf-8") as f:
        out = csv.writer(f)
        out.writerow(["time_s", "leg", "mechanism", "phase", "meaning"])
        for e in trace.events:
            out.writerow([f"{e.time:.3f}", e.leg, e.mechanism, f"{e.phase:.5f}",
                          MECHANISMS[e.mechanism]])
    return steps, events


_COLOURS = {"hip_yaw": "tab:purple", "hip_roll": "tab:blue", "ankle_roll": "tab:orange",
            "hip_pitch": "tab:blue", "knee": "tab:green", "ankle_pitch": "tab:orange"}
_MECH_COLOURS = {"a_adv": "tab:red", "a_del": "tab:pink", "b_adv": "tab:brown",
                 "b_del": "tab:olive"}
_ROWS = (("roll (Fig. 4)", ("hip_roll", "ankle_roll")),
         ("pitch (Fig. 5-6)", ("hip_pitch", "knee", "ankle_pitch")),
         ("yaw", ("hip_yaw",)))


def _spans(time: list[float], flags: list[bool]) -> list[tuple[float, float]]:
    """The [start, end) time intervals where flags is true."""
    spans, start = [], None
    for t, flag in zip(time, flags):
        if flag and start is None:
            start = t
        elif not flag and start is not None:
            spans.append((start, t))
            start = None
    if start is not None:
        spans.append((start, time[-1]))
    return spans


def plot(trace: Trace, path: Path) -> None:
    """Draw the trace to a PNG: phases and events, joints per leg, loads and regulation."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch

    fig = Figure(figsize=(13, 12.5), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    grid = fig.add_gridspec(5, 2, height_ratios=(1.0, 1.1, 1.4, 1.0, 1.1))
    t = trace.time
    fig.suptitle(f"darwind cpg-trace: preset {trace.preset}, foot loads {trace.loads_model}"
                 f" (grey: swing, phase in [-pi/2, pi/2])", fontsize=13)
    above: dict[str, Any] = {"loc": "lower right", "bbox_to_anchor": (1.0, 1.0), "fontsize": 8,
             "frameon": False, "borderaxespad": 0.1}

    ax = fig.add_subplot(grid[0, :])
    for leg, style in ((0, "-"), (1, "--")):
        ax.plot(t, [p[leg] for p in trace.phases], style, color="black", lw=1,
                label=f"phase {SIDES[leg]}")
    for mech, colour in _MECH_COLOURS.items():
        hits = [e for e in trace.events if e.mechanism == mech]
        if hits:
            ax.scatter([e.time for e in hits], [e.phase for e in hits], color=colour, s=30,
                       zorder=3, label=f"{mech}: {MECHANISMS[mech].split(' (')[0]}")
    ax.set_ylabel("phase (rad)")
    ax.set_yticks([-3.1416, -HALF_PI, 0, HALF_PI, 3.1416], ["-pi", "-pi/2", "0", "pi/2", "pi"])
    ax.legend(ncol=3, **above)
    ax.grid(alpha=0.3)

    for leg, side in enumerate(SIDES):
        swing = _spans(t, [-HALF_PI <= p[leg] <= HALF_PI for p in trace.phases])
        for row, (label, joints) in enumerate(_ROWS, start=1):
            ax = fig.add_subplot(grid[row, leg])
            for start, end in swing:
                ax.axvspan(start, end, color="0.9", lw=0)
            for joint in joints:
                i = target_index(side, joint)
                ax.plot(t, [tg[i] for tg in trace.targets], color=_COLOURS[joint], lw=1.4,
                        label=joint)
            ax.set_ylabel(f"{side} {label}\n(deg)")
            ax.legend(ncol=len(joints), **above)
            ax.grid(alpha=0.3)
        ax = fig.add_subplot(grid[4, leg])
        ax.plot(t, [ld[leg] / (ld[0] + ld[1]) if ld[0] + ld[1] > 0 else 0.0
                    for ld in trace.loads], color="black", lw=1.2, label="share of the load")
        on, off, bear, _ = trace.shares
        ax.axhline(on, color="0.4", ls=":", lw=1, label=f"loaded > {on:g}")
        ax.axhline(off, color="0.4", ls="--", lw=1, label=f"unloaded < {off:g}")
        ax.axhline(bear, color="0.4", ls="-.", lw=1, label=f"bearing > {bear:g}")
        handles = []
        for mech, colour in _MECH_COLOURS.items():
            spans = _spans(t, [a[leg] == mech for a in trace.active])
            for start, end in spans:
                ax.axvspan(start, max(end, start + 0.02), color=colour, alpha=0.35, lw=0)
            for e in trace.events:
                if e.leg == side and e.mechanism == mech:
                    ax.axvline(e.time, color=colour, lw=1.2)
            if spans:
                handles.append(Patch(color=colour, alpha=0.6, label=mech))
        ax.set_ylabel(f"{side} foot's share\nof the load")
        ax.set_xlabel("time (s)")
        lines, names = ax.get_legend_handles_labels()
        ax.legend(lines + handles, names + [h.get_label() for h in handles],
                  ncol=3 + len(handles), **above)
        ax.grid(alpha=0.3)
    fig.savefig(path)


def _run(args: argparse.Namespace) -> int:
    """The cpg-trace command: record, write the CSVs, draw the PNG."""
    if not args.no_plot:
        try:
            import matplotlib  # noqa: F401  (only probing for the optional extra)
        except ImportError:
            print(f"darwind cpg-trace: drawing needs matplotlib, which is not installed: "
                  f"{PLOT_EXTRA_HINT} (or pass --no-plot for the CSV files only)",
                  file=sys.stderr)
            return 2
    try:
        if not (args.seconds > 0 and args.dt > 0 and args.warmup >= 0):
            raise ValueError("--seconds and --dt must be positive, --warmup not negative")
        cpg = Cpg.from_preset(args.preset)
        loads = None
        if args.loads == "synthetic":
            loads = SyntheticLoads(touchdown=args.touchdown, liftoff=args.liftoff)
        else:
            cpg.set("regulation", False)  # no loads to regulate on: the open-loop pattern
        for item in args.set or ():
            name, _, value = item.partition("=")
            cpg.set(name, _parse_value(value))
    except (ParamError, ValueError) as exc:
        print(f"darwind cpg-trace: {exc}", file=sys.stderr)
        return 2
    trace = record(cpg, args.seconds, args.dt, loads, args.warmup, args.preset)
    directory = Path(args.output)
    directory.mkdir(parents=True, exist_ok=True)
    paths = list(write_csv(trace, directory))
    if not args.no_plot:
        paths.append(directory / "cpg-trace.png")
        plot(trace, paths[-1])
    for path in paths:
        print(path)
    return 0


def _parse_value(text: str) -> float | bool:
    """A --set value: true/false for switches, else a number."""
    lowered = text.strip().lower()
    if lowered in ("true", "false"):
        return lowered == "true"
    try:
        return float(text)
    except ValueError:
        raise ParamError(f"--set: {text!r} is neither a number nor true/false") from None


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``cpg-trace`` subcommand."""
    p = sub.add_parser("cpg-trace", help="run the CPG offline; write joints, phases, events "
                                         "(CSV) and a plot (PNG)")
    p.add_argument("--preset", default="table2",
                   help=f"parameter preset: {', '.join(preset_names())} or a YAML path "
                        f"(default table2)")
    p.add_argument("--seconds", type=float, default=5.0, help="recorded time, s (default 5)")
    p.add_argument("--warmup", type=float, default=6.0,
                   help="walking before recording starts: the start ramp and alpha's transient "
                        "(default 6 s)")
    p.add_argument("--dt", type=float, default=CYCLE_S,
                   help=f"step, s (default the loop's {CYCLE_S:g})")
    p.add_argument("--loads", choices=("none", "synthetic"), default="none",
                   help="foot loads: none (phase regulation off) or synthetic, from the phases "
                        "(default none)")
    p.add_argument("--touchdown", type=float, default=-0.3,
                   help="synthetic loads: touchdown at phase pi/2 + this, rad (default -0.3, "
                        "early: Fig. 17 A)")
    p.add_argument("--liftoff", type=float, default=-0.05,
                   help="synthetic loads: unload at phase -pi/2 + this, rad (default -0.05: "
                        "early, Fig. 17 B; --touchdown 0 --liftoff 0 leaves the lifting foot "
                        "bearing the body at -pi/2, the hold of Fig. 17 C)")
    p.add_argument("--set", action="append", metavar="NAME=VALUE",
                   help="override a parameter (repeatable), e.g. --set A_compass=-9")
    p.add_argument("--no-plot", action="store_true", help="write the CSV files only")
    p.add_argument("-o", "--output", required=True, help="directory for the files")
    p.set_defaults(func=_run)

