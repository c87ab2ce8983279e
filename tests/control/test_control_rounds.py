"""The server shares the interpreter with the loop: it works in rounds of bounded work with a rest
between them, starts no work just before the loop wakes, and still answers everything, fairly."""

from __future__ import annotations

import threading
import time
from typing import Any, Callable

import pytest

from control_helpers import connect, notifications
from darwind.control import jsonrpc
from darwind.control import rounds as rounds_module
from darwind.control.rounds import ROUND_BUDGET, WAKE_CLEAR, WAKE_GUARD

CALL_S = 0.00012   # what each handler call takes: under the round's budget, two do not fit
SAME_ROUND_S = 0.0001  # calls in one round follow each other within microseconds; a rest is longer
CLIENTS = 4
LINES = 48         # per client, in one write: under the burst, so none is rate limited
PERIOD = 0.008     # the fake loop's wake-ups in the guard test


class Calls:
    """A walk.set handler that keeps the CPU for CALL_S and notes (start, end, client). The
    first call waits for `sent`, so that every client's requests are in before the server goes
    on: how the server shares its rounds must not depend on how fast the test wrote them."""

    def __init__(self) -> None:
        self.log: list[tuple[float, float, float]] = []
        self.sent = threading.Event()

    def __call__(self, params: dict[str, Any]) -> dict[str, Any]:
        if not self.log:
            assert self.sent.wait(30.0), "the clients' requests were not all sent"
        start = time.monotonic()
        while time.monotonic() - start < CALL_S:
            pass
        self.log.append((start, time.monotonic(), params["compass"]))
        return {"compass": params["compass"]}


def flood(make_server: Callable[..., Any], loop: Any, **server: Any) -> Calls:
    """CLIENTS clients each send LINES walk.set requests at once; every reply must come back, in
    each client's order."""
    calls = Calls()
    srv = make_server(handlers={**loop.handlers(), "walk.set": calls}, **server)
    clients = [connect(srv.config.path) for _ in range(CLIENTS)]
    try:
        for who, client in enumerate(clients):
            client.send(b"".join(jsonrpc.encode(jsonrpc.request("walk.set", {"compass": who}, i))
                                 for i in range(LINES)))
        calls.sent.set()
        for who, client in enumerate(clients):
            replies = [client.receive() for _ in range(LINES)]
            assert [r["id"] for r in replies] == list(range(LINES)), replies[:3]
            assert all(r["result"] == {"compass": who} for r in replies), replies[:3]
    finally:
        for client in clients:
            client.close()
    return calls


def test_a_flood_from_many_clients_is_served_in_short_rounds_with_rests_between(make_server,
                                                                                 loop):
    calls = flood(make_server, loop)
    rounds = [[calls.log[0]]]
    for call in calls.log[1:]:
        if call[0] - rounds[-1][-1][1] < SAME_ROUND_S:
            rounds[-1].append(call)
        else:
            rounds.append([call])
    longest = max(len(r) for r in rounds)
    assert longest <= int(ROUND_BUDGET / CALL_S) + 1, (
        f"a round ran {longest} calls of {CALL_S * 1e3:g} ms: its budget is "
        f"{ROUND_BUDGET * 1e3:g} ms")
    # shared fairly: each client's calls are spread over the flood, not served one client after
    # the other
    first_half = [who for _, _, who in calls.log[:len(calls.log) // 2]]
    assert all(first_half.count(who) > LINES / 4 for who in range(CLIENTS)), first_half


def _guarded_flood(make_server: Callable[..., Any], loop: Any) -> tuple[float, Calls]:
    """The flood with the server told the loop wakes every PERIOD from `start`: (start, calls)."""
    start = time.monotonic()

    def next_wake(now: float) -> float:
        return start + (int((now - start) / PERIOD) + 1) * PERIOD

    return start, flood(make_server, loop, next_wake=next_wake)


def test_around_the_loops_wake_ups_every_reply_still_comes_back_in_order(make_server, loop):
    _, calls = _guarded_flood(make_server, loop)     # (flood checks the replies)
    assert calls.log[-1][0] - calls.log[0][0] > 2 * PERIOD, "the flood spans too few wake-ups"


@pytest.mark.perf
def test_no_work_starts_in_the_guard_before_the_loop_wakes(make_server, loop):
    start, calls = _guarded_flood(make_server, loop)
    assert calls.log[-1][0] - calls.log[0][0] > 2 * PERIOD, "the flood spans too few wake-ups"
    # from the guard's start (plus the time to parse a line after the check) to the wake-up,
    # and on for WAKE_CLEAR after it (less the sleep's own slack), nothing may start; but for
    # one or two calls whose thread a busy machine preempted between its check and the call
    # (spread evenly, a tenth of the calls would start there)
    since_wake = [(begin - start) % PERIOD for begin, _, _ in calls.log]
    inside = [t for t in since_wake
              if t > PERIOD - WAKE_GUARD + 0.0001 or t < WAKE_CLEAR - 0.00005]
    assert len(inside) <= 2, (f"{len(inside)} of {len(calls.log)} calls started within "
                        f"{WAKE_GUARD * 1e3:g} ms before or {WAKE_CLEAR * 1e3:g} ms after a "
                        f"wake-up (at {sorted(inside)[:5]} s into the period)")


def test_a_cpu_too_slow_for_the_budget_is_still_served(make_server, monkeypatch):
    # on a 1-GIPS Atom a round's own select() and bookkeeping took the whole budget; rounds
    # that then started nothing never answered a subscription and spun at half the CPU
    monkeypatch.setattr(rounds_module, "ROUND_BUDGET", 0.0)
    client = connect(make_server().config.path, timeout=5.0)   # the hello came
    try:
        assert client.request("status")["result"]
        subscribed = client.request("telemetry.subscribe", {"fields": ["mode"], "rate": 20})
        assert subscribed["result"]["rate"] == 20.0
        assert len(notifications(client, 5)) == 5
    finally:
        client.close()


def test_a_flood_on_a_cpu_too_slow_for_the_budget_is_served_a_line_a_round(make_server, loop,
                                                                          monkeypatch):
    monkeypatch.setattr(rounds_module, "ROUND_BUDGET", 0.0)
    calls = flood(make_server, loop)   # every reply, in order, to each of the four clients
    starts = [begin for begin, _, _ in calls.log]
    gaps = [b - a for a, b in zip(starts, starts[1:])]
    assert min(gaps) >= rounds_module.REST * 0.9, "two lines in one round"
