"""darwinctl's motion words: `motion play NAME`, `motion stop`, `motion list`, `getup` reach
their socket methods with their params (the socket's own answers are tested against the running
daemon with docs/socket.md's examples: tests/daemon_control)."""

from __future__ import annotations

import pytest

from darwind.control import ctl


@pytest.mark.parametrize("argv, method, params", [
    (["motion", "play", "walk_ready"], "motion.play", {"name": "walk_ready"}),
    (["motion", "play", "getup_front", "--hold", "on"], "motion.play",
     {"name": "getup_front", "hold": True}),
    (["motion", "stop"], "motion.stop", {}),
    (["motion", "stop", "--brake", "on"], "motion.stop", {"brake": True}),
    (["motion", "list"], "motion.list", {}),
    (["getup"], "getup", {}),
    (["calibration", "reload"], "calibration.reload", {}),   # the other verbs-only command
])
def test_each_motion_command_line_is_its_method(argv, method, params):
    args = ctl.build_parser().parse_args(argv)
    assert args.main.name == method
    assert ctl._params_of(args, args.main) == params


@pytest.mark.parametrize("argv", [["motion"], ["motion", "dance"], ["motion", "play"],
                                  ["getup", "now"]])
def test_incomplete_motion_commands_are_usage_errors(argv, capsys):
    with pytest.raises(SystemExit) as info:
        ctl.main(["--socket", "/nonexistent/control.sock", *argv])
    assert info.value.code == ctl.EXIT_USAGE
    assert "darwind is not running" not in capsys.readouterr().err


def test_fall_recover_is_a_setting_checked_like_the_others(tmp_path):
    from darwind.config import ConfigError, load_config
    assert load_config().fall.recover == "command"          # daemon.yaml's default
    path = tmp_path / "local.yaml"
    path.write_text("fall:\n  recover: off\n")              # YAML's bare off is false
    assert load_config(path).fall.recover == "off"
    assert load_config(path).loop_config.recover == "off"
    path.write_text("fall:\n  recover: sometimes\n")
    with pytest.raises(ConfigError, match=r"local.yaml:2: fall.recover: 'sometimes' is not one "
                       r"of 'off', 'command', 'auto'"):
        load_config(path)
