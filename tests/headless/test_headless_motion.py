"""A motion in the buttons' menu (``motion:NAME`` in buttons.modes): MODE selects it and the
back panel shows it like any mode, START plays it once, START again or MODE stops it where it
is; the motions' own safety holds (not while walking; an estop or a fall aborts it). Cycle by
cycle on the simulated robot, as test_headless_loop.py; over the pty in test_headless_e2e.py."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Iterator

import pytest

from darwind.behaviour.buttons import ButtonConfig
from darwind.behaviour.leds import PANEL_PATTERNS
from darwind.motion.library import load_motions, shipped_paths
from darwind.robot.joints import BY_NAME
from protocol.tables.cm730 import BUTTON_MODE, BUTTON_START
from test_headless_loop import CONFIG, GREEN, Rig, make_rig

# raise the right arm sideways: 1 s to 30 deg, then 3 s on to 70 deg
WAVE = """\
wave:
  doc: raise the right arm sideways, slowly
  poses:
    - play_s: 1.0
      joints: {r_shoulder_pitch: 0.0, r_shoulder_roll: 30.0, r_elbow: 0.0}
    - play_s: 3.0
      joints: {r_shoulder_roll: 70.0}
"""
ROLL = BY_NAME["r_shoulder_roll"].id - 1     # its slot in the loop's targets (IDs from 1)


@pytest.fixture
def rig(tmp_path: Path) -> Iterator[Rig]:
    """Standing in mode idle; the menu idle, walk, motion:wave."""
    (tmp_path / "wave.yaml").write_text(WAVE)
    motions = load_motions([*shipped_paths(), tmp_path / "wave.yaml"]).motions
    buttons = dataclasses.replace(CONFIG.loop_config.buttons,
                                  modes=("idle", "walk", "motion:wave"))
    assert isinstance(buttons, ButtonConfig)
    with make_rig(motions=motions, buttons=buttons) as standing:
        yield standing


def select_wave(rig: Rig) -> None:
    rig.press(BUTTON_MODE)
    rig.press(BUTTON_MODE)
    assert rig.loop.menu.selected == "motion:wave"


def test_start_plays_the_selected_motion_and_start_again_stops_it_where_it_is(
        rig: Rig) -> None:
    loop = rig.loop
    select_wave(rig)
    assert rig.leds == (PANEL_PATTERNS[2], 0, GREEN)          # shown like any other entry
    assert loop.mode == "idle"                                 # selecting plays nothing
    rig.press(BUTTON_START)
    assert loop.mode == "motion" and loop.player.playing == "wave"
    assert loop.status().selected == "motion:wave"
    rig.run(1.5)
    moving = loop.targets[ROLL]
    rig.run(0.1)
    assert loop.targets[ROLL] > moving > 30.0                 # on its way from 30 to 70
    rig.press(BUTTON_START)
    assert loop.mode == "idle" and not loop.player.busy
    assert "wave aborted: motion.stop" in loop.player.outcome
    held = loop.targets[ROLL]
    rig.run(1.0)
    assert loop.targets[ROLL] == held and 30.0 < held < 70.0  # held where it stopped
    assert loop.menu.selected == "motion:wave"                 # still selected: START replays
    rig.press(BUTTON_START)
    assert loop.mode == "motion"
    rig.until(lambda: not loop.player.busy, 8.0, "the wave's end")
    assert loop.player.outcome == "wave played"
    rig.until(lambda: loop.mode == "idle", 5.0, "the move back to the stance")
    assert loop.targets[ROLL] < 30.0                           # back in the offset posture


def test_mode_while_it_plays_stops_it_and_selects_the_first_entry(rig: Rig) -> None:
    loop = rig.loop
    select_wave(rig)
    rig.press(BUTTON_START)
    rig.run(1.0)
    rig.press(BUTTON_MODE)
    assert loop.mode == "idle" and not loop.player.busy
    assert loop.menu.selected == "idle" and rig.leds[0] == PANEL_PATTERNS[0]


def test_start_does_not_play_it_while_walking(rig: Rig, caplog) -> None:
    loop = rig.loop
    select_wave(rig)
    loop.walk_start()
    rig.run(0.5)
    rig.press(BUTTON_START)
    assert loop.mode == "walk" and loop.cpg.walking and not loop.player.busy
    assert "button start: cannot play a motion while walking" in caplog.text


def test_an_estop_aborts_a_motion_the_button_began(rig: Rig) -> None:
    loop = rig.loop
    select_wave(rig)
    rig.press(BUTTON_START)
    rig.run(0.5)
    rig.run(2.2, BUTTON_START)                  # START held: the safe state, mid-motion
    rig.run(0.2)
    assert loop.mode == "safe" and not loop.player.busy
    assert "aborted" in loop.player.outcome
