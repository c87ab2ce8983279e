"""touchdown: where the swing foot comes back to the ground, and which link of the chain puts
it there (why the regulated walk's steps are short).

For each preset (Table 1 at A_compass 8, Table 2): the rigid landing of the CPG's own targets
(darwind.experiments.swing_measure.rigid_curve), then walks of the daemon as shipped,
regulation off and on, on the nominal body and (a diagnostic, outside every stated range) on a
body whose servos are `stiff` times stiffer with the stall torque raised to match, so that the
servos' sag is all that changes. Per walk, over both legs' swings after `settle_s`: the sole's
highest point and where it leaves and meets the floor again, where the floor first pushes on it
(1 N) and where the CPG's touchdown test (delta: the foot's load above the FSR floor's on level
and its share of both feet's above load_share_on) first holds; the regulation events (a_adv's
phase) and how far the legs' phases sit from anti-phase; the stance hip roll's sag, its servo's
torque and gravity's; speed, step period and length over the same part of the walk. The
clearance budget at mid-swing and in
late swing: what each joint group's tracking error takes from the clearance the targets give
(swing_measure.budget). Writes experiment-touchdown.csv, experiment-touchdown-budget.csv and
experiment-touchdown.png (sole height vs phase). It runs its own presets and conditions:
--preset and --regulation do not apply.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from darwind.cpg import load_preset
from darwind.cpg.conventions import SIDES
from darwind.experiments.harness import (Experiment, Options, figure, output_path, save, walk,
                                         write_csv, wrote)
from darwind.experiments.swing_measure import (GROUPS, HALF_PI, LEG, ROLL, SOLE_DOWN_M,
                                               SOLE_UP_M, FIRST_LOAD_N, Sample, SwingRecorder,
                                               at_phase, budget, gait, rigid_curve,
                                               rigid_touchdown)
from darwind.sim.physics.ranges import Variant

if TYPE_CHECKING:
    from darwind.experiments.rig import Rig

HIP_ROLL = ROLL[0]
BINS = np.linspace(-HALF_PI, HALF_PI, 25)
WINDOWS = ((-0.2, 0.2), (0.2, 0.6))       # mid-swing, late swing (rad): the budget's


@dataclass(frozen=True, slots=True)
class Plan:
    """Which presets, how long each walk, from when it is measured, how much stiffer the
    diagnostic body's servos are."""

    presets: tuple[str, ...]
    seconds: float
    settle_s: float
    stiff: float


FULL = Plan(("table1", "table2"), 12.0, 4.0, 10.0)
QUICK = Plan(("table1",), 8.0, 4.0, 10.0)


@dataclass(frozen=True, slots=True)
class Landing:
    """One walk's swing feet: where they land and why (phases in rad, heights in mm)."""

    preset: str
    servos: str
    regulation: str            # "off", "on" (from the start) or "on at T s" (switched on then)
    rigid_touchdown_rad: float | None
    rigid_midswing_mm: float
    midswing_mm: float
    highest_mm: float
    lift_rad: float | None
    back_down_rad: float | None
    first_load_rad: float | None
    delta_rad: float | None
    a_adv_rad: float | None
    a_adv_first: str           # the phases of the first a_adv events measured, rad
    a_adv_per_step: float
    b_adv_per_step: float
    phase_gap_rad: float
    stance_roll_sag_deg: float
    stance_roll_torque_nm: float
    stance_roll_gravity_nm: float
    speed_cm_s: float
    step_period_s: float
    step_length_cm: float
    fell: bool


@dataclass(frozen=True, slots=True)
class Loss:
    """What one joint group's tracking takes from the clearance over a window of swing (mm)."""

    preset: str
    servos: str
    window: str
    group: str
    mm: float


def run(plan: Plan, options: Options) -> list[str]:
    """Every preset, both servo bodies, regulation off and on; CSVs, plot, one line each."""
    rows: list[Landing] = []
    losses: list[Loss] = []
    curves: dict[tuple[str, str, str], tuple[np.ndarray, np.ndarray]] = {}
    rigid: dict[str, list[tuple[float, float]]] = {}
    for preset in plan.presets:
        rigid[preset] = curve = rigid_curve(preset)
        stiff = stiffer(plan.stiff)
        for servos, variant in (("P 32", None), (f"{plan.stiff:g}x stiffer", stiff)):
            for reg in ("off", "on", f"on at {plan.settle_s:g} s"):
                row, samples = landing(plan, options, preset, servos, variant, reg, curve)
                rows.append(row)
                curves[(preset, servos, reg)] = _height_curve(samples)
                if reg == "off":
                    losses.extend(_losses(preset, servos, samples))
    csv_path = output_path(options, "experiment-touchdown.csv")
    budget_path = output_path(options, "experiment-touchdown-budget.csv")
    png_path = output_path(options, "experiment-touchdown.png")
    write_csv(csv_path, rows)
    write_csv(budget_path, losses)
    _plot(plan, rigid, curves, png_path)
    return [_describe(r) for r in rows] + [
        f"{x.preset} {x.servos} {x.window}: {x.group} {x.mm:+.1f} mm" for x in losses] + [
        wrote(csv_path, budget_path, png_path)]


def stiffer(factor: float) -> Variant:
    """The nominal body with its servos `factor` times stronger in every respect: the P term,
    the stall torque (so it saturates at the same error) and the back-EMF damping (which is
    stall torque over no-load speed). They sag `factor` times less under a load; their time
    constant (damping over stiffness), and so their lag, stays the MX-28's."""
    nominal = Variant()
    servo = dataclasses.replace(nominal.servo,
                                stiffness_at_p32=nominal.servo.stiffness_at_p32 * factor,
                                stall_torque=nominal.servo.stall_torque * factor)
    return dataclasses.replace(nominal, servo=servo)


def landing(plan: Plan, options: Options, preset: str, servos: str, variant: Variant | None,
          regulation: str, curve: list[tuple[float, float]]) -> tuple[Landing, list[Sample]]:
    """One walk and what its swings show. Regulation "on at T s" walks open loop until
    settle_s, then switches it on, as `darwinctl walk --regulation on` would."""
    recorder = SwingRecorder(plan.settle_s)
    late = regulation.startswith("on at")

    def switch(rig: Rig, t: float) -> bool:
        if late and not rig.loop.cpg.get("regulation") and t >= plan.settle_s - 1e-9:
            rig.loop.walk_set({"regulation": True})
        return False

    result = walk(dataclasses.replace(options, preset=preset), plan.seconds,
                  {"regulation": regulation == "on"}, hooks=[switch, recorder],
                  variant=variant)
    samples = recorder.samples
    params = load_preset(preset)
    floor = float(params["load_threshold_L"]) + float(params["load_hysteresis"]) / 2
    share_on = float(params["load_share_on"])
    found: dict[str, list[float]] = {k: [] for k in ("lift", "down", "load", "delta")}
    highest, sag, torque, gravity = [], [], [], []
    for leg in range(2):
        for swing in _swings(samples, leg):
            marks = _marks(swing, leg, floor, share_on)
            for key, value in marks.items():
                if value is not None:
                    found[key].append(value)
            highest.append(max(s.sole[leg] for s in swing))
        stance = 1 - leg
        for s in samples:
            if abs(s.phase[leg]) < 0.2:          # the other leg at mid-swing
                i = LEG * stance + HIP_ROLL
                sag.append(s.measured[i] - s.target[i])
                torque.append(s.roll_torque[stance])
                gravity.append(s.roll_gravity[stance])
    adv_phases = _event_phases(samples, "a_adv")
    speed, period = gait(recorder)
    span = samples[-1].t - samples[0].t if len(samples) > 1 else 0.0
    steps = max(1.0, 2 * span / period) if period == period else 1.0   # both legs' steps
    gap = [abs(math.remainder(s.phase[1] - s.phase[0], 2 * math.pi)) for s in samples]
    mid_rigid = at_phase(curve, 0.0)
    row = Landing(
        preset, servos, regulation, rigid_touchdown(curve), mid_rigid * 1e3,
        budget(samples, -0.2, 0.2)[3] * 1e3 if samples else float("nan"),
        _mean(highest) * 1e3, _mean_or_none(found["lift"]), _mean_or_none(found["down"]),
        _mean_or_none(found["load"]), _mean_or_none(found["delta"]),
        _mean_or_none(adv_phases), " ".join(f"{p:+.2f}" for p in adv_phases[:6]),
        len(adv_phases) / steps, len(_event_phases(samples, "b_adv")) / steps,
        math.pi - _mean(gap), _mean(sag),
        _mean(torque), _mean(gravity), speed * 100, period, speed * period / 2 * 100,
        result.fell)
    return row, samples


def _swings(samples: list[Sample], leg: int) -> list[list[Sample]]:
    """Each complete swing of a leg (its phase from -pi/2 to pi/2), as its samples."""
    swings: list[list[Sample]] = []
    current: list[Sample] | None = None
    for prev, s in zip(samples, samples[1:]):
        p0, p1 = prev.phase[leg], s.phase[leg]
        if p0 < -HALF_PI <= p1:
            current = []
        if current is not None:
            if p1 > HALF_PI or p1 < p0 - math.pi:      # into stance (or wrapped past it)
                swings.append(current)
                current = None
            else:
                current.append(s)
    return swings


def _marks(swing: list[Sample], leg: int, floor: float, share_on: float
           ) -> dict[str, float | None]:
    """Where in one swing the sole leaves the floor, is back on it, first bears FIRST_LOAD_N,
    and first passes the CPG's touchdown test (above the floor and share_on of the load)."""
    marks: dict[str, float | None] = dict.fromkeys(("lift", "down", "load", "delta"))
    for s in swing:
        p, load = s.phase[leg], s.load[leg]
        total = s.load[0] + s.load[1]
        if marks["lift"] is None and s.sole[leg] > SOLE_UP_M:
            marks["lift"] = p
        if marks["lift"] is None:
            continue
        if marks["down"] is None and s.sole[leg] < SOLE_DOWN_M:
            marks["down"] = p
        if marks["load"] is None and s.force[leg] > FIRST_LOAD_N:
            marks["load"] = p
        if marks["delta"] is None and load > floor and total > 0 and load / total > share_on:
            marks["delta"] = p
    return marks


def _event_phases(samples: list[Sample], mechanism: str) -> list[float]:
    """The phase each leg had when `mechanism` fired on it (the sample before the event's)."""
    out = []
    for prev, s in zip(samples, samples[1:]):
        for leg, side in enumerate(SIDES):
            if f"{mechanism}_{side}" in s.events:
                out.append(prev.phase[leg])
    return out


def _losses(preset: str, servos: str, samples: list[Sample]) -> list[Loss]:
    """The clearance budget of an open-loop walk over WINDOWS."""
    out = []
    for low, high in WINDOWS:
        window = f"swing phase {low:+.1f}..{high:+.1f} rad"
        start, losses, end, truth = budget(samples, low, high)
        out.append(Loss(preset, servos, window, "targets (rigid)", start * 1e3))
        out.extend(Loss(preset, servos, window, f"- {name}", loss * 1e3)
                   for (name, _, _), loss in zip(GROUPS, losses))
        out.append(Loss(preset, servos, window, "= measured positions", end * 1e3))
        out.append(Loss(preset, servos, window, "ground truth", truth * 1e3))
    return out


def _height_curve(samples: list[Sample]) -> tuple[np.ndarray, np.ndarray]:
    """Mean sole height (mm) over both legs' swings, binned by phase."""
    sums, counts = np.zeros(len(BINS) - 1), np.zeros(len(BINS) - 1)
    for s in samples:
        for leg in range(2):
            k = int(np.digitize(s.phase[leg], BINS)) - 1
            if 0 <= k < len(sums):
                sums[k] += s.sole[leg] * 1e3
                counts[k] += 1
    centres = (BINS[:-1] + BINS[1:]) / 2
    return centres, np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)


def _mean(xs: list[float]) -> float:
    return float(np.mean(xs)) if xs else float("nan")


def _mean_or_none(xs: list[float]) -> float | None:
    return float(np.mean(xs)) if xs else None


def _rad(x: float | None) -> str:
    return "none" if x is None else f"{x:+.2f}"


def _describe(r: Landing) -> str:
    return (f"{r.preset}, {r.servos}, regulation {r.regulation}: rigid "
            f"touchdown {_rad(r.rigid_touchdown_rad)} rad ({r.rigid_midswing_mm:.1f} mm at "
            f"mid-swing); sole {r.midswing_mm:.1f} mm at mid-swing (highest {r.highest_mm:.1f}), "
            f"lifts {_rad(r.lift_rad)}, down {_rad(r.back_down_rad)}, 1 N "
            f"{_rad(r.first_load_rad)}, delta {_rad(r.delta_rad)}; a_adv {_rad(r.a_adv_rad)} "
            f"(first {r.a_adv_first or 'none'}; {r.a_adv_per_step:.2f} a step, b_adv "
            f"{r.b_adv_per_step:.2f}), legs {r.phase_gap_rad:.2f} rad off anti-phase; "
            f"stance hip roll sag {r.stance_roll_sag_deg:+.1f} deg (servo "
            f"{r.stance_roll_torque_nm:+.2f} N m, gravity {r.stance_roll_gravity_nm:+.2f}); "
            f"{r.speed_cm_s:+.1f} cm/s, period {r.step_period_s:.2f} s, step "
            f"{r.step_length_cm:.1f} cm{', fell' if r.fell else ''}")


def _plot(plan: Plan, rigid: dict[str, list[tuple[float, float]]],
          curves: dict[tuple[str, str, str], tuple[np.ndarray, np.ndarray]], path: str) -> None:
    fig, axes = figure(len(plan.presets), width=5.5)
    for ax, preset in zip(axes, plan.presets):
        phases, heights = zip(*rigid[preset])
        ax.plot(phases, [h * 1e3 for h in heights], "k-", label="targets, rigid")
        for (p, servos, reg), (x, y) in curves.items():
            if p == preset:
                ax.plot(x, y, "o-" if reg == "off" else "s--", ms=3,
                        label=f"{servos}, regulation {reg}")
        ax.axhline(0.0, color="grey", lw=0.8)
        ax.set(xlabel="swing phase (rad; lift-off -pi/2, touchdown pi/2)",
               ylabel="swing sole's lowest corner above the floor (mm)",
               title=f"{preset}: swing foot height (physics, {plan.seconds:g} s walks)")
        ax.legend(fontsize=7)
    save(fig, path)


EXPERIMENT = Experiment("touchdown", "where the swing foot lands and why: rigid targets, servo "
                        "sag and lag, the contact test (regulation's early touchdown)",
                        FULL, QUICK, run)
