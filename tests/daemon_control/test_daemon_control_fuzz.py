"""Hypothesis throws random messages at a walking daemon: it must keep answering and keep
walking, and (the perf test) keep its loop on time.

For the behaviour the daemon runs on the in-process simulated robot, whose replies never depend
on how busy the machine is. For the timing it is `darwind run --port <pty>` on `darwind sim-bus`
in another process, as on the real robot, whose bus is hardware: the simulated devices do not
share the daemon's CPU time or its interpreter lock, so what the loop's timing shows is the
daemon's own doing (and a sim-bus held up by a busy machine for 10 cycles stops the walk, as a
silent bus should: one more reason that figure is for a quiet machine).

Each example is one client's session: a few lines (requests to the daemon's real methods with
mostly wrong params, batches, near-miss and random method names, any JSON, binary garbage, a
too-deep nest, an over-long line) sent in random chunk sizes, sometimes ending in half a line,
then a hang-up. Every byte the daemon sends back must be well-formed JSON-RPC, and afterwards a
separate control connection's `status` must answer and say the robot still walks. The requests
that could be valid are the ones that do not stop a walk (a valid `walk.set` or regulation value
could: those get values no range accepts), so "still walking" is a fair demand.

After the fuzz: a new connection's `status` must answer correctly; the record of the fuzz window
must show every cycle walking with both phases advancing; and, in the perf test, the loop must
have met its timing target all through it: wake-up lateness p99 <= 0.3 ms, no overrun. A window
of plain walking just before the fuzz is measured too, for the failure message only: when it
misses the target as well, the machine was too busy to judge the daemon (a pty's bytes go
through a kernel worker thread of ordinary priority, which other real-time processes on a
two-core machine can hold up for milliseconds; sim-bus silent for 10 cycles stops the walk, as a
silent bus should).
"""

from __future__ import annotations

import json
import selectors
import socket
import time
from pathlib import Path
from typing import Any, Iterator

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from daemon_helpers import MODE, between, fast, running, settle_idle
from darwind.control import docs, jsonrpc
from darwind.control.methods import method_table
from darwind.testing import Daemon, simulated_robot, wait_for

pytestmark = pytest.mark.e2e

LATENESS_P99_US = 300.0  # the loop's target for its wake-up lateness
BASELINE_S = 3.0
SESSIONS_RUN = 200
EXCHANGE_TIMEOUT_S = 30.0
CODES = {value for name, value in vars(jsonrpc).items()
         if name.isupper() and isinstance(value, int) and -32768 <= value <= -32000}

TABLE = {m.name: m for m in method_table(docs.daemon_tables())}
WALK_NAMES = [p.name for p in TABLE["walk.set"].params]
FIELDS = list(next(p.choices for p in TABLE["telemetry.subscribe"].params if p.name == "fields"))
MECHANISMS = list(next(p.choices for p in TABLE["regulation.set"].params
                       if p.name == "mechanism"))
PRESETS = list(TABLE["gait.preset"].params[0].choices)

JSON = st.recursive(
    st.none() | st.booleans() | st.integers(-2**70, 2**70)
    | st.floats(allow_nan=False, allow_infinity=False) | st.text(max_size=16),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner,
                                                                 max_size=4),
    max_leaves=12)
# Values no walk.set or regulation parameter accepts (the widest range is 1 .. 10000).
BAD_VALUE = (st.floats(min_value=1e6, max_value=1e300) | st.floats(min_value=-1e300, max_value=-1e6)
             | st.none() | st.booleans() | st.text(max_size=8)
             | st.lists(st.integers(), max_size=3))
PARAMS: dict[str, st.SearchStrategy[Any]] = {
    "status": st.dictionaries(st.text(max_size=6), JSON, max_size=2),
    "walk.start": st.dictionaries(st.text(max_size=6), JSON, max_size=2),
    "walk.set": st.dictionaries(st.sampled_from(WALK_NAMES) | st.text(max_size=12), BAD_VALUE,
                                max_size=4),
    "gait.preset": st.fixed_dictionaries({}, optional={"name": st.sampled_from(PRESETS) | JSON}),
    "head.set": st.dictionaries(st.sampled_from(["pan", "tilt"]) | st.text(max_size=5), JSON,
                                max_size=3),
    "regulation.set": st.fixed_dictionaries({}, optional={
        "enabled": st.booleans() | JSON, "mechanism": st.sampled_from(MECHANISMS) | JSON,
        "tau_adv": BAD_VALUE, "load_hysteresis": BAD_VALUE}),
    "calibration.reload": st.dictionaries(st.text(max_size=6), JSON, max_size=1),
    "telemetry.subscribe": st.fixed_dictionaries({}, optional={
        "fields": st.lists(st.sampled_from(FIELDS) | st.text(max_size=8), max_size=5) | JSON,
        "rate": JSON | st.floats(0.1, 50.0)}),
    "telemetry.unsubscribe": st.fixed_dictionaries({}, optional={"subscription": JSON}),
}
assert set(PARAMS) < set(TABLE), "fuzzed methods that the daemon does not have"


def _mutations(name: str) -> st.SearchStrategy[str]:
    """A method name with one character changed, inserted or dropped."""
    return st.integers(0, len(name)).flatmap(lambda k: st.sampled_from([
        name[:k] + "x" + name[k + 1:], name[:k] + "." + name[k:], name[:k] + name[k + 1:]]))


def _not_a_method(value: Any) -> bool:
    """Whether a value drawn as a wrong method name really is no method's name: a mutation may
    leave a name as it is (dropping the character after the last), and hypothesis offers the
    string constants it finds in the code, so either could be `walk.stop` or `estop`, which end
    the walk this test demands."""
    return not (isinstance(value, str) and value in TABLE)


METHOD_NAMES = (st.sampled_from(sorted(TABLE)).flatmap(_mutations) | st.text(max_size=24)
                | st.sampled_from(["", ".", "rpc.discover", "walk", "Status", "estop "]))
IDS = st.integers(-2**40, 2**40) | st.text(max_size=8) | st.none() | JSON


@st.composite
def requests(draw: st.DrawFn) -> Any:
    """A request object: to a real (safe) method with fuzzed params, or to a wrong name."""
    if draw(st.booleans()):
        method = draw(st.sampled_from(sorted(PARAMS)))
        params: Any = draw(PARAMS[method] | st.just(None) | st.lists(JSON, max_size=3))
    else:
        method = draw((METHOD_NAMES | JSON).filter(_not_a_method))
        params = draw(JSON)
    message: dict[str, Any] = {"jsonrpc": draw(st.sampled_from(["2.0"] * 6 + ["1.0", 2.0]))}
    message["method"] = method
    if params is not None:
        message["params"] = params
    if draw(st.integers(0, 4)):      # mostly with an id: those must be answered
        message["id"] = draw(IDS)
    if not draw(st.integers(0, 15)):
        message[draw(st.text(max_size=6))] = draw(JSON)
    return message


def _line(value: Any) -> bytes:
    return json.dumps(value).encode() + b"\n"


LINES = st.one_of(
    requests().map(_line),
    st.lists(requests(), min_size=0, max_size=40).map(_line),        # batches, some too big
    JSON.map(_line),
    st.binary(max_size=300).map(lambda b: b + b"\n"),
    st.sampled_from([b"[" * 5000 + b"\n",                              # nested too deeply
                     b'{"jsonrpc": "2.0", "method": "status", "id": 1, "pad": "'
                     + b"x" * 70_000 + b'"}\n',                        # over the line cap
                     b"\n\n   \n", b"\x00" * 64 + b"\n"]),
)
SESSIONS = st.tuples(st.lists(LINES, min_size=1, max_size=8),
                     st.one_of(st.just(b""), requests().map(lambda r: _line(r)[:-1]).flatmap(
                         lambda line: st.integers(0, len(line)).map(lambda k: line[:k]))),
                     st.integers(1, 4096))


@pytest.fixture(scope="module")
def daemon(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Daemon]:
    """`darwind run --sim`: the daemon on the in-process simulated robot."""
    with running(tmp_path_factory.mktemp("fuzz")) as d:
        yield d


@pytest.fixture(scope="module")
def daemon_on_a_pty(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Daemon]:
    """`darwind run --port <pty>` on `darwind sim-bus` in another process (as on the real robot,
    whose bus is hardware: the simulated devices do not share the daemon's CPU or its GIL)."""
    directory: Path = tmp_path_factory.mktemp("fuzz-pty")
    with simulated_robot(directory, config=fast(), realtime=True) as d:
        yield d


def valid_message(message: Any) -> bool:
    """Whether one decoded line is a JSON-RPC 2.0 response, batch of responses or notification."""
    if isinstance(message, list):
        return bool(message) and all(isinstance(m, dict) and "method" not in m
                                     and valid_message(m) for m in message)
    if not isinstance(message, dict) or message.get("jsonrpc") != "2.0":
        return False
    if "method" in message:
        return message["method"] in ("hello", "telemetry") and isinstance(message["params"],
                                                                          dict)
    if "error" in message:
        error = message["error"]
        return (set(message) == {"jsonrpc", "error", "id"} and error["code"] in CODES
                and isinstance(error["message"], str) and error["message"] != "")
    return set(message) == {"jsonrpc", "result", "id"}


def exchange(path: str, payload: bytes, chunk: int) -> list[Any]:
    """One client session: send `payload` in chunks while reading, hang up, read to the end."""
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    sock.connect(path)
    sock.setblocking(False)
    selector = selectors.DefaultSelector()
    selector.register(sock, selectors.EVENT_READ | selectors.EVENT_WRITE)
    received = bytearray()
    sent = 0
    deadline = time.monotonic() + EXCHANGE_TIMEOUT_S
    try:
        while True:
            left = deadline - time.monotonic()
            assert left > 0, f"the daemon did not finish the session in {EXCHANGE_TIMEOUT_S} s"
            for _, mask in selector.select(left):
                if mask & selectors.EVENT_WRITE:
                    try:
                        sent += sock.send(payload[sent:sent + chunk])
                    except BlockingIOError:
                        pass
                    except (BrokenPipeError, ConnectionResetError):
                        sent = len(payload)     # refused or dropped: the daemon hung up on us
                    if sent >= len(payload):
                        try:
                            sock.shutdown(socket.SHUT_WR)
                        except OSError:
                            pass
                        selector.modify(sock, selectors.EVENT_READ)
                if mask & selectors.EVENT_READ:
                    try:
                        data = sock.recv(65536)
                    except BlockingIOError:
                        continue
                    except ConnectionResetError:
                        data = b""
                    if not data:
                        return [json.loads(line) for line in received.split(b"\n")[:-1]]
                    received += data
    finally:
        selector.close()
        sock.close()


def timing(records: np.ndarray) -> dict[str, float]:
    """A window's loop timing: lateness percentiles (µs), its cycles and the overruns in it."""
    late = records["lateness_us"].astype(float)
    return {"p50": float(np.percentile(late, 50)), "p99": float(np.percentile(late, 99)),
            "max": float(late.max()), "cycles": float(len(late)),
            "overruns": float(records["overruns"][-1] - records["overruns"][0])}


def shown(window: dict[str, float]) -> str:
    """A window's timing in words."""
    return (f"lateness p50 {window['p50']:.0f} p99 {window['p99']:.0f} max {window['max']:.0f} µs,"
            f" {window['overruns']:.0f} overruns in {window['cycles']:.0f} cycles")


def _fuzz(daemon: Daemon, baseline_s: float = 0.0
          ) -> tuple[np.ndarray, dict[str, float] | None, dict[str, float]]:
    """A baseline window of `baseline_s` of plain walking, then SESSIONS_RUN fuzzed sessions,
    each checked (well-formed replies; still walking after it); then a fresh connection's
    status. The records of the fuzz window, and the baseline's and the fuzz window's timing."""
    control = daemon.client()
    settle_idle(control)
    control.call("walk.start")
    # the baseline: plain walking, recorded in this run just before the fuzz
    base_from = control.call("status")["cycles"] + 125
    base_to = base_from + round(baseline_s * 125)
    wait_for(lambda: control.call("status")["cycles"] >= base_to, baseline_s + 30.0,
             "the walk to ramp up and the baseline window")
    sessions = 0

    @settings(max_examples=SESSIONS_RUN, deadline=None, database=None,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                     HealthCheck.filter_too_much])
    @given(SESSIONS)
    def session(case: tuple[list[bytes], bytes, int]) -> None:
        nonlocal sessions
        lines, half, chunk = case
        replies = exchange(daemon.socket, b"".join(lines) + half, chunk)
        sessions += 1
        assert replies, "not even a hello"
        assert replies[0].get("method") == "hello" or (
            replies[0].get("error", {}).get("code") == jsonrpc.TOO_MANY_CLIENTS), replies[0]
        bad = [r for r in replies if not valid_message(r)]
        assert not bad, bad[:3]
        status = control.call("status")
        assert status["walking"] and status["mode"] == "walk", (
            f"not walking after it: {status}\n{daemon.tail(10)}")

    fuzz_from = control.call("status")["cycles"]
    session()
    fuzz_to = control.call("status")["cycles"]
    assert sessions == SESSIONS_RUN, f"hypothesis ran {sessions} sessions, not {SESSIONS_RUN}"
    # keeps answering: a connection made after the fuzz gets a correct status
    with daemon.client() as fresh:
        after = fresh.request("status")
    assert set(after) == {"jsonrpc", "id", "result"}, after
    assert after["result"]["ready"] and after["result"]["cycles"] > fuzz_to, after
    assert after["result"]["mode"] == "walk" and after["result"]["walking"], after
    records = daemon.records_through(fuzz_to)
    fuzzed = between(records, fuzz_from, fuzz_to)
    during = timing(fuzzed)
    baseline = timing(between(records, base_from, base_to)) if baseline_s else None
    print(f"\nfuzz: {sessions} sessions over {during['cycles'] / 125:.1f} s; "
          + (f"baseline: {shown(baseline)}; " if baseline else "") + f"fuzz: {shown(during)}")
    return fuzzed, baseline, during


def test_random_messages_leave_it_answering_and_walking(daemon: Daemon) -> None:
    fuzzed, _, _ = _fuzz(daemon)
    # kept walking all along: every cycle walking, both phases moving on in every 2 s (phase
    # regulation holds a phase until its foot lands or unloads, so a single second may not)
    assert fuzzed["walking"].all() and (fuzzed["mode"] == MODE["walk"]).all()
    phases = np.unwrap(fuzzed["phase"].astype(float), axis=0)
    starts = np.arange(0, len(phases) - 250, 250)
    advance = phases[starts + 250] - phases[starts]
    assert len(starts) and (advance > 2.0).all(), advance.min(axis=0)


@pytest.mark.perf
def test_random_messages_leave_the_loop_on_time(daemon_on_a_pty: Daemon) -> None:
    _, baseline, during = _fuzz(daemon_on_a_pty, BASELINE_S)
    assert baseline is not None
    report = f"baseline: {shown(baseline)}; fuzz: {shown(during)}"
    # on time all along (a cycle so late that the next deadline was skipped counts as an
    # overrun too)
    busy = (" (the baseline misses the target too: the machine was too busy to judge the "
            "daemon)" if baseline["p99"] > LATENESS_P99_US or baseline["overruns"] else "")
    assert during["overruns"] == 0, f"the loop overran during the fuzz: {report}{busy}"
    assert during["p99"] <= LATENESS_P99_US, (
        f"loop lateness p99 {during['p99']:.0f} µs during the fuzz, over the target "
        f"{LATENESS_P99_US:.0f} µs: {report}{busy}")
