"""compare-zmp: the CPG against the ZMP walker on the same body (section 4.5, Figs. 14-16,
Table 3).

Both engines walk straight on the flat, through the daemon as shipped (daemon.yaml gait.engine),
and the same measurements (darwind.experiments.compare_measure) are taken over the same window
of each walk: WINDOW_S (20 s, the paper's) after LEAD_S of walking (the CPG's amplitude ramp,
the ZMP walker's weight shift and preview lead). The paper's matched conditions are a 1.28 s
step period, a duty factor of about 0.6, 0.057 m sagittal steps, the feet 0.032 m either side
of the midline, 0.085 m/s, a body 0.29 m high pitched 7 deg. Its procedure: the CPG was set
to its fastest walk (Table 3), and the ZMP walker's planner to the same walk. Here:

- the CPG walks Table 3 open loop (phase regulation off, as both walkers of the comparison were)
  at A_compass 8 ... 14: Table 3's own 11 is the paper's condition, and the fastest of these on
  this body (along its path, without falling) is the paper's procedure;
- the ZMP walker walks its defaults, the paper's matched conditions (vx 0.089 m/s: 0.057 m
  steps at the 1.28 s cycle), and at vx up to 0.14 m/s (max_step_x 0.1 m) for its largest
  forward step, which at the 1.28 s cycle is 0.0896 m, the speed's limit, so once more at
  LONG_CYCLE_S, where max_step_x's 0.1 m is the limit; and sideways at vy up to 0.047 m/s
  (max_step_y 0.06 m) for its largest lateral step; the CPG has no sideways step;
- the ZMP walker again at the fastest CPG walk's speed, so that the work compares at one speed.

Computation per cycle is timed twice in the same run: in the daemon's loop, as each walk's
telemetry records the engine's step (thread CPU time, between the physics steps of the rest of
the cycle), and alone, both engines' steps interleaved under the same conditions
(darwind.gaitcost.interleaved), which is what the paper's figure is.

It writes experiment-compare-zmp.csv (one row per walk: the command, the walk's outcome and the
window's figures), experiment-compare-zmp-cpu.csv (the step costs) and four PNGs:
experiment-compare-zmp.png (step length against the common walk command, work against speed,
the engines' CPU per cycle), -joints (Fig. 14), -fsr (Fig. 15) and -feet (Fig. 16), the last
three for Table 3's CPG walk and the ZMP walker's matched one.
"""

from __future__ import annotations

import math
import statistics
from dataclasses import dataclass
from typing import Any

import numpy as np

from darwind.experiments.compare_measure import Gait, Meter, Trace, footsteps, summarise
from darwind.experiments.harness import (Experiment, Options, Walk, figure, output_path, save,
                                         walk, write_csv, wrote)
from darwind.zmp import PARAMS as ZMP_PARAMS
from darwind.zmp.walker import COMPASS_M_S_PER_DEG

LEAD_S = 2.0
LONG_CYCLE_S = 1.6    # 0.14 m/s x 0.8 s a step: the longest step max_step_x allows, 0.1 m
TABLE3_COMPASS = 11.0
PAPER = {"zmp": {"gait_us": 23.3, "gait_us_std": 7.02, "work_j": 44.84},
         "cpg": {"gait_us": 2.3, "gait_us_std": 0.43, "work_j": 49.8}}
PAPER_MATCHED = {"step period": "1.28 s", "duty factor": "0.6", "sagittal step": "0.057 m",
                 "lateral foot placement": "0.032 m", "speed": "0.085 m/s"}
CPG_STYLE, ZMP_STYLE = dict(color="tab:blue"), dict(color="tab:green", ls="--")  # the paper's


@dataclass(frozen=True, slots=True)
class Plan:
    """The measured window, the CPG's A_compass values, the ZMP walker's vx and vy values, and
    how many steps of each engine to time alone."""

    seconds: float
    cpg_compass: tuple[float, ...]
    zmp_vx: tuple[float, ...]
    zmp_vy: tuple[float, ...]
    timed_steps: int = 20_000


FULL = Plan(20.0, (8.0, 9.0, 10.0, 11.0, 12.0, 13.0, 14.0),
            (0.089, 0.1, 0.11, 0.12, 0.13, 0.14), (0.02, 0.03, 0.04, 0.047))
QUICK = Plan(6.0, (9.0, 11.0, 13.0), (0.089, 0.12, 0.14), (0.03, 0.047), 5_000)


@dataclass(frozen=True, slots=True)
class Cost:
    """One engine's step, CPU us: in the daemon's loop (the walks under the paper's conditions,
    telemetry's gait_us) or alone (darwind.gaitcost's interleaved timing, the same
    conditions), beside the paper's mean and standard deviation."""

    engine: str
    where: str
    steps: int
    median_us: float
    mean_us: float
    std_us: float
    p99_us: float
    paper_mean_us: float
    paper_std_us: float


@dataclass(frozen=True, slots=True)
class CompareWalk:
    """One walk of the comparison: the engine, what it walked (its sweep: forward, sideways or
    matched), its command (the CPG's A_compass; the ZMP walker's vx or vy), the walk, the
    window's figures."""

    engine: str
    sweep: str
    command: float
    walk: Walk
    gait: Gait


def _walk(options: Options, plan: Plan, engine: str, sweep: str, command: float,
          values: dict[str, Any]) -> tuple[CompareWalk, Trace]:
    """One metered walk: stand, set `values`, walk LEAD_S + the window."""
    meter = Meter(LEAD_S, plan.seconds)
    run_options = Options(options.preset, options.output, options.regulation, engine)
    try:
        result = walk(run_options, LEAD_S + plan.seconds, values, hooks=[meter],
                      on_rig=meter.attach)
    finally:
        meter.detach()
    return CompareWalk(engine, sweep, command, result, summarise(meter.trace)), meter.trace


def _walked(row: CompareWalk) -> bool:
    return not row.walk.fell and row.walk.safe_at_s is None


def run(plan: Plan, options: Options) -> list[str]:
    """Every walk, the CSV, the plots and the comparison's lines."""
    rows: list[CompareWalk] = []
    traces: dict[tuple[str, str, float], Trace] = {}

    def metered(engine: str, sweep: str, command: float, values: dict[str, Any]) -> CompareWalk:
        row, trace = _walk(options, plan, engine, sweep, command, values)
        rows.append(row)
        traces[(engine, sweep, command)] = trace
        return row

    for compass in plan.cpg_compass:
        metered("cpg", "forward", compass, {"regulation": bool(options.regulation),
                                            "A_compass": compass})
    for vx in plan.zmp_vx:
        metered("zmp", "forward", vx, {"vx": vx, "max_step_x": ZMP_PARAMS["max_step_x"].max})
    vx_max = ZMP_PARAMS["vx"].max
    assert vx_max is not None                     # vx is a bounded key
    longest = {"vx": vx_max, "max_step_x": ZMP_PARAMS["max_step_x"].max,
               "cycle_period": LONG_CYCLE_S}
    metered("zmp", "longest", vx_max, longest)
    for vy in plan.zmp_vy:
        metered("zmp", "sideways", vy, {"vx": 0.0, "vy": vy,
                                        "max_step_y": ZMP_PARAMS["max_step_y"].max})
    fastest = _fastest([r for r in rows if r.engine == "cpg"])
    matched = None
    if fastest is not None:
        vx = round(fastest.gait.path_speed_m_s, 4)
        matched = metered("zmp", "matched", vx, {"vx": vx})
    table3 = _find(rows, "cpg", "forward", TABLE3_COMPASS)
    zmp = _find(rows, "zmp", "forward", ZMP_PARAMS["vx"].default)
    costs = _costs(plan, table3, zmp)
    csv_path = output_path(options, "experiment-compare-zmp.csv")
    cpu_path = output_path(options, "experiment-compare-zmp-cpu.csv")
    png_path = output_path(options, "experiment-compare-zmp.png")
    write_csv(csv_path, rows)
    write_csv(cpu_path, costs)
    written = [csv_path, cpu_path, png_path]
    _plot_summary(rows, costs, plan, png_path)
    if table3 is not None and zmp is not None:
        pair = (traces[("cpg", "forward", TABLE3_COMPASS)],
                traces[("zmp", "forward", ZMP_PARAMS["vx"].default)])
        for name, plot in (("joints", _plot_joints), ("fsr", _plot_fsr), ("feet", _plot_feet)):
            path = output_path(options, f"experiment-compare-zmp-{name}.png")
            plot(*pair, path)
            written.append(path)
    return _report(rows, fastest, matched, table3, zmp, costs) + [wrote(*written)]


def _costs(plan: Plan, table3: CompareWalk | None, zmp: CompareWalk | None) -> list[Cost]:
    """The engines' step cost in the loop (from the two walks) and alone, in this run."""
    from darwind.gaitcost import interleaved
    from darwind.cpg.params import load_preset
    from darwind.gait import make_engine
    out = []
    for row in (table3, zmp):
        if row is not None:
            g = row.gait
            out.append(Cost(row.engine, "loop", g.steps_timed, g.gait_us_median, g.gait_us_mean,
                            g.gait_us_std, g.gait_us_p99, PAPER[row.engine]["gait_us"],
                            PAPER[row.engine]["gait_us_std"]))
    cpg = make_engine("cpg", {**load_preset("table3"), "regulation": False})
    alone = interleaved({"cpg": (cpg, lambda: (14.0, 14.0)),
                         "zmp": (make_engine("zmp"), lambda: (14.0, 14.0))}, plan.timed_steps)
    for engine, values in alone.items():
        out.append(Cost(engine, "alone", len(values), statistics.median(values),
                        statistics.fmean(values), statistics.pstdev(values),
                        float(np.percentile(values, 99)), PAPER[engine]["gait_us"],
                        PAPER[engine]["gait_us_std"]))
    return out


def _find(rows: list[CompareWalk], engine: str, sweep: str, command: float) -> CompareWalk | None:
    return next((r for r in rows if (r.engine, r.sweep) == (engine, sweep)
                 and math.isclose(r.command, command)), None)


def _fastest(rows: list[CompareWalk]) -> CompareWalk | None:
    walked = [r for r in rows if _walked(r)]
    return max(walked, key=lambda r: r.gait.path_speed_m_s, default=None)


def _largest(rows: list[CompareWalk], key: str) -> CompareWalk | None:
    """The walk with the largest mean step (sagittal or lateral) that did not fall."""
    walked = [r for r in rows if _walked(r)]
    return max(walked, key=lambda r: getattr(r.gait, key), default=None)


def _what(row: CompareWalk) -> str:
    """The walk's engine, sweep and command, in words."""
    command = (f"A_compass {row.command:g}" if row.engine == "cpg"
               else f"{'vy' if row.sweep == 'sideways' else 'vx'} {row.command:g} m/s"
               + (f", cycle {LONG_CYCLE_S:g} s" if row.sweep == "longest" else ""))
    return f"{row.engine} {row.sweep} {command}"


def _describe(row: CompareWalk) -> str:
    g, w = row.gait, row.walk
    what = _what(row)
    if not _walked(row):
        return f"{what}: {w.outcome()}"
    return (f"{what}: {w.outcome()}; torso {g.height_m:.3f} m high, pitched {g.pitch_deg:.1f} "
            f"deg; period {g.touchdown_period_s:.2f} s, "
            f"duty {g.duty_factor:.2f}, step {g.step_m:.4f} m (largest {g.largest_step_m:.4f}), "
            f"placement {g.placement_m:.4f} m, lateral step {g.lateral_step_m:.4f} m, "
            f"{g.path_speed_m_s:.4f} m/s along the path, turning {w.yaw_rate_deg_s:+.1f} deg/s; "
            f"work {g.work_j:.1f} J ({g.work_j_per_m:.1f} J/m; P term alone "
            f"{g.work_drive_j:.1f} J); step CPU median {g.gait_us_median:.1f} us (mean "
            f"{g.gait_us_mean:.1f}, sd {g.gait_us_std:.1f}, p99 {g.gait_us_p99:.1f}); impacts "
            f"{g.impact_left_n:.1f} N left, {g.impact_right_n:.1f} N right (max "
            f"{g.impact_max_n:.1f}), "
            f"{g.scuffs_per_step:.1f} scuffs a step; COM back {g.com_back_mm_per_step:.1f} "
            f"mm/step, sway {g.com_sway_mm:.1f} mm")


def _report(rows: list[CompareWalk], fastest: CompareWalk | None, matched: CompareWalk | None,
            table3: CompareWalk | None, zmp: CompareWalk | None, costs: list[Cost]) -> list[str]:
    lines = [_describe(r) for r in rows]
    for where in ("loop", "alone"):
        by = {c.engine: c for c in costs if c.where == where}
        lines += [f"step CPU {where}, {c.engine}: mean {c.mean_us:.1f} us (sd {c.std_us:.1f}), "
                  f"median {c.median_us:.1f}, p99 {c.p99_us:.1f} (the paper: {c.paper_mean_us} "
                  f"us, sd {c.paper_std_us})" for c in by.values()]
        if len(by) == 2:
            lines.append(f"step CPU {where}, ZMP / CPG means: "
                         f"{by['zmp'].mean_us / by['cpg'].mean_us:.1f} x (the paper: "
                         f"{PAPER['zmp']['gait_us'] / PAPER['cpg']['gait_us']:.1f} x)")
    for label, row in (("CPG, Table 3", table3), ("ZMP, the paper's conditions", zmp)):
        if row is not None and _walked(row):
            paper = PAPER[row.engine]
            window = row.walk.seconds - LEAD_S
            lines.append(f"{label}: work {row.gait.work_j:.1f} J over {window:.0f} s (the paper: "
                         f"{paper['work_j']} J), {row.gait.work_j_per_m:.1f} J/m")
    if fastest is not None:
        lines.append(f"the CPG's fastest walk: A_compass {fastest.command:g}, "
                     f"{fastest.gait.path_speed_m_s:.4f} m/s"
                     + (f"; the ZMP walker at that speed: {matched.gait.work_j:.1f} J "
                        f"({matched.walk.outcome()})" if matched is not None else ""))
    for engine in ("cpg", "zmp"):
        forward = _largest([r for r in rows if r.engine == engine
                            and r.sweep in ("forward", "longest")], "step_m")
        if forward is not None:
            lines.append(f"{engine}: largest forward step {forward.gait.step_m:.4f} m "
                         f"({_what(forward)})")
    sideways = _largest([r for r in rows if r.sweep == "sideways"], "lateral_step_m")
    if sideways is not None:
        lines.append(f"zmp: largest lateral step {sideways.gait.lateral_step_m:.4f} m (vy "
                     f"{sideways.command:g} m/s); the CPG has no sideways step")
    return lines


# --- plots ---------------------------------------------------------------------------------------

def _plot_summary(rows: list[CompareWalk], costs: list[Cost], plan: Plan, path: str) -> None:
    fig, (steps, side, power, cpu) = figure(4, width=4.2)
    for engine, style in (("cpg", CPG_STYLE), ("zmp", ZMP_STYLE)):
        sel = [r for r in rows if r.engine == engine and r.sweep == "forward"]
        xs = [r.command if engine == "cpg" else r.command / COMPASS_M_S_PER_DEG for r in sel]
        steps.plot(xs, [r.gait.step_m if _walked(r) else math.nan for r in sel], "o",
                   label=engine.upper(), **style)
        for x, r in zip(xs, sel):
            if not _walked(r):
                steps.annotate("fell", (x, 0.0), fontsize=7, color="red")
        walked = [r for r in rows if r.engine == engine and _walked(r) and r.sweep != "sideways"]
        power.plot([r.gait.path_speed_m_s for r in walked],
                   [r.gait.work_j / plan.seconds for r in walked], "o", color=style["color"],
                   label=f"{engine.upper()}, this body")
        power.plot([0.085], [PAPER[engine]["work_j"] / 20.0], "*", ms=12, color=style["color"],
                   label=f"{engine.upper()}, the paper")
    for r in rows:
        if r.sweep == "longest":
            steps.plot([r.command / COMPASS_M_S_PER_DEG],
                       [r.gait.step_m if _walked(r) else math.nan], "^", color="tab:green",
                       label=f"ZMP, {LONG_CYCLE_S:g} s cycle")
    steps.set(xlabel="walk command: compass (deg; ZMP: vx / 0.00773 m/s)",
              ylabel="mean sagittal step (m)", title="forward steps")
    sideways = [r for r in rows if r.sweep == "sideways"]
    side.plot([r.command for r in sideways],
              [r.gait.lateral_step_m if _walked(r) else math.nan for r in sideways], "s--",
              color="tab:green", label="ZMP (the CPG has none)")
    side.set(xlabel="vy (m/s)", ylabel="mean lateral step of the leading foot (m)",
             title="side steps")
    power.set(xlabel="speed along the path (m/s)", ylabel="mean leg power, Eq. 24 (W)",
              title=f"work over {plan.seconds:g} s / {plan.seconds:g} s")
    names = [f"{c.engine.upper()}\n{c.where}" for c in costs]
    colours = ["tab:blue" if c.engine == "cpg" else "tab:green" for c in costs]
    cpu.bar(names, [c.mean_us for c in costs], yerr=[c.std_us for c in costs], color=colours,
            capsize=3)
    cpu.set(ylabel="engine step, CPU us per 8 ms cycle (mean, sd)",
            title="computation per cycle (the paper: 2.3 / 23.3 us)")
    for ax in (steps, side, power):
        ax.legend(fontsize=7)
    save(fig, path)


def _from_touchdown(trace: Trace, seconds: float) -> slice:
    """`seconds` of the trace from its first left touchdown, so both walks start alike."""
    steps = [s for s in footsteps(trace) if s.foot == 0]
    start = trace.t.index(steps[0].t) if steps else 0
    end = start + round(seconds / (trace.t[1] - trace.t[0]))
    return slice(start, min(end, len(trace.t)))


def _plot_joints(cpg: Trace, zmp: Trace, path: str) -> None:
    import matplotlib.pyplot as plt
    from darwind.robot.joints import CPG_TARGET_JOINTS
    fig, axes = plt.subplots(2, 6, figsize=(18, 5.5), squeeze=False)
    for trace, style, label in ((cpg, CPG_STYLE, "CPG, Table 3"), (zmp, ZMP_STYLE, "ZMP")):
        span = _from_touchdown(trace, 2.56)
        t0 = trace.t[span.start]
        ts = [t - t0 for t in trace.t[span]]
        for k, joint in enumerate(CPG_TARGET_JOINTS):
            ax = axes[k // 6][k % 6]
            ax.plot(ts, [row[k] for row in trace.targets[span]], label=label, **style)
            ax.set(title=joint.name, xlabel="s" if k >= 6 else None,
                   ylabel="target (deg)" if k % 6 == 0 else None)
    axes[0][0].legend(fontsize=7)
    save(fig, path)


def _plot_fsr(cpg: Trace, zmp: Trace, path: str) -> None:
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(2, 1, figsize=(10, 6), squeeze=False)
    for trace, style, label in ((cpg, CPG_STYLE, "CPG, Table 3"), (zmp, ZMP_STYLE, "ZMP")):
        span = _from_touchdown(trace, 5.12)
        t0 = trace.t[span.start]
        for foot, name in ((0, "left"), (1, "right")):
            ax = axes[foot][0]
            ax.plot([t - t0 for t in trace.t[span]], [pair[foot] for pair in trace.loads[span]],
                    label=label, **style)
            ax.set(ylabel=f"{name} foot FSR load (N)", xlabel="s" if foot else None)
    axes[0][0].legend(fontsize=8)
    save(fig, path)


def _plot_feet(cpg: Trace, zmp: Trace, path: str) -> None:
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(2, 1, figsize=(12, 6), squeeze=False)
    for ax, trace, label in ((axes[0][0], cpg, "CPG, Table 3"), (axes[1][0], zmp, "ZMP")):
        span = _from_touchdown(trace, 5.12)
        k0 = span.start
        (lx, ly), (rx, ry) = trace.soles[k0]
        origin, yaw = ((lx + rx) / 2.0, (ly + ry) / 2.0), trace.yaw[k0]

        def local(p: tuple[float, float]) -> tuple[float, float]:
            dx, dy = p[0] - origin[0], p[1] - origin[1]
            c, s = math.cos(yaw), math.sin(yaw)
            return c * dx + s * dy, -s * dx + c * dy

        for step in footsteps(trace):
            if trace.t[span.start] <= step.t < trace.t[span.stop - 1]:
                k = trace.t.index(step.t)
                _footprint(ax, local(trace.soles[k][step.foot]), trace.yaw[k] - yaw, step.foot)
        com = [local(p) for p in trace.com[span]]
        ax.plot([p[0] for p in com], [p[1] for p in com], "k-", lw=1.2, label="COM")
        cop = [local(p) if p is not None else (math.nan, math.nan) for p in trace.cop[span]]
        ax.plot([p[0] for p in cop], [p[1] for p in cop], "b-", lw=0.7, label="COP")
        ax.set(title=label, xlabel="forward (m)", ylabel="left (m)", aspect="equal")
        ax.legend(fontsize=7, loc="upper left")
    save(fig, path)


def _footprint(ax: Any, sole: tuple[float, float], yaw: float, foot: int) -> None:
    """The sole's outline (the physics model's sole box) at a touchdown: red left, green right."""
    from matplotlib.patches import Polygon
    from darwind.robot.facts import SOLE
    (length, width, _), (cx, cy, _) = SOLE.size, SOLE.centre
    cy = cy if foot == 0 else -cy                       # outboard of the ankle, mirrored
    c, s = math.cos(yaw), math.sin(yaw)
    corners = []
    for dx, dy in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
        x, y = cx + dx * length / 2.0, cy + dy * width / 2.0
        corners.append((sole[0] + c * x - s * y, sole[1] + s * x + c * y))
    ax.add_patch(Polygon(corners, closed=True, fill=False,
                         color="tab:red" if foot == 0 else "tab:green"))


EXPERIMENT = Experiment("compare-zmp", "the CPG against the ZMP walker on the same body: work, "
                        "computation, steps, FSR, COM and COP (4.5, Figs. 14-16, Table 3)",
                        FULL, QUICK, run, preset="table3", published_regulation=False)
