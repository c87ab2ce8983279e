"""The rate limit: a token bucket per client; a client over it is told, paused, and served again
once tokens are due, while the others are answered."""

from __future__ import annotations

import time

import pytest

from control_helpers import STATUS, connect
from darwind.control import jsonrpc
from darwind.control.ratelimit import TokenBucket, rate_limited


def test_a_flood_hits_the_rate_limit_and_another_client_is_still_answered_promptly(make_server):
    server = make_server(rate=20.0, burst=32)
    flood = connect(server.config.path)
    sent = time.monotonic()
    flood.send(b"".join(jsonrpc.encode(jsonrpc.request("status", id=i)) for i in range(1, 301)))
    other = connect(server.config.path)
    assert other.request("status")["result"] == STATUS
    replies = [flood.receive()]
    while "error" not in replies[-1]:
        replies.append(flood.receive())
    # the burst, and what the rate adds while the server works through the flood in its rounds
    allowed = 32 + int(20.0 * (time.monotonic() - sent))
    served = replies[:-1]
    assert 32 <= len(served) <= allowed, (len(served), allowed)
    assert [r["id"] for r in served] == list(range(1, len(served) + 1))
    assert all("result" in r for r in served)
    error = replies[-1]["error"]
    assert replies[-1]["id"] == len(served) + 1 and error["code"] == jsonrpc.RATE_LIMITED
    assert "rate limit: at most 20 requests/s" in error["message"]
    assert "not executed" in error["message"]
    flood.close()
    other.close()


@pytest.mark.perf
def test_another_client_is_answered_within_200_ms_of_a_flood(make_server):
    server = make_server(rate=20.0, burst=32)
    flood = connect(server.config.path)
    flood.send(b"".join(jsonrpc.encode(jsonrpc.request("status", id=i)) for i in range(1, 301)))
    other = connect(server.config.path)
    started = time.monotonic()
    assert other.request("status")["result"] == STATUS
    assert time.monotonic() - started < 0.2
    flood.close()
    other.close()


def test_the_rate_limit_refills(make_server):
    # a token every 0.5 s: far longer than the server's rounds take to reach the 33rd request,
    # even on a busy machine
    server = make_server(rate=2.0, burst=32)
    c = connect(server.config.path)
    c.send(b"".join(jsonrpc.encode(jsonrpc.request("status", id=i)) for i in range(33)))
    replies = [c.receive() for _ in range(33)]
    assert replies[-1]["error"]["code"] == jsonrpc.RATE_LIMITED
    time.sleep(0.75)  # one token's worth and a half: the refill is by time, so is this wait
    assert c.request("status")["result"] == STATUS
    c.close()


def test_a_bucket_refills_at_its_rate_up_to_its_burst():
    bucket = TokenBucket.full(rate=10.0, burst=3, now=0.0)
    assert bucket.take(3, 0.0) and not bucket.take(1, 0.0)
    assert bucket.next_token(0.0) == pytest.approx(0.1)
    assert not bucket.take(1, 0.05) and bucket.take(1, 0.1)
    assert bucket.take(3, 10.0) and not bucket.take(1, 10.0)  # long idle saves only the burst


def test_a_batch_takes_a_token_per_entry_or_none():
    bucket = TokenBucket.full(rate=1.0, burst=5, now=0.0)
    assert not bucket.take(6, 0.0)
    assert bucket.take(5, 0.0)   # the refused batch took nothing


def test_the_rate_limited_error_says_the_limit_and_that_nothing_ran():
    error = rate_limited(20.0, 32)
    assert error.code == jsonrpc.RATE_LIMITED
    assert error.message == ("rate limit: at most 20 requests/s per client (bursts of 32); this "
                             "request was not executed, slow down")
