"""The buttons' presses as the loop's commands (darwind.loop.panel), without a loop."""

from __future__ import annotations

import pytest

from darwind.behaviour.buttons import MODE, START, START_LONG, ModeMenu
from darwind.loop.commands import CommandError, Estop, PlayMotion, SetMode, StopMotion, WalkStart
from darwind.loop.modes import BALL_FOLLOW, IDLE, MOTION, SAFE, STARTING, WALK
from darwind.loop.panel import press

MENU = ("walk", "ball_follow", "motion:wave")


def menu_at(entry: str) -> ModeMenu:
    menu = ModeMenu(MENU)
    menu.index = MENU.index(entry)
    return menu


def test_start_held_is_an_estop_that_says_how_long() -> None:
    taken = press(START_LONG, menu_at("walk"), WALK, True, False, 2.0)
    assert taken.commands == (Estop("START held 2 s"),)


def test_start_on_walk_starts_the_walk_before_it_changes_the_mode() -> None:
    # the walk's refusal (a fault, the cut-off) must come before any mode change
    assert press(START, menu_at("walk"), IDLE, False, False, 2.0).commands == (
        WalkStart(), SetMode("walk"))


def test_start_again_stops_what_it_started() -> None:
    assert press(START, menu_at("walk"), WALK, True, False, 2.0).commands == (SetMode("idle"),)
    assert press(START, menu_at("ball_follow"), BALL_FOLLOW, True, False,
                 2.0).commands == (SetMode("idle"),)
    assert press(START, menu_at("motion:wave"), MOTION, False, True,
                 2.0).commands == (StopMotion(brake=True),)


def test_start_on_a_motion_entry_plays_it() -> None:
    taken = press(START, menu_at("motion:wave"), IDLE, False, False, 2.0)
    assert taken.commands == (PlayMotion("wave"),) and taken.says == "motion:wave"


def test_mode_moves_the_menu_on_while_nothing_runs() -> None:
    menu = menu_at("walk")
    taken = press(MODE, menu, IDLE, False, False, 2.0)
    assert taken.commands == () and menu.selected == "ball_follow"
    assert taken.says == "selected ball_follow"


def test_mode_stops_what_runs_and_goes_back_to_the_first_entry() -> None:
    menu = menu_at("ball_follow")
    taken = press(MODE, menu, BALL_FOLLOW, True, False, 2.0)
    assert taken.commands == (SetMode("idle"),) and menu.selected == "walk"
    menu = menu_at("motion:wave")
    assert press(MODE, menu, MOTION, False, True, 2.0).commands == (StopMotion(brake=True),)
    # walking in mode walk runs too: MODE stops it rather than selecting the next entry
    menu = menu_at("walk")
    assert press(MODE, menu, WALK, True, False, 2.0).commands == (SetMode("idle"),)


def test_start_in_the_safe_state_stands_up_and_while_standing_up_is_refused() -> None:
    assert press(START, menu_at("walk"), SAFE, False, False, 2.0).commands == (SetMode("idle"),)
    with pytest.raises(CommandError, match="still standing up"):
        press(START, menu_at("walk"), STARTING, False, False, 2.0)
