"""The loop's motion mode as a pure object: one motion played, or a get-up after a fall.

The loop (darwind.loop) owns one ``MotionPlayer`` and steps it every cycle while its mode is
"motion", as it steps the CPG while walking; the player does no I/O and knows no clock.
``step(dt, imu, targets)`` writes the joints the motion drives into ``targets`` and answers
RUNNING, DONE (the motion has ended, or the get-up motion brought the robot to its feet) or
STUCK (a get-up that cannot be done: the robot lies on a side, or never lies still). ``gains``
is the P gain of every joint this cycle, a new tuple only when it changes (the loop writes the
servos then); once the player has ended it is ``base_gains``, the daemon's own.

- ``play(name, start)``: a motion from the library, from the present targets ``start``; the
  first move is rate-limited to ``max_start_speed_dps`` (darwind.motion.playback).
- ``get_up()``: wait until the robot lies still (the gyro below ``Settle.still_dps`` for
  ``Settle.still_s``), then choose from the accelerometer how it lies (darwind.motion.getup)
  and play that get-up motion. Lying upright (a fall that never went down, an estop) it is DONE
  at once: the loop stands the robot up as it does at start-up.
- ``stop()``: a motion takes its exit links (the current pass plays out, as ROBOTIS's Action::Stop;
  a get-up has none, so it plays on); ``abort()`` ends it at once (an estop, a fall, ``motion.stop``
  with brake) and writes nothing more, so the caller owns the targets that very cycle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

from darwind.motion.getup import GETUP_MOTION, UPRIGHT, lying_on
from darwind.motion.model import Motion
from darwind.motion.playback import Playback
from darwind.robot.joints import Joint

RUNNING, DONE, STUCK = "running", "done", "stuck"
MOTION, GETUP = "motion", "getup"                 # what the player is doing (its `kind`)
SETTLING, PLAYING = "settling", "playing"         # a get-up's phases (a motion only plays)


@dataclass(frozen=True, slots=True)
class Settle:
    """When a fallen robot lies still enough for a get-up to begin."""

    still_dps: float = 15.0     # the trunk turns slower than this (gyro magnitude) ...
    still_s: float = 0.3        # ... for this long
    timeout_s: float = 5.0      # never that still this long after the get-up was asked: give up


class MotionPlayer:
    """One motion or one get-up at a time; see the module docstring."""

    def __init__(self, motions: Mapping[str, Motion], joints: Sequence[Joint],
                 max_start_speed_dps: float, p_gain: int, base_gains: Sequence[int],
                 settle: Settle = Settle()) -> None:
        if len(base_gains) != len(joints):
            raise ValueError(f"{len(base_gains)} base gains for {len(joints)} joints")
        self.motions = motions
        self.joints = tuple(joints)
        self.max_start_speed_dps = max_start_speed_dps
        self.p_gain = p_gain
        self.base_gains = tuple(base_gains)
        self.settle = settle
        # telemetry's code of each motion: 1 + its place in name order (0: none)
        self.codes = {name: k + 1 for k, name in enumerate(sorted(motions))}
        self.gains = self.base_gains
        self.kind: str | None = None       # MOTION, GETUP or None (idle)
        self.ended: str | None = None      # the kind of what ended last
        self.phase: str | None = None      # SETTLING or PLAYING while busy
        self.hold = False                  # a motion's last pose is held (else: the stance)
        self.lying: str | None = None      # how the get-up found the robot lying
        self.outcome = ""                  # how the last motion or get-up ended, for people
        self.playback: Playback | None = None
        self._still_s = 0.0
        self._waited_s = 0.0

    # ---- commands --------------------------------------------------------------------------

    @property
    def busy(self) -> bool:
        """A motion or a get-up is under way."""
        return self.kind is not None

    @property
    def getting_up(self) -> bool:
        """A get-up is under way (the robot is on the floor on purpose: no fall to detect)."""
        return self.kind == GETUP

    @property
    def playing(self) -> str | None:
        """The motion playing now (a link may have moved on from the one asked for)."""
        return self.playback.motion if self.playback is not None and self.busy else None

    def play(self, name: str, start: Sequence[float], hold: bool = False) -> None:
        """Begin motion `name` from the targets `start`; KeyError naming the known ones."""
        self._begin(MOTION)
        self.playback = self._playback(name, start)
        self.phase, self.hold = PLAYING, hold

    def get_up(self) -> None:
        """Begin a get-up: wait for the robot to lie still, then play what its lying asks."""
        self._begin(GETUP)
        self.phase = SETTLING
        self._still_s = self._waited_s = 0.0

    def stop(self) -> None:
        """Take the exit links from the next decision on (nothing to do while settling)."""
        if self.playback is not None and self.phase == PLAYING:
            self.playback.stop()

    def abort(self, why: str) -> None:
        """End now, writing nothing more; the gains go back to the base gains."""
        if self.busy:
            what = self.playing or "the get-up"
            self._end(f"{what} aborted: {why}")

    # ---- the cycle ---------------------------------------------------------------------------

    def step(self, dt: float, imu: Any, out: list[float]) -> str:
        """This cycle of the motion or get-up (`imu`: the CM-730 reading, None before one)."""
        if self.kind is None:
            return DONE
        if self.phase == SETTLING:
            return self._settle(dt, imu, out)
        playback = self.playback
        assert playback is not None
        name = playback.motion
        done = playback.step(dt, out)
        self.gains = playback.gains
        if done:
            self._end(f"{name} played" if self.kind == MOTION else
                      f"got up from the {self.lying} with {name}")
            return DONE
        return RUNNING

    def status(self) -> dict[str, Any]:
        """What is playing, for `status`: the motion and its pose, the get-up's phase."""
        pb = self.playback if self.busy else None
        return {"playing": self.playing, "pose": None if pb is None else pb.pose,
                "getup": self.phase if self.getting_up else None,
                "lying": self.lying, "last": self.outcome}

    def codes_now(self) -> tuple[int, int]:
        """Telemetry's (motion, pose): 1 + the motion's place in name order and 1 + its pose,
        (0, 0) when nothing plays."""
        pb = self.playback
        if pb is None or self.phase != PLAYING:
            return 0, 0
        return self.codes.get(pb.motion, 0), pb.pose + 1

    # ---- inside ------------------------------------------------------------------------------

    def _begin(self, kind: str) -> None:
        self.kind, self.playback, self.lying, self.outcome = kind, None, None, ""

    def _end(self, outcome: str) -> None:
        self.ended, self.kind, self.phase = self.kind, None, None
        self.outcome = outcome
        self.gains = self.base_gains

    def _playback(self, name: str, start: Sequence[float]) -> Playback:
        return Playback(self.motions, name, self.joints, start, self.max_start_speed_dps,
                        self.p_gain, self.base_gains)

    def _settle(self, dt: float, imu: Any, out: list[float]) -> str:
        """A get-up waiting for the robot to lie still; then choosing and starting its motion."""
        self._waited_s += dt
        quiet = imu is not None and math.sqrt(imu.gyro_x_dps ** 2 + imu.gyro_y_dps ** 2
                                              + imu.gyro_z_dps ** 2) < self.settle.still_dps
        self._still_s = self._still_s + dt if quiet else 0.0
        if self._still_s < self.settle.still_s - 1e-9:
            if self._waited_s >= self.settle.timeout_s:
                self._end(f"the robot did not lie still (gyro under "
                          f"{self.settle.still_dps:g} deg/s for {self.settle.still_s:g} s) "
                          f"within {self.settle.timeout_s:g} s")
                return STUCK
            return RUNNING
        lying = self.lying = lying_on(imu.accel_x_g, imu.accel_y_g, imu.accel_z_g)
        if lying == UPRIGHT:
            self._end("upright: no get-up motion needed")
            return DONE
        name = GETUP_MOTION.get(lying)
        if name is None or name not in self.motions:
            self._end(f"lying on its {lying}: no get-up motion for that"
                      + ("" if name is None else f" ({name} is not loaded)")
                      + "; stand the robot on its feet, then mode.set idle")
            return STUCK
        self.playback = self._playback(name, out)
        self.phase = PLAYING
        return RUNNING
