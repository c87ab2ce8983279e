"""getup: pushed over forward and backward, the daemon gets the robot up and it walks again.

Each trial is the daemon as shipped on the physics robot (darwind.experiments.rig.Rig): it
stands the robot up from its crouch, and then a hand pushes the trunk over PUSH_S, straight
forward or back within a spread, with an impulse drawn from the trial's random seed, at a moment
drawn from it too. The daemon does the rest by itself: its fall detection
(darwind.behaviour.fall) puts it in
the safe state, and then ``fall.recover`` decides. With ``auto`` the loop begins the get-up at
once; with ``command`` the trial sends ``getup`` the cycle it sees the fall fault, as a script
watching ``status`` would (darwinctl getup). The loop waits until the robot lies still, plays
the get-up motion its accelerometer asks for (darwind.motion.getup), moves to the offset
posture and stands in mode idle. The trial then waits STAND_STILL_S, as `Rig.stand` does after
start-up, starts the walk with the preset's parameters (walk.start) and lets it walk WALK_S.

Ground truth judges and nothing of the daemon reads it: the robot got up when, within
GETUP_BUDGET_S of the fall's detection, the daemon stands it in mode idle with every joint within
STAND_TOLERANCE_DEG of the offset posture and the trunk within UPRIGHT_TILT_DEG of upright;
it walked when the trunk never tilted past 60 degrees during the walk and the daemon never went
to its safe state.

`darwind experiment getup` runs the trials (experiment-getup.csv, one row each), plots the
trunk's tilt from each push until the walk (experiment-getup.png) and writes a strip of frames
of the first forward get-up from the follow camera (getup-strip.png).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Callable, Sequence

from darwind.experiments.harness import (Experiment, Options, fallen, figure, output_path, save,
                                         write_csv, wrote)
from darwind.loop.commands import GetUp, WalkStart
from darwind.telemetry.record import FAULT_BITS

if TYPE_CHECKING:
    from darwind.experiments.rig import Rig

PUSH_S = 0.1
GETUP_BUDGET_S = 10.0          # from the fall's detection to standing
STAND_STILL_S = 1.0            # standing still after getting up, before the walk
WALK_S = 5.0
STAND_TOLERANCE_DEG = 5.0
UPRIGHT_TILT_DEG = 20.0
DIRECTIONS = ("forward", "backward")
_FALL = FAULT_BITS["fall"]


@dataclass(frozen=True, slots=True)
class Push:
    """How the hand pushes: the impulse's range (N s, over PUSH_S), its bearing's spread around
    straight forward or back (deg), and its moment (s after the daemon stood the robot up)."""

    impulse_ns: tuple[float, float] = (1.5, 3.0)
    spread_deg: float = 20.0
    at_s: tuple[float, float] = (0.0, 0.5)


@dataclass(frozen=True, slots=True)
class Plan:
    """Seeds per direction, how the hand pushes, and the strip's frames."""

    seeds: int
    push: Push = Push()
    strip_every_s: float = 0.75
    strip_frames: int = 10


FULL = Plan(10)
QUICK = Plan(2)


@dataclass
class Trial:
    """One push-over, get-up and walk, as ground truth saw it (times in s)."""

    direction: str
    seed: int
    recover: str
    impulse_ns: float
    bearing_deg: float
    fall_detected_s: float | None   # after the push
    lying: str | None               # what the daemon's get-up found
    motion: str | None              # the get-up motion it played
    up_after_s: float | None        # from the fall's detection to standing idle
    stand_error_deg: float | None   # the joint farthest from the offset posture then
    stand_tilt_deg: float | None    # the trunk's tilt then
    got_up: bool
    walked_s: float                 # of WALK_S, until a fall or the daemon's safe state
    walked_m: float                 # how far the torso went meanwhile (m, on the floor)
    walked: bool
    why: str = ""
    trace: list[tuple[float, float, str]] = field(default_factory=list, repr=False)

    @property
    def ok(self) -> bool:
        """Got up within the budget and then walked WALK_S without falling."""
        return self.got_up and self.walked


def tilt_deg(rig: Rig) -> float:
    """The trunk's tilt from upright (ground truth)."""
    return math.degrees(math.acos(max(-1.0, min(1.0, rig.truth.truth_upright()))))


def push_of(seed: int, direction: str, push: Push = Push()) -> tuple[float, float, float]:
    """The seed's push: (impulse N s, bearing deg off the heading, moment s)."""
    import numpy as np
    rng = np.random.default_rng(seed)
    impulse = float(rng.uniform(*push.impulse_ns))
    bearing = ((0.0 if direction == "forward" else 180.0)
               + float(rng.uniform(-push.spread_deg, push.spread_deg)))
    return impulse, bearing, float(rng.uniform(*push.at_s))


def run_trial(seed: int, direction: str, *, recover: str = "auto", push: Push = Push(),
              preset: str | None = None,
              watch: Callable[[Rig, float], object] | None = None) -> Trial:
    """Push the robot over `direction` ("forward" or "backward"), let the daemon get it up with
    `fall.recover` `recover` ("auto" or "command"), then walk; `watch(rig, t)` is called after
    every cycle from the push on (t: s since the push)."""
    from darwind.experiments.rig import Rig
    if direction not in DIRECTIONS:
        raise ValueError(f"direction {direction!r} is not one of {', '.join(DIRECTIONS)}")
    if recover not in ("auto", "command"):
        raise ValueError(f"recover {recover!r}: a trial gets up with auto or command")
    impulse, bearing, at = push_of(seed, direction, push)
    rig = Rig(preset, seed=seed, config=_recovering(recover))
    trial = Trial(direction, seed, recover, round(impulse, 3), round(bearing, 1), None, None,
                  None, None, None, None, False, 0.0, 0.0, False)
    try:
        rig.standing()
        rig.run(at)
        _push(rig, impulse, bearing)
        pushed_at = rig.time
        _get_up(rig, trial, pushed_at, watch)
        if trial.got_up:
            _walk(rig, trial, pushed_at, watch)
        return trial
    finally:
        rig.close()


def _recovering(recover: str) -> Any:
    """The daemon's configuration with fall.recover `recover`."""
    from darwind.config import load_config
    config = load_config()
    return dataclasses.replace(config, fall=dataclasses.replace(config.fall, recover=recover))


def _push(rig: Rig, impulse_ns: float, bearing_deg: float) -> None:
    angle = rig.truth.truth_yaw() + math.radians(bearing_deg)
    force = impulse_ns / PUSH_S
    rig.truth.push((force * math.cos(angle), force * math.sin(angle), 0.0), PUSH_S)


def _get_up(rig: Rig, trial: Trial, t0: float,
            watch: Callable[[Rig, float], object] | None) -> None:
    """From the push (at `t0`) until the daemon stands the robot idle again, or the budget is
    spent, or it has given up (back in its safe state, the get-up not possible)."""
    loop = rig.loop
    state: dict[str, float] = {}

    def each(r: Rig) -> bool:
        t = r.time - t0
        if watch is not None:
            watch(r, t)
        trial.trace.append((round(t, 3), round(tilt_deg(r), 1), loop.mode))
        if "detected" not in state:
            if loop.faults & _FALL:
                state["detected"] = t
                if trial.recover == "command":
                    loop.inbox.submit(GetUp())
            return t > 3.0          # pushed, and not fallen within 3 s: no trial
        if loop.player.lying is not None:
            trial.lying = loop.player.lying
        if loop.player.playing is not None:
            trial.motion = loop.player.playing
        standing = loop.mode == "idle" and not loop.faults & _FALL
        gave_up = (loop.mode == "safe" and not loop.player.busy
                   and t - state["detected"] > 0.1)    # lying on a side, never still
        return standing or gave_up or t - state["detected"] > GETUP_BUDGET_S

    rig.run(3.0 + GETUP_BUDGET_S + 1.0, until=lambda: each(rig))
    detected = state.get("detected")
    if detected is None:
        trial.why = "did not fall"
        return
    trial.fall_detected_s = round(detected, 3)
    t = rig.time - t0
    if loop.mode != "idle" or loop.faults & _FALL:
        trial.why = (loop.player.outcome if loop.mode == "safe" and loop.player.outcome
                     else f"not standing {GETUP_BUDGET_S:g} s after the fall (mode "
                          f"{loop.mode})")
        return
    trial.up_after_s = round(t - detected, 3)
    stance = loop.stance()
    trial.stand_error_deg = round(max(abs(a - b) for a, b in
                                      zip(loop.body.frame.measured, stance)), 2)
    trial.stand_tilt_deg = round(tilt_deg(rig), 1)
    trial.got_up = (trial.up_after_s <= GETUP_BUDGET_S
                    and trial.stand_error_deg <= STAND_TOLERANCE_DEG
                    and trial.stand_tilt_deg <= UPRIGHT_TILT_DEG)
    if not trial.got_up:
        trial.why = (f"standing but {trial.stand_error_deg:g} deg off the offset posture"
                     if trial.stand_error_deg > STAND_TOLERANCE_DEG else
                     f"standing but tilted {trial.stand_tilt_deg:g} deg")


def _walk(rig: Rig, trial: Trial, t0: float,
          watch: Callable[[Rig, float], object] | None) -> None:
    """Stand still a moment, then walk WALK_S with the preset's parameters (`t0`: the push)."""
    loop = rig.loop
    start: dict[str, float] = {}

    def each(r: Rig) -> bool:
        t = r.time - t0
        if watch is not None:
            watch(r, t)
        trial.trace.append((round(t, 3), round(tilt_deg(r), 1), loop.mode))
        return "walk" in start and (fallen(r) or loop.mode == "safe")

    rig.run(STAND_STILL_S, until=lambda: each(rig))
    loop.inbox.submit(WalkStart())     # what darwinctl walk start sends
    start["walk"] = rig.time
    x0, y0, _ = rig.truth.truth_torso_position()
    rig.run(WALK_S, until=lambda: each(rig))
    trial.walked_s = round(rig.time - start["walk"], 3)
    x, y, _ = rig.truth.truth_torso_position()
    trial.walked_m = round(math.hypot(x - x0, y - y0), 3)
    trial.walked = not fallen(rig) and loop.mode != "safe" and trial.walked_s >= WALK_S - 1e-6
    if not trial.walked:
        trial.why = (f"fell {trial.walked_s:.2f} s into the walk" if fallen(rig) else
                     f"the daemon stopped the walk at {trial.walked_s:.2f} s: "
                     f"{loop.fault_text or loop.mode}")


def run_trials(seeds: Sequence[int], direction: str, **kwargs: Any) -> list[Trial]:
    """One trial per seed."""
    return [run_trial(seed, direction, **kwargs) for seed in seeds]


def summary(direction: str, trials: Sequence[Trial]) -> str:
    """'forward: 10/10 got up (5.62 .. 5.87 s after the fall), 10/10 then walked 5 s'."""
    up = sorted(t.up_after_s for t in trials if t.got_up and t.up_after_s is not None)
    walked = sum(t.ok for t in trials)
    span = f" ({up[0]:.2f} .. {up[-1]:.2f} s after the fall)" if up else ""
    return (f"{direction}: {len(up)}/{len(trials)} got up within {GETUP_BUDGET_S:g} s{span}, "
            f"{walked}/{len(trials)} then walked {WALK_S:g} s")


def describe(trial: Trial) -> str:
    """One trial for people."""
    head = (f"{trial.direction:>8} seed {trial.seed}: {trial.impulse_ns:.2f} N s at "
            f"{trial.bearing_deg:6.1f} deg, ")
    if trial.ok:
        return head + (f"lying on the {trial.lying}, {trial.motion}: up "
                       f"{trial.up_after_s:.2f} s after the fall, walked {WALK_S:g} s "
                       f"({trial.walked_m:.2f} m)")
    return head + f"NOT OK ({trial.why})"


# ---- the experiment --------------------------------------------------------------------------

@dataclass(frozen=True, slots=True)
class Row:
    """A trial as a CSV row."""

    direction: str
    seed: int
    recover: str
    impulse_ns: float
    bearing_deg: float
    fall_detected_s: float | None
    lying: str | None
    motion: str | None
    up_after_s: float | None
    stand_error_deg: float | None
    stand_tilt_deg: float | None
    got_up: bool
    walked_s: float
    walked_m: float
    walked: bool
    why: str


def run(plan: Plan, options: Options) -> list[str]:
    """Every trial; the CSV, the tilt plot and the strip of the first forward get-up."""
    from darwind.experiments.render import Snapshots
    times = [plan.strip_every_s * k for k in range(plan.strip_frames)]
    snaps = Snapshots(times, 320, 240)
    trials: dict[str, list[Trial]] = {}
    try:
        for direction in DIRECTIONS:
            trials[direction] = [
                run_trial(seed, direction, push=plan.push, preset=options.preset,
                          watch=snaps if direction == "forward" and seed == 0 else None)
                for seed in range(plan.seeds)]
    finally:
        snaps.close()
    every = [t for d in DIRECTIONS for t in trials[d]]
    csv_path = output_path(options, "experiment-getup.csv")
    png_path = output_path(options, "experiment-getup.png")
    strip_path = output_path(options, "getup-strip.png")
    write_csv(csv_path, [Row(**{f.name: getattr(t, f.name) for f in dataclasses.fields(Row)})
                         for t in every])
    _plot(trials, options, png_path)
    _strip(snaps.frames, strip_path)
    return ([describe(t) for t in every] + [summary(d, trials[d]) for d in DIRECTIONS]
            + [wrote(csv_path, png_path, strip_path)])


def _strip(frames: list[Any], path: str) -> None:
    import cv2
    import numpy as np
    if frames:
        cv2.imwrite(path, np.hstack(frames))


def _plot(trials: dict[str, list[Trial]], options: Options, path: str) -> None:
    fig, axes = figure(len(DIRECTIONS), width=6.0)
    for ax, direction in zip(axes, DIRECTIONS):
        for t in trials[direction]:
            if not t.trace:
                continue
            shift = t.fall_detected_s or 0.0
            xs = [p[0] - shift for p in t.trace]
            ax.plot(xs, [p[1] for p in t.trace], lw=0.8, color="C0" if t.ok else "C3",
                    alpha=0.8)
        ax.axvline(GETUP_BUDGET_S, color="k", ls="--", lw=0.8)
        ax.set(xlabel="time from the fall's detection (s)", ylabel="trunk tilt (deg)",
               title=f"pushed {direction} ({options.preset}): "
                     f"{sum(t.ok for t in trials[direction])}/{len(trials[direction])} up "
                     f"and walked {WALK_S:g} s")
    save(fig, path)


EXPERIMENT = Experiment("getup", "pushed over forward and backward, the daemon gets up and walks "
                        f"{WALK_S:g} s", FULL, QUICK, run, preset="table2")
