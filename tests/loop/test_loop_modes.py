"""The modes' transition table: what may follow what, and that a change it does not list is
refused as the bug it is."""

from __future__ import annotations

import pytest

from darwind.loop.modes import (CODES, TRANSITIONS, USER_MODE_NAMES, USER_MODES, Mode, ModeError,
                                change)
from darwind.telemetry.record import MODES


def test_every_mode_has_a_row_and_telemetry_codes_are_the_capture_formats() -> None:
    assert set(TRANSITIONS) == set(Mode)
    assert [CODES[m] for m in Mode] == [MODES.index(m.value) for m in Mode]
    assert USER_MODE_NAMES == ("idle", "walk", "ball_follow", "head_manual")
    assert all(isinstance(m, str) for m in USER_MODES)     # status and the socket keep strings
    assert Mode.SAFE == "safe" and f"mode {Mode.SAFE}" == "mode safe"


def test_the_safe_state_and_a_stand_up_may_follow_every_mode() -> None:
    for mode in Mode:
        assert change(mode, Mode.SAFE) is Mode.SAFE
        assert change(mode, Mode.STARTING) is Mode.STARTING


def test_the_safe_state_is_left_only_by_standing_up_or_a_get_up() -> None:
    assert TRANSITIONS[Mode.SAFE] == {Mode.SAFE, Mode.STARTING, Mode.MOTION}
    with pytest.raises(ModeError, match="mode safe may not change to walk"):
        change(Mode.SAFE, Mode.WALK)


@pytest.mark.parametrize("mode", [Mode.SAFE, Mode.STARTING, Mode.MOTION, Mode.BALL_FOLLOW])
def test_a_motion_plays_only_from_a_standing_mode_that_does_not_drive_the_walk(mode: Mode) -> None:
    if mode is Mode.SAFE:          # a get-up is a motion that starts lying in the safe state
        assert change(mode, Mode.MOTION) is Mode.MOTION
        return
    with pytest.raises(ModeError, match=f"mode {mode} may not change to motion"):
        change(mode, Mode.MOTION)


def test_a_motion_returns_to_a_mode_it_may_have_come_from() -> None:
    for mode in (Mode.IDLE, Mode.WALK, Mode.HEAD_MANUAL):
        assert change(change(mode, Mode.MOTION), mode) is mode
    with pytest.raises(ModeError):
        change(Mode.MOTION, Mode.BALL_FOLLOW)
