"""The experiments' shared harness: one walk of the daemon on the physics robot, its measurement.

``walk()`` builds the robot in the loop (darwind.experiments.rig.Rig: the daemon as shipped, on
a simulated clock, in lockstep with the MuJoCo body through the in-process bus), lets the daemon
stand the robot up from its crouch in the preset's offset posture (its start-up: 3 s) and stand
still 1 s, sets the experiment's CPG
values as `darwinctl walk --compass ...` would, starts the walk (or ball following) and runs it
for a time, calling hooks after every cycle (a push, a camera, a ruler). ``Walk`` is what the
body's ground truth says the walk did. "Fell" is the torso tilted past 60 degrees; a robot that
fell while the daemon stood it up (on a steep slope), fell at 0 s and walked 0 s. After a fall
the run goes on until the daemon has put the robot in its safe state (its own fall detection),
at most FALL_GRACE_S: ``safe_at_s`` says when it did. A daemon that goes safe without a fall
ends the walk there.

Step period: the mean time between the left leg's mid-swings (its phase crossing 0 upwards);
step length: the distance walked per step, half a period's worth of forward speed.
"""

from __future__ import annotations

import csv
import math
import os
from dataclasses import dataclass, fields, is_dataclass
from typing import TYPE_CHECKING, Any, Callable, Mapping, Protocol, Sequence

from darwind.telemetry.record import FAULT_BITS
from darwind.ticker import CYCLE_S

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from darwind.experiments.rig import Rig
    from darwind.sim.physics.ranges import Variant

FALLEN_UPRIGHT = 0.5     # cosine of the torso's tilt: past 60 degrees is a fall
FALL_GRACE_S = 1.0       # after a fall, how long the daemon gets to notice it

Params = Mapping[str, Any]
Point = tuple[float, float]


@dataclass(frozen=True, slots=True)
class Options:
    """What every experiment is run with (the command line's options)."""

    preset: str = "table1"
    output: str = "."
    regulation: bool | None = None   # one-condition experiments: None = the experiment's default
    engine: str = "cpg"              # the gait engine the daemon walks with (daemon.yaml)


@dataclass(frozen=True, slots=True)
class Experiment:
    """One experiment: its name, a one-line summary, its full and --quick plans, and its run."""

    name: str
    summary: str
    full: Any
    quick: Any
    run: Callable[[Any, Options], list[str]]
    preset: str = "table1"      # the paper's table for it: Table 1 in simulation, 2 on the robot
    published_regulation: bool | None = None   # --regulation of the run docs/ shows (`all`)


@dataclass(frozen=True, slots=True)
class Walk:
    """One walk's outcome, from the physics body's ground truth (x forward, y left, m)."""

    a_compass: float
    a_turn: float
    regulation: bool
    seconds: float
    forward_m: float
    sideways_m: float
    speed_m_s: float
    step_period_s: float
    step_length_m: float
    yaw_rate_deg_s: float
    fell_at_s: float | None
    safe_at_s: float | None     # when the daemon put the robot in its safe state, if it did

    @property
    def fell(self) -> bool:
        """Whether the walk ended in a fall."""
        return self.fell_at_s is not None

    def outcome(self) -> str:
        """'walked T s', 'fell at T s', 'fell standing' (while the daemon stood it up) or
        'stopped by the daemon at T s' (its safe state without a fall), for reports."""
        if self.fell_at_s is None:
            if self.safe_at_s is not None:
                return f"stopped by the daemon at {self.safe_at_s:.2f} s"
            return f"walked {self.seconds:.0f} s"
        return "fell standing" if self.fell_at_s == 0.0 else f"fell at {self.fell_at_s:.2f} s"


class Hook(Protocol):
    """Called after every cycle of a walk with the walk's time (s since it started); returns
    True to end the walk there."""

    def __call__(self, rig: Rig, t: float) -> bool: ...


def fallen(rig: Rig) -> bool:
    """Whether the torso has tilted past 60 degrees (ground truth)."""
    return rig.truth.truth_upright() < FALLEN_UPRIGHT


class Track:
    """The walk so far, from ground truth: start, heading turned, torso path, mid-swing times,
    the fall and the daemon's safe state."""

    def __init__(self, rig: Rig) -> None:
        x, y, _ = rig.truth.truth_torso_position()
        self.start = (x, y)
        self.t0 = rig.time
        self.t = 0.0
        self.path: list[Point] = [(0.0, 0.0)]
        self.turned = 0.0
        self._yaw = rig.truth.truth_yaw()
        self._phase = rig.loop.gait.phases[0]
        self.midswings: list[float] = []
        self.fell_at: float | None = None
        self.safe_at: float | None = None

    def update(self, rig: Rig) -> None:
        """Account for the cycle just run."""
        self.t = rig.time - self.t0
        loop = rig.loop
        # the safe state of supervision: after a fall, or without a stop request (SIGTERM's
        # shutdown also ends in the safe state, on purpose)
        if self.safe_at is None and loop.mode == "safe" and (
                loop.faults & FAULT_BITS["fall"] or not rig.daemon.stop.is_set()):
            self.safe_at = self.t
        if self.fell_at is not None:
            return
        body = rig.truth
        yaw = body.truth_yaw()
        self.turned += math.remainder(yaw - self._yaw, 2.0 * math.pi)
        self._yaw = yaw
        x, y, _ = body.truth_torso_position()
        self.path.append((x - self.start[0], y - self.start[1]))
        phase = rig.loop.gait.phases[0]
        if self._phase < 0.0 <= phase and phase - self._phase < math.pi:
            self.midswings.append(self.t)
        self._phase = phase
        if fallen(rig):
            self.fell_at = self.t

    @property
    def over(self) -> bool:
        """Nothing more to measure: the daemon is in its safe state, or a fall has had its
        grace."""
        if self.fell_at is None:
            return self.safe_at is not None
        return self.safe_at is not None or self.t >= self.fell_at + FALL_GRACE_S

    def step_period(self, nominal: float) -> float:
        """Mean time between mid-swings of the left leg; `nominal` with fewer than two."""
        m = self.midswings
        return (m[-1] - m[0]) / (len(m) - 1) if len(m) >= 2 else nominal

    def result(self, rig: Rig) -> Walk:
        """The walk as a record (up to the fall, or the safe state without one)."""
        loop = rig.loop
        gait = loop.gait
        t = self.fell_at if self.fell_at is not None else (
            self.safe_at if self.safe_at is not None else self.t)
        span = max(t, CYCLE_S)
        forward, sideways = self.path[-1]
        speed = forward / span
        period = self.step_period(nominal_period(gait))
        compass, turn, _ = gait.walk_command()
        return Walk(compass, turn, gait is loop.cpg and bool(loop.cpg.get("regulation")), t,
                    forward, sideways, speed, period,
                    speed * period / 2.0, math.degrees(self.turned) / span, self.fell_at,
                    self.safe_at)


def nominal_period(gait: Any) -> float:
    """The engine's step cycle as its parameters set it: the CPG's 2 pi / omega, the ZMP
    walker's cycle_period (s)."""
    if gait.name == "cpg":
        return 2.0 * math.pi / float(gait.get("omega"))
    return float(gait.get("cycle_period"))


def walk(options: Options, seconds: float, values: Params | None = None, *,
         slope_deg: float = 0.0, ball: Point | None = None, hooks: Sequence[Hook] = (),
         mode: str = "walk", path: list[Point] | None = None,
         on_rig: Callable[[Rig], None] | None = None, variant: Variant | None = None) -> Walk:
    """Stand, set `values` (settings(): the CPG's names), start walking (or the daemon's `mode`,
    e.g. ball_follow with the head camera), run `seconds` or until a fall, the daemon's safe
    state or a hook ends it; the torso's path relative to its start into `path`. `on_rig` is
    called with the standing rig before the walk starts; `variant` is the body's uncertain
    parameters (default: the nominal body)."""
    from darwind.experiments.rig import Rig
    rig = Rig(options.preset, engine=options.engine, slope_deg=slope_deg, ball=ball,
              variant=variant)
    try:
        if mode == "ball_follow":
            rig.attach_camera()
        stood = rig.stand() and not fallen(rig)
        if not stood and not (fallen(rig) or rig.loop.faults & FAULT_BITS["fall"]):
            raise RuntimeError(f"the daemon did not stand the robot up: mode {rig.loop.mode}, "
                               f"faults {rig.loop.fault_text or 'none'}")
        if on_rig is not None:
            on_rig(rig)
        loop = rig.loop
        loop.walk_set(dict(values or {}))
        track = Track(rig)
        if not stood:                    # it fell while the daemon stood it up
            track.fell_at = 0.0
            return track.result(rig)
        if mode == "walk":
            loop.walk_start()
        else:
            loop.set_mode(mode)
        ended = [False]

        def each_cycle(r: Rig) -> bool:
            track.update(r)
            if track.fell_at is None and any([hook(r, track.t) for hook in hooks]):
                ended[0] = True                       # a list above: every hook runs
            return ended[0] or track.over

        rig.each_cycle.append(each_cycle)
        rig.run(seconds + FALL_GRACE_S, until=lambda: track.fell_at is None
                and track.t >= seconds - 1e-9)
        if path is not None:
            path.extend(track.path)
        return track.result(rig)
    finally:
        rig.close()


def settings(options: Options, **values: Any) -> dict[str, Any]:
    """The CPG values a walk sets over the preset: the --regulation choice (if any), then
    `values`."""
    out: dict[str, Any] = {}
    if options.regulation is not None:
        out["regulation"] = options.regulation
    out.update(values)
    return out


# --- files ---------------------------------------------------------------------------------------

def output_path(options: Options, filename: str) -> str:
    """Where `filename` goes (the output directory, created)."""
    os.makedirs(options.output, exist_ok=True)
    return os.path.join(options.output, filename)


def _flat_row(row: Any) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for f in fields(row):
        value = getattr(row, f.name)
        out.update(_flat_row(value) if is_dataclass(value) else {f.name: value})
    return out


def write_csv(path: str, rows: Sequence[Any]) -> None:
    """Dataclass rows as CSV, one column per field; a nested dataclass's fields inline."""
    flat = [_flat_row(row) for row in rows]
    names = list(flat[0]) if flat else []
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=names)
        writer.writeheader()
        writer.writerows(flat)


def figure(ncols: int, width: float = 5.0, height: float = 4.0) -> tuple[Figure, list[Any]]:
    """A matplotlib figure (Agg, no display) with `ncols` axes side by side."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, ncols, figsize=(width * ncols, height), squeeze=False)
    return fig, list(axes[0])


def save(fig: Figure, path: str) -> None:
    """Grid the axes, lay out, write the PNG, free the figure."""
    import matplotlib.pyplot as plt
    for ax in fig.axes:
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def regulation_label(on: bool) -> str:
    """Legend text for a phase regulation condition."""
    return f"phase regulation {'on' if on else 'off'}"


REGULATION_STYLE = {False: "o-", True: "s--"}   # the paper's circles (off) and crosses (on)


def mark_falls(ax: Any, xs: Sequence[float], ys: Sequence[float],
               walks: Sequence[Walk]) -> None:
    """Write 'fell' next to the points whose walk fell."""
    for x, y, w in zip(xs, ys, walks):
        if w.fell:
            ax.annotate("fell", (x, y), fontsize=7, color="red")


def wrote(*paths: str) -> str:
    """The report line naming the files written."""
    return "wrote " + ", ".join(paths)
