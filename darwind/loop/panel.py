"""The CM-730's MODE and START as the loop's commands.

A press becomes the same commands (darwind.loop.commands) that the socket sends, and the loop
applies them through `Loop.apply`. So a button can do nothing that a command could not, it is
refused for the same reasons, and the refusal goes to the log as a command's would go into
its reply. The debouncing and the menu are darwind.behaviour.buttons'; this part decides what
a debounced event asks for, given what the robot is doing.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from darwind.behaviour.buttons import (BEGIN, BUSY, MODE, STAND_UP, START_LONG, STOP, ModeMenu,
                                       menu_motion, start_action)
from darwind.loop.commands import (CommandError, Estop, PlayMotion, SetMode, StopMotion,
                                   WalkStart)
from darwind.loop.modes import IDLE, MOTION, SAFE, STARTING, WALK, Mode

_STILL = (IDLE, WALK, SAFE, STARTING)   # with the walk stopped, MODE has nothing to stop


@dataclass(frozen=True)
class Press:
    """What a button event asks for: a line for the log (empty: none) and the commands, in
    the order they are to be applied."""

    says: str
    commands: tuple[Any, ...]


def press(event: int, menu: ModeMenu, mode: Mode, walking: bool, playing: bool,
          long_press_s: float) -> Press:
    """The commands for a debounced `event` (darwind.behaviour.buttons.EVENTS) in `mode`, with
    the gait `walking` or not and a motion `playing` (not a get-up). MODE moves `menu` on or,
    while something runs, stops it; START begins or stops the selected entry; START held is
    the safe state. CommandError when the press cannot be taken now (the robot still stands
    up)."""
    if event == START_LONG:
        return Press("", (Estop(f"START held {long_press_s:g} s"),))
    if event == MODE:
        if menu.on_mode(walking or mode not in _STILL):
            stop = StopMotion(brake=True) if mode is MOTION else SetMode("idle")
            return Press(f"stopping {mode}; selected {menu.selected}", (stop,))
        return Press(f"selected {menu.selected}", ())
    selected = menu.selected
    motion = menu_motion(selected)
    action = start_action(selected, mode, walking, playing)
    if action == BUSY:
        raise CommandError("the robot is still standing up; press again when it stands")
    if action == STAND_UP:
        return Press("standing up", (SetMode("idle"),))
    if action == STOP:   # a motion stops where it is, as MODE stops it
        return Press(f"stopping {selected}",
                     (StopMotion(brake=True) if motion is not None else SetMode("idle"),))
    assert action == BEGIN
    if motion is not None:
        return Press(selected, (PlayMotion(motion),))   # refused while walking, as motion.play
    if selected == "walk":   # the walk's start is refused here, before any mode change
        return Press(selected, (WalkStart(), SetMode("walk")))
    return Press(selected, (SetMode(selected),))
