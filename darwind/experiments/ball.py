"""ball: follow a ball with the head camera (the paper's 4.4 and Fig. 12); is it reached?

The ball lies at each plan position in turn. The daemon stands the robot up and is put in
ball_follow mode, as `darwinctl mode ball_follow` does; from then on its loop does everything:
head tracking (darwind.behaviour.head), ball following (darwind.behaviour.ball_follow, as
darwind/daemon.yaml configures it), the CPG. Its eyes are the rig's head camera
(darwind.experiments.rig.HeadCamera: at 30 Hz of simulated time the head's view is rendered as
the real camera delivers it, flipped as the camera source flips it and searched with the
daemon's detector, thresholds from calibration/default.yaml), which posts to the daemon's vision
mailbox where the vision process would. The ball is reached when the torso comes within REACH_M
of it (ground distance from the torso's origin to the ball's centre). The daemon itself decides
when it has arrived (ball following's arrival rule: the ball low in the image with the head at
its lowest tilt) and stops the walk; once the walk has come to rest there, the run does what a
person ending the session does, a SIGTERM (the daemon's shutdown: walk settled, then the
crouch), and ends when the daemon's loop returns. So a run shows the approach, the stop at the
ball and the shutdown, and any fall in them; it ends early only at a fall, or at the plan's
timeout. The CSV's a_compass and a_turn are the last the follower commanded; rest_m is the
torso-to-ball distance where the walk came to rest, sigterm_at_s when the stop was asked.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from darwind.experiments.harness import (Experiment, Options, Point, Walk, figure, output_path,
                                         regulation_label, save, settings, walk, write_csv,
                                         wrote)

if TYPE_CHECKING:
    from darwind.experiments.rig import Rig

REACH_M = 0.2
BALL_DISTANCE_M = 0.6
BALL_BEARING_DEG = 25.0
POSITIONS: dict[str, Point] = {           # ahead, BALL_BEARING_DEG to the left and to the right
    name: (BALL_DISTANCE_M * math.cos(math.radians(bearing)),
           BALL_DISTANCE_M * math.sin(math.radians(bearing)))
    for name, bearing in (("ahead", 0.0), ("ahead-left", BALL_BEARING_DEG),
                          ("ahead-right", -BALL_BEARING_DEG))}


@dataclass(frozen=True, slots=True)
class Plan:
    """Which ball positions (names of POSITIONS), how long to follow at most."""

    positions: tuple[str, ...]
    timeout_s: float


@dataclass(frozen=True, slots=True)
class BallRun:
    """One ball-following run."""

    position: str
    ball_x: float                 # where the ball was put, m (world frame: x ahead, y left)
    ball_y: float
    reached: bool
    reached_at_s: float | None
    closest_m: float
    arrived_at_s: float | None    # when the daemon decided the ball was at the feet
    rest_m: float | None          # torso to ball once the walk had stopped there
    sigterm_at_s: float | None
    frames: int
    frames_with_ball: int
    walk: Walk


FULL = Plan(tuple(POSITIONS), 90.0)
QUICK = Plan(tuple(POSITIONS), 30.0)


class Ruler:
    """A hook: ground truth, the experiment's ruler: the ball's path, the closest torso-to-ball
    ground distance, when it first came within REACH_M, when the daemon arrived, where it came
    to rest; then the SIGTERM."""

    def __init__(self) -> None:
        self.closest = math.inf
        self.reached_at: float | None = None
        self.arrived_at: float | None = None
        self.rest: float | None = None
        self.sigterm_at: float | None = None
        self.ball_path: list[Point] = []
        self.frames = self.frames_with_ball = 0
        self._ball_id: int | None = None
        self._camera_at_start: tuple[int, int] | None = None

    def __call__(self, rig: Rig, t: float) -> bool:
        """Measure this cycle; at rest by the ball, ask the daemon to stop. Never ends the run
        itself: the daemon's loop returns once it has crouched."""
        body = rig.truth
        if self._ball_id is None:
            self._ball_id = body.model.body("ball").id
        bx, by = (float(v) for v in body.data.xpos[self._ball_id][:2])
        tx, ty, _ = body.truth_torso_position()
        self.ball_path.append((bx, by))
        distance = math.hypot(bx - tx, by - ty)
        self.closest = min(self.closest, distance)
        camera = rig.camera
        if camera is not None:          # the frames taken while following, not standing up
            if self._camera_at_start is None:
                self._camera_at_start = (camera.frames, camera.frames_with_ball)
            self.frames = camera.frames - self._camera_at_start[0]
            self.frames_with_ball = camera.frames_with_ball - self._camera_at_start[1]
        if distance < REACH_M and self.reached_at is None:
            self.reached_at = t
        loop = rig.loop
        if self.arrived_at is None and loop.follower.arrived:
            self.arrived_at = t
        if self.arrived_at is not None and self.sigterm_at is None and loop.gait.stopped:
            self.rest, self.sigterm_at = distance, t
            rig.daemon.request_stop("the ball experiment is over")
        return False


def run(plan: Plan, options: Options) -> list[str]:
    """Follow the ball from each position; CSV, top-down plot, one line per run."""
    rows, paths, balls = [], [], []
    for name in plan.positions:
        position = POSITIONS[name]
        ruler = Ruler()
        path: list[Point] = []
        w = walk(options, plan.timeout_s, settings(options), ball=position, hooks=(ruler,),
                 mode="ball_follow", path=path)
        rows.append(BallRun(name, position[0], position[1], ruler.reached_at is not None,
                            ruler.reached_at, ruler.closest, ruler.arrived_at, ruler.rest,
                            ruler.sigterm_at, ruler.frames, ruler.frames_with_ball, w))
        paths.append(path)
        balls.append(ruler.ball_path)
    csv_path = output_path(options, "experiment-ball.csv")
    png_path = output_path(options, "experiment-ball.png")
    write_csv(csv_path, rows)
    _plot(rows, paths, balls, plan, options, png_path)
    return [_describe(r) for r in rows] + [wrote(csv_path, png_path)]


def _describe(r: BallRun) -> str:
    head = f"ball {r.position:>11} ({r.ball_x:.2f}, {r.ball_y:+.2f}) m: "
    result = (f"reached at {r.reached_at_s:.1f} s" if r.reached
              else f"not reached, closest {r.closest_m:.2f} m")
    rest = ("" if r.arrived_at_s is None else f", the daemon arrived at {r.arrived_at_s:.1f} s"
            + ("" if r.rest_m is None else f" and stood {r.rest_m:.2f} m from it"))
    stop = ("" if r.sigterm_at_s is None else
            f"; SIGTERM at {r.sigterm_at_s:.1f} s: " + ("fell" if r.walk.fell else "crouched"))
    fell = f", fell at {r.walk.fell_at_s:.1f} s" if r.walk.fell else ""
    return (head + result + rest + stop + fell
            + f"; ball seen in {r.frames_with_ball} of {r.frames} frames")


def _plot(rows: list[BallRun], paths: list[list[Point]], balls: list[list[Point]], plan: Plan,
          options: Options, path: str) -> None:
    import matplotlib.patches as patches
    fig, (ax,) = figure(1, width=6.0, height=5.5)
    for r, p, b in zip(rows, paths, balls):
        line, = ax.plot([q[0] for q in p], [q[1] for q in p],
                        label=f"{r.position}: " + ("reached" if r.reached else "not reached")
                              + ("" if r.rest_m is None else f", stood {r.rest_m:.2f} m away")
                              + (" (fell)" if r.walk.fell else ""))
        colour = line.get_color()
        ax.add_patch(patches.Circle((r.ball_x, r.ball_y), REACH_M, fill=False, ls=":",
                                    color=colour))
        ax.plot([r.ball_x], [r.ball_y], "o", color=colour, ms=8)
        if b:
            ax.plot([b[-1][0]], [b[-1][1]], "x", color=colour, ms=8)
    ax.set(xlabel="x (m)", ylabel="y (m, + = left)", aspect="equal",
           title=f"{options.preset}, {regulation_label(rows[0].walk.regulation)}: torso paths "
                 f"following the ball\n(o ball placed, "
                 f"x ball at the end, dotted {REACH_M:g} m; at most {plan.timeout_s:g} s)",
           xlim=(-0.1, 0.8), ylim=(-0.5, 0.5))
    ax.legend(fontsize=7, loc="lower left")
    save(fig, path)


EXPERIMENT = Experiment("ball", "follow the ball with the head camera from three positions "
                        "(4.4, Fig. 12)", FULL, QUICK, run, preset="table2")
