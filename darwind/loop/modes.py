"""The loop's behaviour modes (darwind.modes), and the one table that says which mode may
follow which.

Every mode change of the loop goes through `change`: a change the table does not list is a bug
in the loop (a user's command that does not fit the mode is refused before it changes anything,
with its own message), so it raises instead of moving the robot somewhere nobody planned. The
safe state may follow every mode: nothing stands between the robot and it.
"""

from __future__ import annotations

from typing import Mapping

from darwind.modes import USER_MODE_NAMES, USER_MODES, Mode

IDLE, WALK, BALL_FOLLOW, HEAD_MANUAL = Mode.IDLE, Mode.WALK, Mode.BALL_FOLLOW, Mode.HEAD_MANUAL
SAFE, STARTING, MOTION = Mode.SAFE, Mode.STARTING, Mode.MOTION

__all__ = ["BALL_FOLLOW", "CODES", "HEAD_MANUAL", "IDLE", "MOTION", "SAFE", "STARTING",
           "TRANSITIONS", "USER_MODES", "USER_MODE_NAMES", "WALK", "Mode", "ModeError", "change"]

# Telemetry's mode field: the mode's place in darwind.modes (the capture format's codes).
CODES: Mapping[Mode, int] = {mode: code for code, mode in enumerate(Mode)}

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
