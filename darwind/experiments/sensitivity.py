"""sensitivity: each uncertain body parameter at the ends of its range, against the paper's tasks.

The parameters and their ranges are darwind.sim.physics.ranges.UNCERTAIN (each with its
source). For the nominal body and for every parameter at its low and its high end (the others
nominal): the slopes at which Table 1's and Table 2's offset postures tip, uphill and downhill
(darwind.sim.physics.statics, sagged; the simulated robot tips within 0.5 deg of these), and
walks through the daemon as shipped:

- "compass 8": Table 1, A_compass 8, regulation off (a point of Fig. 7);
- "turn 6": Table 1, A_compass 8, A_turn 6, regulation off (Figs. 8-9's widest turn);
- "backward": Table 2, A_compass -9 (Table 2's step, backward), regulation on;
- "up 4": Table 2 up a 4 deg slope, regulation on (the real robot walked it, section 5.3);
- "up 4 off": the same without regulation (the real robot fell);
- "down 2.5": Table 2 down a 2.5 deg slope, regulation on (the real robot walked it);
- "down 2.5 off": the same without regulation (the real robot fell).

The slope walks start with the amplitudes ramping at half the CPG's default rate
(darwind.experiments.robot.SLOW_RAMP_DEG_S): at the default, whether Table 2's first 2 s on
the slope fall decides itself on details of the start (docs/physics-model.md). Each walk reports
walked or fell (when) and its speed or turning rate.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from darwind.experiments.harness import (Experiment, Options, Walk, figure, output_path, save,
                                         walk, write_csv, wrote)
from darwind.experiments.robot import SLOW_RAMP_DEG_S

if TYPE_CHECKING:   # the physics extra is imported only when the experiment runs
    from darwind.sim.physics.ranges import Variant


@dataclass(frozen=True, slots=True)
class Task:
    """One walk of the table: its name, preset, CPG values and slope."""

    name: str
    preset: str
    values: tuple[tuple[str, float | bool], ...]
    slope_deg: float = 0.0

    def measure(self, w: Walk) -> str:
        """The walk's number for the table: turning rate for turns, else forward speed."""
        if self.name.startswith("turn"):
            return f"{w.yaw_rate_deg_s:+.1f} deg/s"
        return f"{100 * w.speed_m_s:+.1f} cm/s"


TASKS = (
    Task("compass 8", "table1", (("A_compass", 8.0), ("regulation", False))),
    Task("turn 6", "table1", (("A_compass", 8.0), ("A_turn", 6.0), ("regulation", False))),
    Task("backward", "table2", (("A_compass", -9.0), ("regulation", True))),
    Task("up 4", "table2", (("regulation", True), ("amplitude_ramp", SLOW_RAMP_DEG_S)), 4.0),
    Task("up 4 off", "table2", (("regulation", False), ("amplitude_ramp", SLOW_RAMP_DEG_S)),
         4.0),
    Task("down 2.5", "table2", (("regulation", True), ("amplitude_ramp", SLOW_RAMP_DEG_S)),
         -2.5),
    Task("down 2.5 off", "table2", (("regulation", False), ("amplitude_ramp", SLOW_RAMP_DEG_S)),
         -2.5),
)


@dataclass(frozen=True, slots=True)
class Plan:
    """Which tasks, how long each walk."""

    tasks: tuple[Task, ...]
    seconds: float


FULL = Plan(TASKS, 20.0)
QUICK = Plan(TASKS, 8.0)


@dataclass(frozen=True, slots=True)
class Row:
    """One parameter value (or the nominal body) against one task (or the statics)."""

    parameter: str
    end: str             # nominal, low, high
    value: float
    task: str
    outcome: str
    fell_at_s: float | None
    measure: str


def _variants() -> list[tuple[str, str, float, Variant]]:
    """(parameter, end, value, Variant): the nominal body, then each parameter at each end."""
    from darwind.sim.physics.ranges import UNCERTAIN, Variant
    out: list[tuple[str, str, float, Variant]] = [("nominal", "nominal", 0.0, Variant())]
    for u in UNCERTAIN:
        out += [(u.name, "low", u.low, u.at(u.low)), (u.name, "high", u.high, u.at(u.high))]
    return out


def _standing(variant: Variant) -> list[tuple[str, str]]:
    """(task, outcome) for the statics: both presets' tip slopes, uphill / downhill."""
    from darwind.cpg import Cpg
    from darwind.sim.physics.body import standing_pose
    from darwind.sim.physics.statics import Statics
    out = []
    for preset in ("table1", "table2"):
        tips = Statics(standing_pose(Cpg.from_preset(preset)), variant).tip_slopes()
        out.append((f"stand {preset}", f"tips at +{tips.sagged_up_deg:.1f} / "
                                        f"-{tips.sagged_down_deg:.1f} deg"))
    return out


def run(plan: Plan, options: Options) -> list[str]:
    """Every variant against the statics and every task; CSV, plot, the table as text."""
    rows: list[Row] = []
    for parameter, end, value, variant in _variants():
        for standing, outcome in _standing(variant):
            rows.append(Row(parameter, end, value, standing, outcome, None, ""))
        for task in plan.tasks:
            w = walk(Options(task.preset, options.output), plan.seconds, dict(task.values),
                     slope_deg=task.slope_deg, variant=variant)
            rows.append(Row(parameter, end, value, task.name, w.outcome(), w.fell_at_s,
                            task.measure(w)))
    csv_path = output_path(options, "experiment-sensitivity.csv")
    png_path = output_path(options, "experiment-sensitivity.png")
    write_csv(csv_path, rows)
    _plot(rows, plan, png_path)
    return _table(rows, plan) + [wrote(csv_path, png_path)]


def _cell(row: Row) -> str:
    if row.task.startswith("stand"):
        return row.outcome.replace("tips at ", "")
    if row.fell_at_s is None:
        return f"walks, {row.measure}"
    return "falls standing" if row.fell_at_s == 0.0 else f"falls at {row.fell_at_s:.1f} s"


def _table(rows: list[Row], plan: Plan) -> list[str]:
    """The sensitivity table as Markdown: a row per variant, a column per task."""
    tasks = ["stand table1", "stand table2"] + [t.name for t in plan.tasks]
    lines = ["| parameter | value | " + " | ".join(tasks) + " |",
             "|---|---|" + "---|" * len(tasks)]
    keys: list[tuple[str, str, float]] = []
    for r in rows:
        if (r.parameter, r.end, r.value) not in keys:
            keys.append((r.parameter, r.end, r.value))
    for parameter, end, value in keys:
        cells = {r.task: _cell(r) for r in rows
                 if (r.parameter, r.end, r.value) == (parameter, end, value)}
        label = "nominal" if end == "nominal" else f"{end} {value:.4g}"
        lines.append(f"| {parameter} | {label} | "
                     + " | ".join(cells.get(t, "") for t in tasks) + " |")
    return lines


def _plot(rows: list[Row], plan: Plan, path: str) -> None:
    """Walked (green) or fell (red, by how early) per variant and task."""
    walks = [r for r in rows if not r.task.startswith("stand")]
    labels: list[str] = []
    for r in walks:
        label = "nominal" if r.end == "nominal" else f"{r.parameter} {r.end}"
        if label not in labels:
            labels.append(label)
    tasks = [t.name for t in plan.tasks]
    fig, (ax,) = figure(1, width=9.0, height=0.32 * len(labels) + 1.5)
    for r in walks:
        label = "nominal" if r.end == "nominal" else f"{r.parameter} {r.end}"
        y, x = labels.index(label), tasks.index(r.task)
        survived = plan.seconds if r.fell_at_s is None else r.fell_at_s
        colour = (0.2, 0.65, 0.2) if r.fell_at_s is None else (0.85, 0.25 + 0.5 * survived
                                                                / plan.seconds, 0.2)
        ax.scatter([x], [y], s=120, color=colour, marker="s")
    ax.set_xticks(range(len(tasks)), tasks)
    ax.set_yticks(range(len(labels)), labels, fontsize=7)
    ax.invert_yaxis()
    ax.set(title=f"walked {plan.seconds:g} s (green) or fell (red: early, orange: late)")
    save(fig, path)


EXPERIMENT = Experiment("sensitivity", "each body parameter at the ends of its range vs standing, "
                        "compass 8, turn 6, backward and slope walks", FULL, QUICK, run)
