"""darwinctl against a real server: every subcommand, human and --json output, and its failures."""

from __future__ import annotations

import argparse
import io
import json
import os
import socket

import pytest

import darwind
from control_helpers import PEER_GROUP, RECORD, STATUS, as_nobody, copy_for_others, needs_root
from darwind.control import ctl
from darwind.control.jsonrpc import Param
from darwind.control.methods import CLIENT_TABLES, COMMANDS, method_table


def run(path: str, *argv: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    code = ctl.main(["--socket", path, *argv], out=out, err=err)
    return code, out.getvalue(), err.getvalue()


def test_status_for_people(server):
    code, out, err = run(server.config.path, "status")
    assert code == 0 and err == ""
    assert out.splitlines() == [
        f"darwind {darwind.__version__} (protocol 1.0) at {server.config.path}",
        "mode                  idle",
        "walking               no",
        "torque                yes",
        "faults                none",
        "loop.cycles           1200",
        "loop.lateness_p99_ms  0.21",
    ]


def test_status_for_scripts(server):
    code, out, _ = run(server.config.path, "--json", "status")
    assert code == 0 and json.loads(out) == STATUS


COMMAND_LINES = [
    (["walk", "--compass", "8", "--turn", "0"], "walk.set", {"compass": 8.0, "turn": 0.0}),
    (["walk", "--omega", "5.236", "--set", "A_hip=20", "--set", "O_kPitch=40"], "walk.set",
     {"omega": 5.236, "A_hip": 20, "O_kPitch": 40}),
    (["walk", "start"], "walk.start", {}),
    (["walk", "stop"], "walk.stop", {}),
    (["preset", "table2"], "gait.preset", {"name": "table2"}),
    (["mode", "ball_follow"], "mode.set", {"mode": "ball_follow"}),
    (["head", "--pan", "10", "--tilt", "-5"], "head.set", {"pan": 10.0, "tilt": -5.0}),
    (["torque", "on"], "torque.set", {"enabled": True}),
    (["torque", "off"], "torque.set", {"enabled": False}),
    (["posture", "crouch"], "posture.set", {"name": "crouch"}),
    (["regulation", "on", "--mechanism", "advance_touchdown", "--set", "tau_adv=0.5"],
     "regulation.set", {"enabled": True, "mechanism": "advance_touchdown", "tau_adv": 0.5}),
    (["regulation", "off"], "regulation.set", {"enabled": False}),
    (["calibration", "reload"], "calibration.reload", {}),
    (["estop"], "estop", {}),
    (["call", "walk.set", '{"turn": -3}'], "walk.set", {"turn": -3.0}),
]


@pytest.mark.parametrize("argv,method,params", COMMAND_LINES, ids=[" ".join(a) for a, _, _ in
                                                                   COMMAND_LINES])
def test_each_subcommand_reaches_the_loop_as_its_method(server, loop, argv, method, params):
    code, out, err = run(server.config.path, *argv)
    assert (code, err) == (0, "")
    assert loop.applied == [(method, params)]
    assert out.split()[:2] == ["applied", method]  # the fake loop's answer, for people


@pytest.mark.parametrize("argv", [["--json", "head", "--pan", "10"],
                                  ["head", "--pan", "10", "--json"]])
def test_a_subcommand_prints_json_for_scripts_wherever_the_flag_goes(server, argv):
    code, out, _ = run(server.config.path, *argv)
    assert code == 0 and json.loads(out) == {"applied": "head.set", "pan": 10.0}


def test_the_parser_reaches_every_method_from_its_documented_example():
    parser = ctl.build_parser()
    for method in method_table(CLIENT_TABLES):
        if method.name not in COMMANDS:
            continue
        argv = COMMANDS[method.name].split()
        for p in method.params:
            if p.name not in method.example.params:
                continue
            value = method.example.params[p.name]
            text = ("on" if value else "off") if isinstance(value, bool) else str(value)
            argv += [text] if p.required else [f"--{p.name}", text]
        args = parser.parse_args(argv)
        chosen = args.verbs[args.action] if getattr(args, "action", None) else args.main
        assert chosen.name == method.name
        assert ctl._params_of(args, method) == (
            {} if getattr(args, "action", None) else dict(method.example.params))


def test_every_param_type_becomes_an_argument():
    parser = argparse.ArgumentParser()
    for param in (Param("fields", list), Param("n", int), Param("x"), Param("on", bool,
                                                                            required=True)):
        ctl._add_param(parser, param)
    args = parser.parse_args(["--fields", "mode,faults", "--n", "3", "--x", "-2.5", "off"])
    assert (args.param_fields, args.param_n, args.param_x, args.param_on) == \
        (["mode", "faults"], 3, -2.5, False)


def test_an_out_of_range_value_is_refused_with_the_range(server, loop):
    code, out, err = run(server.config.path, "walk", "--compass", "20")
    assert code == ctl.EXIT_ERROR and out == ""
    assert err == ("darwinctl: walk.set: compass = 20.0 is out of range; allowed: number from 0 "
                   "to 13.7 deg\n")
    assert loop.applied == []


def test_an_error_for_scripts_is_json_on_stdout(server):
    code, out, _ = run(server.config.path, "--json", "call", "walk.strat")
    assert code == ctl.EXIT_ERROR
    error = json.loads(out)["error"]
    assert error["code"] == -32601 and "did you mean 'walk.start'" in error["message"]


def test_start_with_parameters_is_a_usage_error(server, loop):
    code, _, err = run(server.config.path, "walk", "start", "--compass", "8")
    assert code == ctl.EXIT_USAGE and "either `start` or parameters" in err
    assert loop.applied == []


@pytest.mark.parametrize("argv", [["mode", "dance"], ["torque", "maybe"],
                                  ["call", "walk.set", "{oops"], ["call", "walk.set", "[1]"]])
def test_bad_arguments_are_usage_errors_before_connecting(argv, capsys):
    with pytest.raises(SystemExit) as info:
        ctl.main(["--socket", "/nonexistent/control.sock", *argv])
    assert info.value.code == ctl.EXIT_USAGE
    assert "darwind is not running" not in capsys.readouterr().err


def test_watch_shows_a_live_status_line_per_record(server):
    code, out, _ = run(server.config.path, "watch", "--count", "3", "--rate", "20")
    assert code == 0
    line = ("mode walk (cpg) | phase L +1.57 R -1.57 | cmd compass 8.0 turn +0.0 lateral +0.000 "
            "| load L 12.2 R 0.5 N | late 0.12 ms | faults none")
    assert out.splitlines() == [line] * 3


def test_watch_for_scripts_prints_each_record_as_json(server):
    code, out, _ = run(server.config.path, "--json", "watch", "--count", "2", "--rate", "20")
    records = [json.loads(line) for line in out.splitlines()]
    assert code == 0 and len(records) == 2
    assert records[0] == {k: RECORD[k] for k in records[0]} and "cycle" not in records[0]


class Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_watch_on_a_terminal_rewrites_one_line(server):
    out = Tty()
    assert ctl.main(["--socket", server.config.path, "watch", "--count", "2", "--rate", "20"],
                    out=out, err=io.StringIO()) == 0
    text = out.getvalue()
    assert text.count("\r") == 2 and text.count("\x1b[K") == 2 and text.endswith("\n")
    assert text.count("\n") == 1


def test_the_watch_line_shows_missing_values_and_faults():
    assert ctl.watch_line({"mode": "idle", "phase": [0.5, None], "load": 3,
                           "faults": ["servo_error", "stale_device"]}) == (
        "mode idle | phase L +0.50 R - | cmd compass - turn - lateral - | load L - R - N "
        "| late - ms "
        "| faults servo_error, stale_device")


def test_watch_at_a_rate_the_daemon_refuses(server):
    code, _, err = run(server.config.path, "watch", "--rate", "500")
    assert code == ctl.EXIT_ERROR and "from 0.1 to 50 Hz" in err


# -- when it cannot talk to darwind -----------------------------------------------------------

def test_no_socket_says_darwind_is_not_running_and_how_to_start_it(tmp_path):
    code, out, err = run(str(tmp_path / "control.sock"), "status")
    assert code == ctl.EXIT_NOT_RUNNING and out == ""
    assert "darwind is not running: there is no socket at" in err
    assert "sudo systemctl start darwind" in err and "darwind run --sim" in err


def test_a_socket_nobody_listens_on_says_darwind_is_not_running(tmp_path):
    path = str(tmp_path / "control.sock")
    dead = socket.socket(socket.AF_UNIX)
    dead.bind(path)
    dead.close()
    code, _, err = run(path, "status")
    assert code == ctl.EXIT_NOT_RUNNING
    assert "nothing listens on" in err and "journalctl -u darwind" in err


def test_a_peer_the_daemon_refuses_is_told_why(make_server):
    server = make_server(allow_uids=frozenset({424242}), allow_gids=frozenset({424242}))
    code, _, err = run(server.config.path, "status")
    assert code == ctl.EXIT_FORBIDDEN
    assert "darwind refused the connection: permission denied" in err


def test_the_socket_comes_from_darwind_socket_in_the_environment(server, monkeypatch):
    monkeypatch.setenv("DARWIND_SOCKET", server.config.path)
    monkeypatch.setenv("RUNTIME_DIRECTORY", "/nonexistent")  # another service's, not darwind's
    out, err = io.StringIO(), io.StringIO()
    assert ctl.main(["status"], out=out, err=err) == 0, err.getvalue()


CTL = ["-m", "darwind.control.ctl"]


@needs_root
def test_a_socket_the_user_may_not_open_names_the_group_to_join(make_server, shared_dir):
    run_dir = os.path.join(shared_dir, "run")
    os.mkdir(run_dir, 0o750)
    os.chown(run_dir, 0, PEER_GROUP)
    server = make_server(path=os.path.join(run_dir, "control.sock"))
    os.chown(server.config.path, 0, PEER_GROUP)
    lib = copy_for_others(shared_dir)
    denied = as_nobody([*CTL, "--socket", server.config.path, "status"], pythonpath=lib)
    assert denied.returncode == ctl.EXIT_FORBIDDEN, denied.stderr
    assert f"not permitted to use {server.config.path}" in denied.stderr
    assert f"sudo usermod -aG {PEER_GROUP} $USER" in denied.stderr
    # a member of the group passes the file mode; the daemon's allow-list decides then
    member = as_nobody([*CTL, "--socket", server.config.path, "status"], (PEER_GROUP,), lib)
    assert member.returncode == ctl.EXIT_FORBIDDEN
    assert "darwind refused the connection: permission denied: uid 65534" in member.stderr
