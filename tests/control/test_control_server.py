"""The command server against real clients on a real Unix socket: every bad request, every limit."""

from __future__ import annotations

import json
import logging
import time

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import darwind
from control_helpers import STATUS, TABLES, connect, reply_to
from darwind.control import jsonrpc
from darwind.control.ctl import ClientError
from darwind.control.methods import PROTOCOL_VERSION, method_table
from darwind.control.server import ControlServer, ServerConfig
from darwind.testing import wait_for


def req(method: str, params: object = None, ident: object = 1) -> bytes:
    message: dict = {"jsonrpc": "2.0", "method": method, "id": ident}
    if params is not None:
        message["params"] = params
    return json.dumps(message).encode()


def test_hello_names_the_daemon_and_protocol_versions(server, client):
    hello = {"daemon": "darwind", "version": darwind.__version__, "protocol": PROTOCOL_VERSION}
    assert client.hello == hello
    with connect(server.config.path, greeting=False) as raw:
        assert raw.receive() == {"jsonrpc": "2.0", "method": "hello", "params": hello}


def test_status_is_answered(client):
    assert client.request("status") == {"jsonrpc": "2.0", "result": STATUS, "id": 1}


BAD_REQUESTS = [
    # (line, code, words the message must contain)
    (b"walk please", -32700, ["not JSON"]),
    (b"\xff\xfe\x00\x81binary\x00garbage", -32700, ["not UTF-8", "0xff"]),
    (req("walk.set", {"compass": 1}).replace(b"1}", b"NaN}"), -32700, ["NaN is not JSON"]),
    (b"[" * 30000 + b"]" * 30000, -32700, ["nested too deeply"]),
    (b'"status"', -32600, ["must be a JSON object", '"status"']),
    (b"42", -32600, ["must be a JSON object"]),
    (b'{"jsonrpc": "1.0", "method": "status", "id": 1}', -32600, ['"jsonrpc" must be "2.0"']),
    (b'{"jsonrpc": "2.0", "method": "status", "id": true}', -32600, ["id true"]),
    (b'{"jsonrpc": "2.0", "method": "status", "id": {"n": 1}}', -32600, ["must be a string, an "
                                                                         "integer or null"]),
    (b'{"jsonrpc": "2.0", "method": 7, "id": 1}', -32600, ['"method" must be a string']),
    (b'{"jsonrpc": "2.0", "method": "status", "param": {}, "id": 1}', -32600,
     ["unknown member 'param'", "did you mean 'params'"]),
    (b'{"jsonrpc": "2.0", "method": "status", "params": "all", "id": 1}', -32600,
     ['"params" must be an object']),
    (b"[]", -32600, ["empty batch"]),
    (json.dumps([{"jsonrpc": "2.0", "method": "status", "id": i} for i in range(40)]).encode(),
     -32600, ["batch of 40", "limit is 32"]),
    (req("walk.strat"), -32601, ["'walk.strat' not found", "did you mean 'walk.start'"]),
    (req("mode.set", {}), -32602, ["mode.set", "missing required param 'mode'",
                                   "one of idle, walk, ball_follow, head_manual"]),
    (req("walk.set", {"compass": "fast"}), -32602, ["compass", '"fast"', "is not a number"]),
    (req("walk.set", {"compass": True}), -32602, ["is not a number"]),
    (req("torque.set", {"enabled": "on"}), -32602, ["enabled", "is not a boolean"]),
    (req("telemetry.unsubscribe", {"subscription": 1.5}), -32602, ["is not an integer"]),
    (req("walk.set", {"compas": 5}), -32602, ["unknown param 'compas'", "did you mean 'compass'",
                                              "compass, turn, lateral, omega, A_hip, O_kPitch"]),
    (req("walk.set", [8, 0]), -32602, ["named params", "not a list"]),
    (req("walk.set", {"compass": 20}), -32602, ["compass = 20 is out of range",
                                                "number from 0 to 13.7 deg"]),
    (req("walk.set", {"compass": -0.5}), -32602, ["compass = -0.5", "0 to 13.7 deg"]),
    (req("head.set", {"tilt": -40}), -32602, ["tilt = -40 is out of range", "-25 to 40 deg"]),
    (b'{"jsonrpc":"2.0","method":"walk.set","params":{"turn":1e999},"id":1}', -32602,
     ["not a finite number"]),
    (req("mode.set", {"mode": "dance"}), -32602, ['mode = "dance"', "one of idle, walk"]),
    (req("gait.preset", {"name": "tabel2"}), -32602, ["did you mean 'table2'"]),
]


@pytest.mark.parametrize("line,code,words", BAD_REQUESTS,
                         ids=[f"{c}:{w[0]}" for _, c, w in BAD_REQUESTS])
def test_a_bad_request_gets_the_right_error_and_the_connection_goes_on(client, loop, line, code,
                                                                       words):
    reply = reply_to(client, line)
    assert reply["jsonrpc"] == "2.0" and "result" not in reply
    assert reply["error"]["code"] == code, reply
    for word in words:
        assert word in reply["error"]["message"], reply["error"]["message"]
    assert client.request("status")["result"] == STATUS  # still served
    assert loop.applied == []  # nothing bad reached the loop


def test_an_out_of_range_error_carries_the_range_as_data(client):
    error = reply_to(client, req("walk.set", {"compass": 20}))["error"]
    assert error["data"] == {"param": "compass", "value": 20, "expected": "number from 0 to "
                             "13.7 deg", "min": 0, "max": 13.7}


def test_an_invalid_request_echoes_a_valid_id(client):
    reply = reply_to(client, b'{"jsonrpc": "2.0", "method": "walk.strat", "id": "abc"}')
    assert reply["id"] == "abc" and reply["error"]["code"] == -32601


def test_a_command_reaches_the_loop_and_answers_with_its_result(client, loop):
    reply = client.request("walk.set", {"compass": 8, "turn": -2.5})
    assert reply["result"] == {"applied": "walk.set", "compass": 8.0, "turn": -2.5}
    assert loop.applied == [("walk.set", {"compass": 8.0, "turn": -2.5})]


def test_the_loop_refusing_a_command_is_an_error_with_its_reason(client):
    error = client.request("posture.set", {"name": "stand"})["error"]
    assert error["code"] == jsonrpc.COMMAND_FAILED
    assert error["message"] == "posture.set: cannot stand up while walking; walk.stop first"


def test_a_batch_gets_an_array_in_order_without_the_notifications(client, loop):
    batch = [{"jsonrpc": "2.0", "method": "status", "id": 1},
             {"jsonrpc": "2.0", "method": "walk.set", "params": {"compass": 30}, "id": 2},
             {"jsonrpc": "2.0", "method": "walk.stop"},
             {"jsonrpc": "2.0", "method": "no.such"},
             7,
             {"jsonrpc": "2.0", "method": "walk.set", "params": {"omega": 5}, "id": 3}]
    replies = reply_to(client, json.dumps(batch).encode())
    assert [r["id"] for r in replies] == [1, 2, None, 3]
    assert replies[0]["result"] == STATUS
    assert replies[1]["error"]["code"] == -32602
    assert replies[2]["error"]["code"] == -32600
    assert replies[3]["result"] == {"applied": "walk.set", "omega": 5.0}
    assert ("walk.stop", {}) in loop.applied


def test_a_notification_gets_no_reply_but_is_applied(client, loop):
    client.send(b'{"jsonrpc": "2.0", "method": "estop"}\n')
    client.send(b'{"jsonrpc": "2.0", "method": "no.such.method"}\n')  # no reply either
    assert client.request("status")["id"] == 1  # the next line is the status reply
    wait_for(lambda: ("estop", {}) in loop.applied, 30.0, "the estop applied")


def test_blank_lines_are_ignored(client):
    client.send(b"\n\r\n   \n")
    assert client.request("status")["result"] == STATUS


def test_half_a_line_then_hanging_up_executes_nothing(server, loop, caplog):
    caplog.set_level(logging.DEBUG, "darwind.control")
    half = connect(server.config.path)
    half.send(req("estop")[:-5])
    half.close()
    other = connect(server.config.path)
    assert other.request("status")["result"] == STATUS
    wait_for(lambda: server.stats.clients == 1, 30.0, "the server to see the hang-up")
    loop.wait_drains(3)  # an estop executed with the hang-up would be applied by now
    assert loop.applied == []
    assert "hung up inside a line" in caplog.text
    other.close()


def test_a_line_over_the_cap_is_refused_and_the_next_one_served(client):
    client.send(b'{"jsonrpc": "2.0", "method": "status", "params": {"x": "')
    for _ in range(5):
        client.send(b"y" * 20000)  # 100 kB without a newline
    client.send(b'"}, "id": 9}\n')
    error = client.receive()["error"]
    assert error["code"] == -32600 and "line longer than 65536 bytes" in error["message"]
    assert client.request("status")["result"] == STATUS


def test_an_over_long_line_that_arrives_whole_is_refused_too(client):
    reply = reply_to(client, req("walk.set", {"x": "y" * 70000}))
    assert reply["error"]["code"] == -32600 and "65536" in reply["error"]["message"]
    assert client.request("status")["result"] == STATUS


def test_too_many_clients_are_refused_with_a_reason(make_server):
    server = make_server(max_clients=2)
    first, second = connect(server.config.path), connect(server.config.path)
    third = connect(server.config.path, greeting=False)
    refusal = third.receive()
    assert refusal["error"]["code"] == jsonrpc.TOO_MANY_CLIENTS
    assert "at most 2" in refusal["error"]["message"]
    with pytest.raises(ClientError, match="closed the connection"):
        third.receive()  # and hung up
    first.close()
    wait_for(lambda: server.stats.clients == 1, 30.0, "the server to see the hang-up")
    fourth = connect(server.config.path)
    assert fourth.hello["daemon"] == "darwind"
    for c in (second, third, fourth):
        c.close()


def test_a_subscriber_that_never_reads_is_dropped_while_others_are_answered(make_server, caplog):
    big = {"mode": "walk" + "x" * 32000}
    server = make_server(telemetry=lambda: big, max_output=64 * 1024)
    lazy = connect(server.config.path)
    assert lazy.request("telemetry.subscribe", {"fields": ["mode"], "rate": 50})["result"]
    # lazy reads nothing more; a busy client keeps being answered meanwhile
    busy = connect(server.config.path)

    def answered_until_dropped() -> bool:
        assert busy.request("status")["result"] == STATUS
        return server.stats.dropped > 0
    wait_for(answered_until_dropped, 30.0, "the server to drop the subscriber that never reads",
             interval=0.03)  # under the rate limit
    assert server.stats.dropped == 1
    assert "not reading" in caplog.text
    assert server.stats.clients == 1
    lazy.close()
    busy.close()


@pytest.mark.perf
def test_a_busy_client_is_answered_within_100_ms_while_a_subscriber_is_dropped(make_server):
    big = {"mode": "walk" + "x" * 32000}
    server = make_server(telemetry=lambda: big, max_output=64 * 1024)
    lazy = connect(server.config.path)
    lazy.request("telemetry.subscribe", {"fields": ["mode"], "rate": 50})
    busy = connect(server.config.path)
    worst = 0.0
    deadline = time.monotonic() + 10
    while server.stats.dropped == 0 and time.monotonic() < deadline:
        started = time.monotonic()
        assert busy.request("status")["result"] == STATUS
        worst = max(worst, time.monotonic() - started)
        time.sleep(0.03)  # under the rate limit
    assert server.stats.dropped == 1 and worst < 0.1, worst
    lazy.close()
    busy.close()


def test_a_stalled_loop_times_out_one_command_without_delaying_anyone(make_server, loop):
    server = make_server(reply_timeout=0.5)
    loop.running.clear()
    waiting, other = connect(server.config.path), connect(server.config.path)
    waiting.send(req("walk.start") + b"\n")
    started = time.monotonic()
    for _ in range(5):
        assert other.request("status")["result"] == STATUS
    error = waiting.receive()["error"]
    assert time.monotonic() - started >= 0.45
    assert error["code"] == jsonrpc.TIMEOUT
    assert "did not apply it within 0.5 s" in error["message"]
    waiting.close()
    other.close()


@pytest.mark.perf
def test_a_stalled_loop_delays_nobody_else(make_server, loop):
    server = make_server(reply_timeout=0.5)
    loop.running.clear()
    waiting, other = connect(server.config.path), connect(server.config.path)
    waiting.send(req("walk.start") + b"\n")
    started = time.monotonic()
    for _ in range(5):
        assert other.request("status")["result"] == STATUS
    assert time.monotonic() - started < 0.2
    assert waiting.receive()["error"]["code"] == jsonrpc.TIMEOUT
    waiting.close()
    other.close()


def test_replies_keep_request_order_behind_a_waiting_command(server, client, loop):
    loop.running.clear()
    client.send(req("walk.start", ident=1) + b"\n" + req("status", ident=2) + b"\n")
    wait_for(lambda: server.stats.requests == 2, 30.0, "both requests read")  # status waits
    loop.running.set()
    assert [client.receive()["id"], client.receive()["id"]] == [1, 2]


def test_a_full_inbox_answers_busy(client, loop):
    loop.running.clear()
    for _ in range(8):  # fills the fake loop's inbox (capacity 8)
        client.send(b'{"jsonrpc": "2.0", "method": "walk.stop"}\n')
    error = client.request("walk.start")["error"]
    assert error["code"] == jsonrpc.BUSY and "inbox holds 8 commands" in error["message"]


def test_a_failing_handler_is_an_internal_error_and_the_server_goes_on(make_server, loop, caplog):
    handlers = loop.handlers()
    handlers["calibration.reload"] = lambda params: {}["calibration"]
    server = make_server(handlers=handlers)
    c = connect(server.config.path)
    error = c.request("calibration.reload")["error"]
    assert error["code"] == jsonrpc.INTERNAL_ERROR
    assert "calibration.reload: internal error (KeyError" in error["message"]
    assert "handler of calibration.reload failed" in caplog.text
    assert c.request("status")["result"] == STATUS
    c.close()


# -- construction -----------------------------------------------------------------------------

def test_methods_without_handlers_are_refused_at_construction(tmp_path):
    with pytest.raises(ValueError, match="without a handler: status, walk.start"):
        ControlServer(method_table(TABLES), ServerConfig(str(tmp_path / "s")))


def test_a_burst_smaller_than_a_batch_is_a_configuration_error(tmp_path):
    with pytest.raises(ValueError, match="a full batch could never pass"):
        ServerConfig(str(tmp_path / "s"), burst=10, max_batch=32)


# -- fuzz -------------------------------------------------------------------------------------

def _json_values():
    scalars = st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False) | st.text()
    return st.recursive(scalars, lambda inner: st.lists(inner, max_size=4)
                        | st.dictionaries(st.text(max_size=8), inner, max_size=4), max_leaves=12)


def _requests():
    names = st.sampled_from([m.name for m in method_table(TABLES)] + ["nope", ""])
    params = st.dictionaries(st.sampled_from(["compass", "turn", "pan", "mode", "name",
                                              "enabled", "fields", "rate", "bogus"]),
                             _json_values(), max_size=3)
    return st.fixed_dictionaries({"jsonrpc": st.sampled_from(["2.0", "1.0"]), "method": names},
                                 optional={"params": params, "id": st.integers(0, 99)})


LINES = (st.binary(max_size=200).map(lambda b: b.replace(b"\n", b" "))
         | _json_values().map(lambda v: json.dumps(v).encode())
         | _requests().map(lambda r: json.dumps(r).encode())
         | st.lists(_requests(), min_size=1, max_size=5).map(lambda r: json.dumps(r).encode()))


@pytest.fixture
def fuzz_client(make_server):
    """A client of a server whose rate limit stays out of the way of the fuzzer."""
    c = connect(make_server(rate=1e6, burst=100000).config.path)
    yield c
    c.close()


@settings(max_examples=150, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(lines=st.lists(LINES, min_size=1, max_size=5))
def test_random_lines_never_stop_the_server_answering(fuzz_client, lines):
    probe = b'{"jsonrpc": "2.0", "method": "status", "id": "probe"}'  # random ids are integers
    fuzz_client.send(b"".join(line + b"\n" for line in lines) + probe + b"\n")
    while True:  # the replies to the random lines come first (a hang-up raises ClientError)
        reply = fuzz_client.receive()
        if isinstance(reply, dict) and reply.get("id") == "probe":
            break
        assert isinstance(reply, list) or "method" in reply or "error" in reply \
            or "result" in reply, reply
    assert reply["result"] == STATUS


def test_a_result_json_cannot_hold_is_an_internal_error(make_server, loop, caplog):
    handlers = loop.handlers()
    handlers["status"] = lambda params: {"when": object()}
    c = connect(make_server(handlers=handlers).config.path)
    error = c.request("status")["error"]
    assert error["code"] == jsonrpc.INTERNAL_ERROR and "the reply is not JSON" in error["message"]
    assert "a reply is not JSON" in caplog.text
    assert "result" in c.request("walk.stop")
    c.close()


def test_a_blocking_handler_is_named_in_the_log(make_server, loop, caplog):
    handlers = loop.handlers()
    handlers["walk.stop"] = lambda params: time.sleep(0.03)  # as if it waited on the loop
    c = connect(make_server(handlers=handlers).config.path)
    assert c.request("walk.stop")["result"] is None
    assert "the handler of walk.stop took" in caplog.text
    assert "return the Pending instead of waiting on it" in caplog.text
    c.close()
