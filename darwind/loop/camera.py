"""Camera liveness: the camera_lost fault from what vision says and how long it stays silent, and
the gaze vision is told (where the head points, so that a synthetic camera's view follows it).

camera_lost is up while vision reports LOST, or has sent nothing for the head's max_silence_s
(VISION_START_S before its first message: spawning, imports, opening the camera), and clears
with the next frame. Ball following stops by itself on the same evidence
(darwind.behaviour.head.BallPresence); every other mode carries on.
"""

from __future__ import annotations

import math
from typing import Callable, Sequence

from darwind.loop.faults import CAMERA_LOST, Faults
from darwind.vision.observation import Observation, Status

VISION_START_S = 10.0  # silence allowed before vision's first message (spawn, imports, open)


class CameraWatch:
    """Watches one vision process once `attach`ed; before that, `step` is never called."""

    __slots__ = ("faults", "dt", "max_silence_s", "pan_slot", "tilt_slot", "set_gaze",
                 "frames", "_gaze_sent", "_silence", "_heard")

    def __init__(self, faults: Faults, dt: float, max_silence_s: float,
                 head_slots: tuple[int, int]) -> None:
        """`head_slots`: where head pan and tilt are in the loop's targets (-1: no head)."""
        self.faults = faults
        self.dt = dt
        self.max_silence_s = max_silence_s
        self.pan_slot, self.tilt_slot = head_slots
        self.set_gaze: Callable[[float, float], None] | None = None
        self.frames = 0   # frames vision has reported on (ball or not), for `status`
        self._gaze_sent = (math.nan, math.nan)
        self._silence = 0.0
        self._heard = False

    def attach(self, set_gaze: Callable[[float, float], None]) -> None:
        """A vision process now feeds the loop: `set_gaze(pan, tilt)` (never blocking) gets
        the head goals whenever they change; its silence is counted from now."""
        self.set_gaze = set_gaze
        self._gaze_sent = (math.nan, math.nan)
        self._silence = 0.0
        self._heard = False

    def step(self, obs: Observation | None, targets: Sequence[float]) -> None:
        """One cycle: the gaze out (if the head moved), this cycle's message (or silence) in."""
        if self.pan_slot >= 0 and self.set_gaze is not None:
            gaze = (targets[self.pan_slot], targets[self.tilt_slot])
            if gaze != self._gaze_sent:
                self.set_gaze(*gaze)
                self._gaze_sent = gaze
        faults = self.faults
        if obs is None:
            self._silence += self.dt
            limit = self.max_silence_s if self._heard else VISION_START_S
            # between the LOST reports of a camera being retried, keep the reason they gave
            if self._silence > limit and not faults.bits & CAMERA_LOST:
                faults.raise_("camera_lost", f"no message from vision for more than {limit:g} s")
        elif obs.status is Status.LOST:
            self._silence, self._heard = 0.0, True
            faults.raise_("camera_lost", obs.reason or "vision reports the camera lost")
        else:
            self._silence, self._heard = 0.0, True
            self.frames += 1
            if faults.bits & CAMERA_LOST:
                faults.clear("camera_lost")
