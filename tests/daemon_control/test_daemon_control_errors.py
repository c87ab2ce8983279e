"""Bad requests against a running `darwind run --sim`: each gets the right JSON-RPC error code and
a message that names the problem, and the daemon goes on serving (and walking). Also: every
example docs/socket.md shows is what the real daemon answers.

tests/control covers the server's every rule against fake handlers; these check the same rules
where they meet the daemon's real tables, loop and configuration.
"""

from __future__ import annotations

import io
import json
import os
import socket
import subprocess
import time
from pathlib import Path
from typing import Any

import pytest

from daemon_helpers import MODE, between
from darwind.control import ctl, docs
from darwind.control.ctl import Client, ClientError
from darwind.control.jsonrpc import (COMMAND_FAILED, FORBIDDEN, INVALID_PARAMS, INVALID_REQUEST,
                                     METHOD_NOT_FOUND, PARSE_ERROR, RATE_LIMITED, RpcError,
                                     TOO_MANY_CLIENTS)
from darwind.control.methods import method_table
from darwind.telemetry.record import FAULT_BITS
from darwind.testing import Daemon, wait_for

pytestmark = pytest.mark.e2e

NOBODY = 65534
SYSTEM_PYTHON = "/usr/bin/python3"  # one user nobody may run (the venv's lives under /root)


def error_of(rpc: Client, line: bytes) -> dict[str, Any]:
    """Send one raw line; its error response (asserting it is one)."""
    rpc.send(line)
    response = rpc.receive()
    assert isinstance(response, dict) and "error" in response, response
    return response


def darwinctl(daemon: Daemon, *argv: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    code = ctl.main(["--socket", daemon.socket, *argv], out=out, err=err)
    return code, out.getvalue(), err.getvalue()


def test_out_of_range_values_give_the_allowed_range(daemon: Daemon, rpc: Client) -> None:
    with pytest.raises(RpcError) as bad:
        rpc.call("walk.set", {"compass": 80})
    assert bad.value.code == INVALID_PARAMS
    assert bad.value.message == ("walk.set: compass = 80 is out of range; allowed: number from "
                                 "-16 to 16 deg")
    assert (bad.value.data["min"], bad.value.data["max"]) == (-16.0, 16.0)
    with pytest.raises(RpcError, match=r"omega = 0.5 is out of range; allowed: number from 1 "
                       r"to 12 rad/s"):
        rpc.call("walk.set", {"omega": 0.5})
    with pytest.raises(RpcError, match=r"tau_adv = 1 is out of range; allowed: number from 10 "
                       r"to 5000 rad/s"):
        rpc.call("regulation.set", {"enabled": True, "tau_adv": 1})
    code, _, err = darwinctl(daemon, "head", "--pan", "100")
    assert code == ctl.EXIT_ERROR
    assert "head.set: pan = 100.0 is out of range; allowed: number from -70 to 70 deg" in err
    code, out, _ = darwinctl(daemon, "walk", "--turn", "-40", "--json")
    assert code == ctl.EXIT_ERROR and json.loads(out)["error"]["code"] == INVALID_PARAMS
    assert rpc.call("status")["command"] == {"compass": 9.0, "turn": 0.0, "lateral": 0.0,
                                             "omega": 5.236}


def test_unknown_and_mistyped_params_and_methods_are_named(daemon: Daemon,
                                                           rpc: Client) -> None:
    with pytest.raises(RpcError) as bad:
        rpc.call("walk.set", {"A_hipp": 3})
    assert bad.value.code == INVALID_PARAMS
    assert bad.value.message.startswith("walk.set: unknown param 'A_hipp' (did you mean "
                                        "'A_hip'?); it accepts: compass, turn, lateral, omega, k,")
    code, _, err = darwinctl(daemon, "walk", "--set", "O_knees=40")
    assert code == ctl.EXIT_ERROR and "unknown param 'O_knees' (did you mean 'O_knee'?)" in err
    with pytest.raises(RpcError) as bad:
        rpc.call("walk.strat")
    assert bad.value.code == METHOD_NOT_FOUND
    assert bad.value.message.startswith("method 'walk.strat' not found (did you mean "
                                        "'walk.start'?)")
    cases = [
        ("gait.preset", {}, "gait.preset: missing required param 'name' (one of table1, table2, "
         "table3)"),
        ("gait.preset", {"name": "table4"}, 'gait.preset: name = "table4" is not a known name '
         "(did you mean 'table3'?); allowed: one of table1, table2, table3"),
        ("torque.set", {"enabled": "yes"}, 'torque.set: enabled = "yes" is not a boolean (true '
         "or false); allowed: boolean"),
        ("mode.set", {"mode": "dance"}, 'mode.set: mode = "dance" is not a known name; allowed: '
         "one of idle, walk, ball_follow, head_manual"),
        ("posture.set", {"name": "sit"}, 'posture.set: name = "sit" is not a known name; '
         "allowed: one of stance, init, crouch"),
        ("regulation.set", {"enabled": False, "mechanism": "a_adw"}, "regulation.set: mechanism "
         "= \"a_adw\" is not a known name (did you mean 'a_adv'?); allowed: one of a_adv, a_del, "
         "b_adv, b_del"),
        ("telemetry.subscribe", {"fields": ["mode", "lateness"]}, "telemetry.subscribe: fields = "
         '["mode", "lateness"] has unknown item \'lateness\' (did you mean \'lateness_us\'?)'),
        ("telemetry.subscribe", {"rate": 500}, "telemetry.subscribe: rate = 500 is out of range; "
         "allowed: number from 0.1 to 50 Hz"),
        ("telemetry.unsubscribe", {"subscription": 99}, "telemetry.unsubscribe: no subscription "
         "99 on this connection (yours: none)"),
        ("walk.set", {}, 'walk.set: name at least one parameter, e.g. {"compass": 8}'),
    ]
    for method, params, message in cases:
        with pytest.raises(RpcError) as bad:
            rpc.call(method, params)
        assert bad.value.code == INVALID_PARAMS, (method, params)
        assert bad.value.message.startswith(message), (method, params, bad.value.message)
    assert rpc.call("head.set") == {"pan": 0.0, "tilt": 10.0}     # no params: just the target
    rpc.send(b'{"jsonrpc": "2.0", "method": "walk.set", "params": [8], "id": 5}\n')
    assert rpc.receive()["error"]["message"].startswith("walk.set takes named params")


def test_what_is_not_a_request_gets_its_error_and_the_connection_goes_on(
        daemon: Daemon, rpc: Client) -> None:
    bad = error_of(rpc, b"{nope\n")
    assert (bad["error"]["code"], bad["id"]) == (PARSE_ERROR, None)
    assert bad["error"]["message"].startswith("parse error: not JSON (Expecting property name")
    bad = error_of(rpc, b"\xff\xfe\x00\x13binary\x80\n")
    assert bad["error"]["code"] == PARSE_ERROR
    assert bad["error"]["message"].startswith("parse error: the line is not UTF-8 text "
                                              "(byte 0xff at offset 0)")
    bad = error_of(rpc, b'{"jsonrpc": "2.0", "method": "walk.set", "params": {"compass": NaN},'
                   b' "id": 3}\n')
    assert bad["error"]["code"] == PARSE_ERROR and "NaN is not JSON" in bad["error"]["message"]
    bad = error_of(rpc, b"42\n")
    assert bad["error"] == {"code": INVALID_REQUEST, "message": "invalid request: a request "
                            "must be a JSON object, got 42"}
    bad = error_of(rpc, b'{"jsonrpc": "1.0", "method": "status", "id": 4}\n')
    assert bad["id"] == 4 and '"jsonrpc" must be "2.0", got "1.0"' in bad["error"]["message"]
    bad = error_of(rpc, b'{"jsonrpc": "2.0", "method": "status", "id": {"n": 1}}\n')
    assert "must be a string, an integer or null" in bad["error"]["message"]
    bad = error_of(rpc, b'{"jsonrpc": "2.0", "method": "status", "parms": {}, "id": 6}\n')
    assert "unknown member 'parms' (did you mean 'params'?)" in bad["error"]["message"]
    bad = error_of(rpc, b"[]\n")
    assert bad["error"]["message"] == "invalid request: empty batch"
    too_many = json.dumps([{"jsonrpc": "2.0", "method": "status", "id": k} for k in range(33)])
    bad = error_of(rpc, too_many.encode() + b"\n")
    assert bad["error"]["message"] == ("invalid request: batch of 33 requests; the limit is 32, "
                                       "split it")
    rpc.send(b'[1, {"jsonrpc": "2.0", "method": "status", "id": 8}]\n')
    first, second = rpc.receive()
    assert first["error"]["code"] == INVALID_REQUEST and second["result"]["ready"]
    bad = error_of(rpc, b'{"jsonrpc": "2.0", "method": "status", "id": 9, "pad": "'
                   + b"x" * (70 * 1024) + b'"}\n')
    assert bad["error"]["message"].startswith("invalid request: line longer than 65536 bytes, "
                                              "dropped")
    # a notification (no id) gets no reply, even when it is wrong
    rpc.send(b'{"jsonrpc": "2.0", "method": "walk.set", "params": {"compass": 99}}\n')
    assert rpc.call("status")["command"]["compass"] == 9.0
    # a line may arrive in pieces
    rpc.send(b'{"jsonrpc": "2.0", "method": "sta')
    rpc.send(b'tus", "id": 10}\n')
    assert rpc.receive()["id"] == 10


def test_walking_is_refused_in_the_safe_state_with_the_way_out(daemon: Daemon,
                                                               rpc: Client) -> None:
    rpc.call("estop")
    with pytest.raises(RpcError) as refused:
        rpc.call("walk.start")
    assert refused.value.code == COMMAND_FAILED
    assert refused.value.message == ("walk.start: cannot walk in mode 'safe': set mode idle "
                                     "first to stand up")
    with pytest.raises(RpcError, match="posture.set: not in mode 'safe'"):
        rpc.call("posture.set", {"name": "crouch"})
    code, _, err = darwinctl(daemon, "walk", "start")
    assert code == ctl.EXIT_ERROR and "set mode idle first to stand up" in err
    rpc.call("mode.set", {"mode": "idle"})
    with pytest.raises(RpcError, match="the robot is still standing up; try again when status "
                       "says ready"):
        rpc.call("mode.set", {"mode": "walk"})
    with pytest.raises(RpcError, match="cannot walk in mode 'starting': wait until the robot "
                       "stands"):
        rpc.call("walk.start")


def test_a_half_line_then_a_hang_up_runs_nothing(daemon: Daemon, rpc: Client) -> None:
    rpc.call("walk.start")
    with daemon.client() as half:
        half.send(b'{"jsonrpc": "2.0", "method": "estop", "id": 1')
    hung_up = rpc.call("status")["cycles"]
    after = between(daemon.records_through(hung_up + 50), hung_up, hung_up + 50)
    assert set(after["mode"]) == {MODE["walk"]} and after["walking"].all()
    assert not (after["faults"] & FAULT_BITS["estop"]).any()
    status = rpc.call("status")
    assert status["walking"] and status["faults"] == {}


FLOOD = 150


def _flood(client: Client) -> None:
    """FLOOD status requests in one write."""
    client.send(b"".join(json.dumps({"jsonrpc": "2.0", "method": "status", "id": k}).encode()
                         + b"\n" for k in range(FLOOD)))


def test_a_flood_is_rate_limited_and_others_are_served_meanwhile(daemon: Daemon,
                                                                 rpc: Client) -> None:
    with daemon.client() as flood:
        count = FLOOD
        _flood(flood)
        assert rpc.call("status")["ready"]
        replies = [flood.receive() for _ in range(count)]
    limited = [r for r in replies if "error" in r]
    assert all(r["error"]["code"] == RATE_LIMITED for r in limited)
    assert limited and limited[0]["error"]["message"].startswith(
        "rate limit: at most 50 requests/s per client (bursts of 50)")
    assert len(replies) - len(limited) >= 50
    assert sorted(r["id"] for r in replies) == list(range(count))


@pytest.mark.perf
def test_others_are_answered_within_half_a_second_of_a_flood(daemon: Daemon, rpc: Client) -> None:
    with daemon.client() as flood:
        _flood(flood)
        started = time.monotonic()
        assert rpc.call("status")["ready"]
        answered = time.monotonic() - started
        for _ in range(FLOOD):
            flood.receive()
    assert answered < 0.5, f"status answered {answered * 1e3:.0f} ms into a flood"


def test_a_subscriber_that_does_not_read_is_dropped(daemon: Daemon, rpc: Client) -> None:
    sleeper = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    sleeper.connect(daemon.socket)
    try:
        sleeper.sendall(b"".join(json.dumps({"jsonrpc": "2.0", "method": "telemetry.subscribe",
                                             "params": {"rate": 50}, "id": k}).encode() + b"\n"
                                 for k in range(4)))

        def dropped() -> bool:
            return "not reading:" in daemon.log.read_text(errors="replace")
        wait_for(dropped, 60.0, "the daemon to drop a subscriber that does not read", 0.1)
        sleeper.settimeout(5.0)
        while sleeper.recv(1 << 20):
            pass                                     # what was sent, then the end of stream
    finally:
        sleeper.close()
    assert rpc.call("status")["ready"]


def test_the_client_cap_and_the_allow_list_refuse_with_a_reason(daemon: Daemon,
                                                                rpc: Client) -> None:
    extra: list[Client] = []
    try:
        while True:
            client = Client(daemon.socket).connect(greeting=False)
            extra.append(client)
            first = client.receive()
            if "error" in first:
                break
            assert len(extra) <= 8, "more than max_clients connections were accepted"
        assert first["error"]["code"] == TOO_MANY_CLIENTS
        assert "darwind serves at most 8 at once" in first["error"]["message"]
        with pytest.raises(ClientError, match="closed the connection"):
            client.receive()                         # and hung up
    finally:
        for client in extra:
            client.close()

    def welcomed() -> bool:
        try:
            with Client(daemon.socket).connect() as probe:
                return probe.hello["daemon"] == "darwind"
        except ClientError:
            return False
    wait_for(welcomed, 30.0, "a free client slot once the extra clients hung up")


def as_nobody(*argv: str) -> subprocess.CompletedProcess[str]:
    """The system Python as user and group nobody, with no supplementary groups."""
    return subprocess.run([SYSTEM_PYTHON, *argv], user=NOBODY, group=NOBODY, extra_groups=[],
                          capture_output=True, text=True, timeout=30, cwd="/")


@pytest.mark.skipif(os.geteuid() != 0 or not os.path.exists(SYSTEM_PYTHON),
                    reason="connects as user nobody, which needs root and a system Python")
def test_a_peer_not_on_the_allow_list_is_refused_and_logged(daemon: Daemon) -> None:
    probe = ("import socket, sys; s = socket.socket(socket.AF_UNIX); s.settimeout(5); "
             "s.connect(sys.argv[1]); print(s.recv(4096).decode(), end='')")
    run_dir = Path(daemon.socket).parent
    denied = as_nobody("-c", probe, daemon.socket)
    assert denied.returncode != 0 and "PermissionError" in denied.stderr   # 0750 directory
    os.chmod(run_dir, 0o755)
    os.chmod(daemon.socket, 0o666)
    try:
        refused = as_nobody("-c", probe, daemon.socket)
    finally:
        os.chmod(run_dir, 0o750)
        os.chmod(daemon.socket, 0o660)
    error = json.loads(refused.stdout)["error"]
    assert error["code"] == FORBIDDEN
    assert error["message"].startswith(f"permission denied: uid {NOBODY} (nobody) is not allowed "
                                       "to command darwind")
    logged = [line for line in daemon.log.read_text().splitlines() if "refused pid" in line]
    assert logged and f"uid {NOBODY} (nobody)" in logged[-1] and "permission denied" in logged[-1]


def _json_shape(value: Any) -> Any:
    """A value's JSON structure: objects by key, every other value by its JSON type."""
    if isinstance(value, dict):
        return {k: _json_shape(v) for k, v in value.items()}
    if isinstance(value, bool):
        return "boolean"
    if isinstance(value, (int, float)):
        return "number"
    return type(value).__name__


# Examples whose answer is exactly what the daemon answers from where this test takes it (the
# rest depend on time or ids: their shape must match).
EXACT = {"walk.start", "walk.set", "gait.preset", "walk.stop", "head.set", "posture.set",
         "regulation.set", "mode.set", "estop", "motion.list", "motion.play", "getup",
         "gait.engine"}


def test_every_documented_example_is_what_the_daemon_answers(daemon: Daemon,
                                                             rpc: Client) -> None:
    methods = {m.name: m for m in method_table(docs.daemon_tables())}
    order = ["status", "walk.start", "walk.set", "gait.preset", "walk.stop", "head.set",
             "posture.set", "regulation.set", "calibration.reload", "telemetry.subscribe",
             "telemetry.unsubscribe", "motion.list", "motion.play", "motion.stop", "mode.set",
             "torque.set", "estop", "getup", "gait.engine"]
    assert sorted(order) == sorted(methods)
    subscription = None
    for name in order:
        example = methods[name].example
        params = dict(example.params)
        if name == "motion.play":   # refused until walk.stop's ramp has ended
            wait_for(lambda: rpc.call("status")["stopped"], 10.0, "the walk to stop")
        if name == "telemetry.unsubscribe":
            params["subscription"] = subscription
        result = rpc.call(name, params)
        if name == "telemetry.subscribe":
            subscription = result["subscription"]
            result = result | {"subscription": 1}
        if name == "telemetry.unsubscribe":
            assert result == {"unsubscribed": [subscription]}
            continue
        if name in EXACT:
            assert result == example.result, name
        else:
            assert _json_shape(result) == _json_shape(example.result), name
        if name == "posture.set":
            rpc.call("posture.set", {"name": "stance"})
        if name == "regulation.set":
            rpc.call("regulation.set", {"enabled": True})
        if name == "gait.engine":          # switched in the safe state: the daemon's own again
            rpc.call("gait.engine", {"name": "cpg"})
