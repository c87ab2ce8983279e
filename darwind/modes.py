"""The robot's behaviour modes, by name: the one list the loop, telemetry, the socket and
`daemon.yaml` take them from.

It imports nothing, so that darwinctl can check a `mode.set` without loading the daemon. The
order is the telemetry capture format's: a mode's code in a record is its place here, so a new
mode is appended, never inserted. Which mode may follow which is the loop's
(darwind.loop.modes).
"""

from __future__ import annotations

from enum import StrEnum


class Mode(StrEnum):
    """What the robot is doing. The value is the name telemetry, status and the socket use."""

    IDLE = "idle"                  # standing in the gait engine's stance
    WALK = "walk"                  # walking to walk.set's command
    BALL_FOLLOW = "ball_follow"    # the head tracks the ball, the walk follows the head
    HEAD_MANUAL = "head_manual"    # head.set points the head
    SAFE = "safe"                  # crouched or limp: fall, estop, torque off, cut-off, exit
    STARTING = "starting"          # the slow move to the stance, then the mode asked for
    MOTION = "motion"              # a keyframe motion or a get-up plays


USER_MODES: tuple[Mode, ...] = (Mode.IDLE, Mode.WALK, Mode.BALL_FOLLOW, Mode.HEAD_MANUAL)
USER_MODE_NAMES: tuple[str, ...] = tuple(mode.value for mode in USER_MODES)   # what mode.set takes
MODE_NAMES: tuple[str, ...] = tuple(mode.value for mode in Mode)   # by telemetry code
