"""daemon.yaml's buttons, leds and safety.battery_* keys: the defaults the loop gets, and the
files the daemon refuses, each problem named with its key."""

from __future__ import annotations

from pathlib import Path

import pytest

from darwind.cli import main
from darwind.config import ConfigError, check_menu, load_config
from darwind.daemon import EXIT_CONFIG


def test_the_defaults_are_what_the_issue_and_the_framework_say() -> None:
    config = load_config().loop_config
    assert config.buttons.enabled and config.buttons.modes == ("idle", "walk", "ball_follow")
    assert config.buttons.long_press_s == 2.0
    assert (config.battery.low_v, config.battery.cutoff_v, config.battery.cutoff_hold_s) == \
        (10.5, 10.0, 5.0)
    assert config.leds.enabled and config.leds.ball == (255, 128, 0)


def test_a_file_switches_the_buttons_off_and_changes_the_menu(tmp_path: Path) -> None:
    path = tmp_path / "daemon.yaml"
    path.write_text("buttons:\n  enabled: false\n  modes: [walk, head_manual]\n"
                    "leds:\n  enabled: off\n")
    config = load_config(path).loop_config
    assert not config.buttons.enabled and config.buttons.modes == ("walk", "head_manual")
    assert not config.leds.enabled


@pytest.mark.parametrize("text, key, words", [
    ("buttons:\n  debounce_s: 0.5\n  long_press_s: 0.5\n", "buttons.long_press_s",
     "below long_press_s"),
    ("buttons:\n  modes: [idle, walk, idle]\n", "buttons.modes", "idle more than once"),
    ("buttons:\n  modes: [idle, dance]\n", "buttons.modes", "'dance' is not one of"),
    ("buttons:\n  modes: [idle, 'motion:']\n", "buttons.modes", "or 'motion:NAME'"),
    ("buttons:\n  modes: [idle, motion: wave]\n", "buttons.modes", "or 'motion:NAME'"),
    ("buttons:\n  modes: [motion:wave, walk, motion:wave]\n", "buttons.modes",
     "motion:wave more than once"),
    ("buttons:\n  modes: []\n", "buttons.modes", "a list of 1 to 7 items"),
    ("buttons:\n  enabled: 1\n", "buttons.enabled", "true or false"),
    ("leds:\n  eye: [0, 0, 0]\n", "leds.eye", ""),
    ("leds:\n  ready: [0, 300, 0]\n", "leds.ready", "out of range 0 .. 255"),
    ("safety:\n  battery_cutoff_v: 11.0\n", "yaml:2: safety.battery_cutoff_v",
     "must be above battery_cutoff_v 11.0"),
])
def test_a_bad_file_is_refused_naming_the_key(tmp_path: Path, text: str, key: str,
                                              words: str) -> None:
    path = tmp_path / "daemon.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as failed:
        load_config(path)
    assert key in str(failed.value) and words in str(failed.value)


def test_a_zero_cutoff_switches_it_off(tmp_path: Path) -> None:
    path = tmp_path / "daemon.yaml"
    path.write_text("safety:\n  battery_cutoff_v: 0\n")
    assert load_config(path).loop_config.battery.cutoff_v == 0


def test_a_menu_may_hold_motions_checked_against_the_motions_loaded(tmp_path: Path) -> None:
    path = tmp_path / "daemon.yaml"
    path.write_text("buttons:\n  modes: [idle, motion:walk_ready, motion:wave, motion:bow]\n")
    config = load_config(path)
    assert config.loop_config.buttons.modes == ("idle", "motion:walk_ready", "motion:wave",
                                                "motion:bow")
    check_menu(config, {"walk_ready", "wave", "bow"}, path)
    with pytest.raises(ConfigError) as failed:
        check_menu(config, {"walk_ready", "getup_front"}, path)
    assert str(failed.value) == (
        f"bad configuration:\n  {path}: buttons.modes: motion:wave, motion:bow name no motion; "
        "the motions are getup_front, walk_ready (the shipped ones and motion.files)")


def test_the_daemon_refuses_a_menu_motion_that_does_not_exist_before_anything_moves(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "daemon.yaml"
    path.write_text("buttons:\n  modes: [idle, motion:wave]\n")
    # no port is opened: the check comes first, so a plain --sim fails with the config's error
    assert main(["run", "--sim", "--no-socket", "--config", str(path)]) == EXIT_CONFIG
    err = capsys.readouterr().err
    assert f"{path}: buttons.modes: motion:wave names no motion" in err
    assert "getup_back, getup_front, walk_ready" in err
