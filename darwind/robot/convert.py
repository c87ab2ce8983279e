"""Joint-space degrees <-> MX-28 counts, at the edge, with calibration offsets and hard limits.

ROBOTIS semantics for the offset (raw counts, config.ini ``[Offset]``): it is added to the goal
when the goal is written and must be subtracted when a present position is read back:

    goal    = 2048 + offset + direction * angle * 4096/360      (rounded, then clamped)
    angle   = (present - 2048 - offset) * direction * 360/4096

Every goal is clamped to the joint's safe servo-frame range (darwind.robot.joints), shifted by the
offset, and to 0..4095; the clamp is computed once per joint as integer counts rounded inwards.
An angle that is not finite (NaN, +/-inf: a bug upstream) never reaches the wire: that joint keeps
its last goal (the centre before the first good one), and ``encode`` returns how many it held so
the caller can raise a fault. Hot path: one tight loop over precomputed (scale, bias, lo, hi).
"""

from __future__ import annotations

import math
from operator import add, mul
from typing import Iterable, Mapping, Sequence

from darwind.robot.joints import Joint
from protocol.tables.mx28 import CENTRE, DEG_PER_COUNT, MX28, RESOLUTION

COUNTS_PER_DEG = RESOLUTION / 360.0
MAX_COUNT = MX28["goal_position"].limit


def count_limits(joint: Joint, offset: int) -> tuple[int, int]:
    """The goal range (lo, hi) in counts that keeps `joint` inside its safe range at `offset`.

    Written as the servo's CW/CCW angle limits, it makes the servo agree with the clamp.
    """
    lo = math.ceil(CENTRE + offset + joint.servo_min_deg * COUNTS_PER_DEG)
    hi = math.floor(CENTRE + offset + joint.servo_max_deg * COUNTS_PER_DEG)
    lo, hi = max(lo, 0), min(hi, MAX_COUNT)
    if lo > hi:
        raise ValueError(f"{joint.name}: offset {offset} leaves no valid goal inside "
                         f"{joint.servo_min_deg}..{joint.servo_max_deg} deg and 0..{MAX_COUNT}")
    return lo, hi


class ServoMap:
    """The conversion for an ordered set of joints; it also holds the last goal of each."""

    __slots__ = ("joints", "ids", "offsets", "lo", "hi", "goals", "_index", "_scale", "_bias",
                 "_lo", "_hi", "_inv", "_shift")

    def __init__(self, joints: Iterable[Joint], offsets: Mapping[str, int]) -> None:
        self.joints: tuple[Joint, ...] = tuple(joints)
        self.ids: tuple[int, ...] = tuple(j.id for j in self.joints)
        self.offsets: tuple[int, ...] = tuple(int(offsets.get(j.name, 0)) for j in self.joints)
        limits = [count_limits(j, o) for j, o in zip(self.joints, self.offsets)]
        self.lo: tuple[int, ...] = tuple(lo for lo, _ in limits)
        self.hi: tuple[int, ...] = tuple(hi for _, hi in limits)
        self._index = range(len(self.joints))
        self._lo = tuple(float(lo) for lo in self.lo)   # float compares are the faster ones
        self._hi = tuple(float(hi) for hi in self.hi)
        self._scale = tuple(j.direction * COUNTS_PER_DEG for j in self.joints)
        self._bias = tuple(float(CENTRE + o) for o in self.offsets)
        self._inv = tuple(j.direction * DEG_PER_COUNT for j in self.joints)
        # angle = count * inv + shift, the same number as (count - bias) * inv: DEG_PER_COUNT is
        # 45/512 and counts and offsets are integers, so every product and sum here is exact.
        self._shift = tuple(-b * k for b, k in zip(self._bias, self._inv))
        # The goal for angle 0 (inside every joint's range) until a finite angle arrives.
        self.goals: list[int] = [min(max(CENTRE + o, lo), hi)
                                 for o, lo, hi in zip(self.offsets, self.lo, self.hi)]

    def encode(self, angles: Sequence[float]) -> int:
        """Turn joint-space degrees into clamped goals in ``self.goals``; return how many held."""
        if len(angles) != len(self._scale):
            raise ValueError(f"{len(angles)} angles for {len(self._scale)} joints")
        goals = self.goals
        held = 0
        for i, a, s, b, lo, hi in zip(self._index, angles, self._scale, self._bias, self._lo,
                                      self._hi):
            if a - a == 0.0:              # finite (NaN and inf give NaN)
                v = a * s + b
                if v < lo:
                    v = lo
                elif v > hi:
                    v = hi
                goals[i] = int(v + 0.5)   # v >= lo >= 0: round half up
            else:
                held += 1                 # keep the last goal
        return held

    def decode(self, counts: Sequence[float], out: list[float]) -> None:
        """Present positions (counts) into joint-space degrees in `out`, offsets removed."""
        if len(counts) != len(self._inv):
            raise ValueError(f"{len(counts)} positions for {len(self._inv)} joints")
        out[:] = map(add, map(mul, counts, self._inv), self._shift)   # C loops, no bytecode

    def angles(self, counts: Sequence[int]) -> list[float]:
        """Present positions into a new list of joint-space degrees (off the hot path)."""
        out = [0.0] * len(self.joints)
        self.decode(counts, out)
        return out
