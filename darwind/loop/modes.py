"""The loop's behaviour modes, and the one table that says which mode may follow which.

Every mode change of the loop goes through `change`: a change the table does not list is a bug
in the loop (a user's command that does not fit the mode is refused before it changes anything,
with its own message), so it raises instead of moving the robot somewhere nobody planned. The
safe state may follow every mode: nothing stands between the robot and it.
"""

from __future__ import annotations

from enum import StrEnum
from typing import Mapping

from darwind.telemetry.record import MODES as RECORD_MODES


class Mode(StrEnum):
    """What the robot is doing. The value is the name telemetry, status and the socket use."""

    IDLE = "idle"                  # standing in the gait engine's stance
    WALK = "walk"                  # walking to walk.set's command
    BALL_FOLLOW = "ball_follow"    # the head tracks the ball, the walk follows the head
    HEAD_MANUAL = "head_manual"    # head.set points the head
    SAFE = "safe"                  # crouched or limp: fall, estop, torque off, cut-off, exit
    STARTING = "starting"          # the slow move to the stance, then the mode asked for
    MOTION = "motion"              # a keyframe motion or a get-up plays


IDLE, WALK, BALL_FOLLOW, HEAD_MANUAL = Mode.IDLE, Mode.WALK, Mode.BALL_FOLLOW, Mode.HEAD_MANUAL
SAFE, STARTING, MOTION = Mode.SAFE, Mode.STARTING, Mode.MOTION

USER_MODES: tuple[Mode, ...] = (IDLE, WALK, BALL_FOLLOW, HEAD_MANUAL)   # what mode.set takes
USER_MODE_NAMES: tuple[str, ...] = tuple(mode.value for mode in USER_MODES)   # as settings
# Telemetry's mode field: the mode's place in the record's MODES (the capture format's codes).
CODES: Mapping[Mode, int] = {mode: RECORD_MODES.index(mode.value) for mode in Mode}
if set(RECORD_MODES) != {mode.value for mode in Mode}:   # pragma: no cover - a wrong edit
    raise ImportError(f"telemetry's MODES {RECORD_MODES} and the loop's modes "
                      f"{[m.value for m in Mode]} differ")

_STANDING = frozenset(USER_MODES)
# mode -> the modes that may follow it. A stand-up (STARTING) may follow every mode: a
# reconnect, leaving the safe state, the end of a motion. A motion plays only from a standing
# mode that does not drive the walk (not ball_follow) and returns to the mode it came from, or
# stands up, or lies safe; the safe state is left only by standing up (mode.set) or by a get-up.
TRANSITIONS: Mapping[Mode, frozenset[Mode]] = {
    IDLE: _STANDING | {MOTION, SAFE, STARTING},
    WALK: _STANDING | {MOTION, SAFE, STARTING},
    HEAD_MANUAL: _STANDING | {MOTION, SAFE, STARTING},
    BALL_FOLLOW: _STANDING | {SAFE, STARTING},
    STARTING: _STANDING | {SAFE, STARTING},
    MOTION: frozenset({IDLE, WALK, HEAD_MANUAL, SAFE, STARTING}),
    SAFE: frozenset({SAFE, STARTING, MOTION}),
}


class ModeError(RuntimeError):
    """A mode change the transition table does not allow: a bug in the loop, not bad input."""


def change(old: Mode, new: Mode) -> Mode:
    """`new`, if the table lets it follow `old`; otherwise ModeError naming both."""
    if new not in TRANSITIONS[old]:
        allowed = ", ".join(sorted(TRANSITIONS[old]))
        raise ModeError(f"mode {old} may not change to {new} (from {old}: {allowed})")
    return new
