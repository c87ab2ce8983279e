"""render: a strip of frames of a walk, from a camera that follows the robot.

The camera is a free mujoco.MjvCamera (no model change) looking at the torso from ahead and to
the robot's right, closer than the model's follow camera (PhysicsBody.render_view) so that the
robot fills the frame. The frames are evenly spaced over the walk, each stamped with its time,
side by side in one PNG (walk-strip.png). The walk is the preset's, with its own phase
regulation setting unless --regulation says otherwise.

A second, shorter walk with the ball where `darwind run --sim` puts it (DEFAULT_BALL) gives the
README's physics-walk.png: frames from the model's own follow camera (PhysicsBody.render_view)
at VIEW_TIMES_S, and the head camera's last frame turned upright, as the camera source turns it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from darwind.daemon import DEFAULT_BALL
from darwind.experiments.harness import Experiment, Options, output_path, settings, walk, wrote

if TYPE_CHECKING:
    import numpy as np

    from darwind.experiments.rig import Rig

FILENAME = "walk-strip.png"
VIEW_FILENAME = "physics-walk.png"
VIEW_TIMES_S = (2.0, 5.0, 8.0)
VIEW_SIZE = (480, 360)
CAMERA_DISTANCE_M = 0.75
CAMERA_AZIMUTH_DEG = 130.0      # MuJoCo's: 180 would look back along -x from ahead of the robot
CAMERA_ELEVATION_DEG = -12.0
LOOK_BELOW_TORSO_M = 0.08       # aim between the torso and the knees


@dataclass(frozen=True, slots=True)
class Plan:
    """How long to walk, how many frames, each frame's size (px); when the physics-walk views
    are taken (s of walking)."""

    seconds: float
    frames: int
    width: int = 320
    height: int = 240
    views: tuple[float, ...] = VIEW_TIMES_S


FULL = Plan(16.0, 8)
QUICK = Plan(8.0, 6)


class FollowCamera:
    """An offscreen renderer of the body's scene from a free camera aimed at the torso."""

    def __init__(self, model: Any, width: int, height: int) -> None:
        import mujoco
        self._renderer = mujoco.Renderer(model, height, width)
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self._camera.distance = CAMERA_DISTANCE_M
        self._camera.azimuth = CAMERA_AZIMUTH_DEG
        self._camera.elevation = CAMERA_ELEVATION_DEG

    def frame(self, body: Any) -> np.ndarray:
        """The scene now, BGR, the camera aimed at the torso."""
        x, y, z = body.truth_torso_position()
        self._camera.lookat[:] = (x, y, z - LOOK_BELOW_TORSO_M)
        self._renderer.update_scene(body.data, camera=self._camera)
        return self._renderer.render()[:, :, ::-1]

    def close(self) -> None:
        """Release the GL context."""
        self._renderer.close()


class Snapshots:
    """A hook: a FollowCamera frame at each of `times` (s of walking), stamped with it."""

    def __init__(self, times: list[float], width: int, height: int) -> None:
        self.times, self.width, self.height = times, width, height
        self.frames: list[np.ndarray] = []
        self._camera: FollowCamera | None = None

    def __call__(self, rig: Rig, t: float) -> bool:
        """Take the next frame when its time comes; never ends the walk."""
        k = len(self.frames)
        if k < len(self.times) and t >= self.times[k] - 1e-9:
            if self._camera is None:
                self._camera = FollowCamera(rig.truth.model, self.width, self.height)
            self.frames.append(_stamp(self._camera.frame(rig.truth), f"{t:.1f} s"))
        return False

    def close(self) -> None:
        """Release the camera."""
        if self._camera is not None:
            self._camera.close()


class Views:
    """A hook: the follow camera's view at each of `times` (s of walking), then the head
    camera's frame."""

    def __init__(self, times: tuple[float, ...]) -> None:
        self.times = times
        self.frames: list[np.ndarray] = []

    def __call__(self, rig: Rig, t: float) -> bool:
        """Take the next view when its time comes; end the walk after the last (with the head
        camera's frame, upright)."""
        import cv2
        k = len(self.frames)
        if k < len(self.times) and t >= self.times[k] - 1e-9:
            self.frames.append(_stamp(rig.truth.render_view(*VIEW_SIZE), f"t = {t:g} s"))
            if len(self.frames) == len(self.times):
                head = rig.truth.render_head()[::-1, ::-1]    # the camera is mounted upside down
                self.frames.append(_stamp(cv2.resize(head, VIEW_SIZE), "head camera"))
                return True
        return False


def _stamp(frame: np.ndarray, text: str) -> np.ndarray:
    """The frame with `text` written in its top-left corner."""
    import cv2
    out = frame.copy()
    cv2.putText(out, text, (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 2,
                cv2.LINE_AA)
    return out


def run(plan: Plan, options: Options) -> list[str]:
    """Walk, snap the frames, write the strip."""
    import cv2
    import numpy as np
    times = [plan.seconds * k / (plan.frames - 1) for k in range(plan.frames)]
    snaps = Snapshots(times, plan.width, plan.height)
    try:
        w = walk(options, plan.seconds + 0.1, settings(options), hooks=(snaps,))
    finally:
        snaps.close()
    png_path = output_path(options, FILENAME)
    cv2.imwrite(png_path, np.hstack(snaps.frames))
    views = Views(plan.views)
    walk(options, plan.views[-1] + 0.1, settings(options), ball=DEFAULT_BALL, hooks=(views,))
    view_path = output_path(options, VIEW_FILENAME)
    cv2.imwrite(view_path, np.hstack(views.frames))
    return [f"{options.preset}, regulation {'on' if w.regulation else 'off'}: "
            f"{w.forward_m:+.2f} m in {w.seconds:.1f} s, {w.outcome()}; "
            f"{len(snaps.frames)} frames", wrote(png_path, view_path)]


EXPERIMENT = Experiment("render", "a strip of follow-camera frames of a walk (walk-strip.png), "
                        "views of a walk with the ball and the head camera (physics-walk.png)",
                        FULL, QUICK, run, preset="table2")
