"""Playing a motion: a pure object the loop steps every cycle, like the CPG.

``Playback(motions, name, joints, start, max_start_speed_dps)`` begins at the present targets
``start`` (joint-space degrees in the order of ``joints``, the loop's ServoMap order). Every cycle
``step(dt, targets)`` writes the joints the motion drives into ``targets`` and returns True once
the playback has ended; joints no pose of it names are never written, so whatever drives them
(the head tracker, a posture) keeps them. ``gains`` is the P gain of each joint for this cycle
(a new tuple only when it changes, so the caller writes the servos only then): a joint the
playback has driven plays with its stiffness or ``default_gain`` (ROBOTIS's Action module plays
a page at P 32 unless its compliance says otherwise); the others keep ``base_gains`` (the
daemon's own gains, e.g. the arms' softer P), or ``default_gain`` if none are given.

- **Interpolation**: the ROBOTIS Action module's trapezoid velocity profile with blended ends
  (darwind.motion.profile): a joint that keeps going the same way passes a keyframe at speed, one
  that reverses or pauses stops there, so the velocity never jumps; the keyframe times are
  kept exactly. Chosen over splines because owners' motions were tuned on this profile (a kick's
  swing speed is its constant middle section) and imported pages must play as they did.
- **The first move**, from wherever the robot is to the first pose, ends at rest and is
  stretched so that no joint goes faster than ``max_start_speed_dps`` (the start-up ramp's
  limit), however far the robot is from the pose (to whole 8 ms ticks, so that the keyframes
  after it still fall on cycle times); from the first pose on, the motion plays as the
  load-time check (darwind.motion.check) saw it.
- **Links**: after the last pose the motion repeats (``repeat``), then ``next`` follows; which
  one is decided when the last pose's move begins, as ROBOTIS does, because that move's finish
  depends on the pose after it. ``stop()`` asks for the ``exit`` link instead, from the next such
  decision on (the rest of the current pass plays); ``abort()`` ends the playback at once: the
  next ``step`` returns True and writes nothing, so the caller owns the targets that cycle.

Allocation happens only when a move begins (a list of per-joint moves), never per cycle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping, Sequence

from darwind.motion.model import TICK_S, Motion
from darwind.motion.profile import Move1, first_move_time, keeps_going, plan
from darwind.robot.joints import Joint

NAN = math.nan
_EPS_S = 1e-9             # a boundary closer than this counts as reached (float time sums)


@dataclass(frozen=True, slots=True)
class Pass:
    """One play-through of a motion's poses: which, how many more repeats, whether a stop was
    asked (then the exit link is taken), and whether it began with the first move."""

    motion: Motion
    repeats_left: int
    stopping: bool
    first: bool = False


def follower(motions: Mapping[str, Motion], current: Pass, stopping: bool) -> Pass | None:
    """The pass after `current`: a repeat, `next`, or with a stop asked, `exit`; None: the end."""
    m = current.motion
    if stopping:
        name = m.exit
    elif current.repeats_left > 1:
        return Pass(m, current.repeats_left - 1, False)
    else:
        name = m.next
    if name is None:
        return None
    target = motions[name]
    return Pass(target, target.repeat, stopping)


def pose_vectors(motion: Motion, slots: Mapping[str, int], n: int) -> list[list[float]]:
    """Each pose's targets over n joint slots, NaN where the pose holds (or has no slot)."""
    vectors = []
    for pose in motion.poses:
        v = [NAN] * n
        for name, angle in pose.joints.items():
            slot = slots.get(name)
            if slot is not None:
                v[slot] = angle
        vectors.append(v)
    return vectors


def plan_moves(prev: Sequence[float], pose: Sequence[float], after: Sequence[float] | None,
               v0: Sequence[float], play_s: float, pause_s: float, accel_s: float
               ) -> list[Move1]:
    """Every joint's move into one pose (a NaN in `pose` holds `prev`); a joint finishes through
    only if it keeps going towards `after` (the next keyframe; None: there is none) and the pose
    has no pause. The one rule the playback and the load-time check share."""
    moves = []
    for j, (p, x, v) in enumerate(zip(prev, pose, v0)):
        target = p if x != x else x
        if after is None or pause_s > 0.0:
            zero = True
        else:
            nxt = after[j]
            zero = not keeps_going(p, target, target if nxt != nxt else nxt)
        moves.append(plan(p, target, v, play_s, accel_s, zero))
    return moves


class Playback:
    """One playback of a motion and what it links to; see the module docstring."""

    _pausing: bool   # in a pose's pause, not its move (set by _begin_pose and step)

    __slots__ = ("motions", "joints", "max_start_speed_dps", "default_gain", "done", "motion",
                 "pose", "gains", "_slots", "_n", "_vectors", "_pass", "_next", "_stop", "_k",
                 "_pausing", "_t", "_moves", "_prev", "_active", "_t_move", "_pause_s",
                 "_driving")

    def __init__(self, motions: Mapping[str, Motion], name: str, joints: Sequence[Joint],
                 start: Sequence[float], max_start_speed_dps: float, default_gain: int = 32,
                 base_gains: Sequence[int] | None = None) -> None:
        if name not in motions:
            raise KeyError(f"no motion {name!r}; known: {', '.join(sorted(motions)) or 'none'}")
        if len(start) != len(joints):
            raise ValueError(f"{len(start)} start angles for {len(joints)} joints")
        if not max_start_speed_dps > 0.0:
            raise ValueError(f"max_start_speed_dps must be > 0, got {max_start_speed_dps}")
        if base_gains is not None and len(base_gains) != len(joints):
            raise ValueError(f"{len(base_gains)} base gains for {len(joints)} joints")
        self.motions = motions
        self.joints = tuple(joints)
        self.max_start_speed_dps = max_start_speed_dps
        self.default_gain = default_gain
        self._slots = {j.name: k for k, j in enumerate(self.joints)}
        self._n = len(self.joints)
        self._vectors: dict[str, list[list[float]]] = {}
        self._prev = [float(a) for a in start]
        self._active = [False] * self._n     # driven by this playback at some point
        self._stop = False
        self.done = False
        self.gains: tuple[int, ...] = (tuple(base_gains) if base_gains is not None
                                       else (default_gain,) * self._n)
        first = motions[name]
        self._pass = Pass(first, first.repeat, False, first=True)
        self._next: Pass | None = None
        self._moves: list[Move1] = []
        self._t = 0.0
        self._k = 0
        self._begin_pose(0)

    # ---- commands ------------------------------------------------------------------------------

    def stop(self) -> None:
        """Take the exit links from the next decision on (the current pass plays out)."""
        self._stop = True

    def abort(self) -> None:
        """End now: the next step returns True and writes nothing."""
        self.done = True

    # ---- the cycle -----------------------------------------------------------------------------

    def step(self, dt: float, out: list[float]) -> bool:
        """Advance dt seconds and write this cycle's targets into `out`; True once ended."""
        if self.done:
            return True
        self._t += dt
        while True:
            if self._pausing:
                if self._t < self._pause_s - _EPS_S:
                    return False
                self._t -= self._pause_s
                if not self._advance(out):
                    return True
                continue
            if self._t < self._t_move - _EPS_S:
                t = self._t
                for slot, move in self._driving:
                    out[slot] = move.position(t)
                return False
            self._t -= self._t_move
            for slot, move in self._driving:
                out[slot] = move.p0 + move.d
            if self._pause_s > 0.0:
                self._pausing = True
                continue
            if not self._advance(out):
                return True

    # ---- sequencing ----------------------------------------------------------------------------

    def _vectors_of(self, motion: Motion) -> list[list[float]]:
        vectors = self._vectors.get(motion.name)
        if vectors is None:
            vectors = self._vectors[motion.name] = pose_vectors(motion, self._slots, self._n)
        return vectors

    def _advance(self, out: list[float]) -> bool:
        """Begin the next pose, or the next pass; False (and done) when there is none."""
        for slot, move in self._driving:
            self._prev[slot] = move.p0 + move.d
        if self._k + 1 < len(self._pass.motion.poses):
            self._begin_pose(self._k + 1)
            return True
        if self._next is None:
            self.done = True
            return False
        self._pass = self._next
        self._begin_pose(0)
        return True

    def _begin_pose(self, k: int) -> None:
        p = self._pass
        motion = p.motion
        pose = motion.poses[k]
        vectors = self._vectors_of(motion)
        last = k + 1 == len(motion.poses)
        if last:   # decided now: this move's finish depends on the pose after it
            self._next = follower(self.motions, p, p.stopping or self._stop)
        after = (vectors[k + 1] if not last else
                 None if self._next is None else self._vectors_of(self._next.motion)[0])
        play_s = pose.play_s
        if p.first and k == 0:
            widest = max((abs(x - s) for x, s in zip(vectors[0], self._prev) if x == x),
                         default=0.0)
            needed = first_move_time(widest, motion.accel_s, self.max_start_speed_dps)
            if needed > play_s:   # whole ticks, so that later keyframes stay on cycle times
                play_s = math.ceil(needed / TICK_S - 1e-9) * TICK_S
            after = None          # the first move ends at rest
            v0 = [0.0] * self._n
        else:
            v0 = [m.v_end for m in self._moves]
        moves = plan_moves(self._prev, vectors[k], after, v0, play_s, pose.pause_s,
                           motion.accel_s)
        for slot, x in enumerate(vectors[k]):
            if x == x:
                self._active[slot] = True
        self._moves = moves
        self._driving = tuple((slot, moves[slot]) for slot in range(self._n)
                              if self._active[slot])
        self._k = k
        self._t_move = play_s
        self._pause_s = pose.pause_s
        self._pausing = False
        self.motion = motion.name
        self.pose = k
        gains = list(self.gains)
        stiffness = motion.stiffness_of(pose)
        for slot, j in enumerate(self.joints):
            if self._active[slot]:
                gains[slot] = stiffness.get(j.name, self.default_gain)
        if tuple(gains) != self.gains:
            self.gains = tuple(gains)
