"""Telemetry subscriptions: fields at each subscriber's rate, unsubscribing, limits, a failing
source."""

from __future__ import annotations

import time

import pytest

from control_helpers import STATUS, TABLES, connect, drain, notifications
from darwind.control.ctl import ClientError
from darwind.testing import REPLY_TIMEOUT


def test_each_subscriber_gets_its_fields_at_its_rate(server):
    slow, fast = connect(server.config.path), connect(server.config.path)
    a = slow.request("telemetry.subscribe",
                     {"fields": ["mode", "lateness_us"], "rate": 5})["result"]
    b = fast.request("telemetry.subscribe", {"rate": 25})["result"]
    assert a == {"subscription": 1, "fields": ["mode", "lateness_us"], "rate": 5.0}
    assert b["subscription"] == 2 and b["fields"] == list(TABLES.telemetry_fields)
    fast_got = notifications(fast, 25)                  # a second's worth at 25 Hz
    slow_got = drain(slow, 0.05)                        # what came meanwhile
    # the first at once, then at a fifth of the rate (how fast in wall time: the perf test)
    assert 1 <= len(slow_got) <= len(fast_got) / 5 + 2, (len(slow_got), len(fast_got))
    assert all(n["params"]["subscription"] == 1 and
               n["params"]["record"] == {"mode": "walk", "lateness_us": 120.0} for n in slow_got)
    records = [n["params"]["record"] for n in fast_got]
    assert set(records[0]) == set(TABLES.telemetry_fields)
    cycles = [r["cycle"] for r in records]
    assert cycles == sorted(cycles) and len(set(cycles)) == len(cycles)  # fresh each time
    slow.close()
    fast.close()


@pytest.mark.perf
def test_each_subscriber_gets_its_rate_in_wall_time(server):
    slow, fast = connect(server.config.path), connect(server.config.path)
    slow.request("telemetry.subscribe", {"rate": 5})
    fast.request("telemetry.subscribe", {"rate": 25})
    time.sleep(1.0)  # what a second brings
    slow_got, fast_got = drain(slow, 0.02), drain(fast, 0.02)
    assert 5 <= len(slow_got) <= 7  # the first at once, then every 0.2 s
    assert 23 <= len(fast_got) <= 29
    slow.close()
    fast.close()


def test_unsubscribe_stops_the_notifications(client):
    client.request("telemetry.subscribe", {"rate": 50})
    assert client.request("telemetry.unsubscribe", {"subscription": 1})["result"] == \
        {"unsubscribed": [1]}
    client.set_timeout(0.3)  # nothing after the reply (what came before it was sent before)
    with pytest.raises(ClientError, match="no answer"):
        client.receive()
    client.set_timeout(REPLY_TIMEOUT)
    error = client.request("telemetry.unsubscribe", {"subscription": 9})["error"]
    assert error["code"] == -32602 and "no subscription 9 on this connection" in error["message"]


def test_unsubscribe_without_an_id_ends_all_of_the_connections(client):
    client.request("telemetry.subscribe", {"rate": 1})
    client.request("telemetry.subscribe", {"rate": 1})
    assert client.request("telemetry.unsubscribe")["result"] == {"unsubscribed": [1, 2]}


def test_subscribing_to_an_unknown_field_lists_the_known_ones(client):
    error = client.request("telemetry.subscribe", {"fields": ["mode", "speed"]})["error"]
    assert error["code"] == -32602
    assert "unknown item 'speed'" in error["message"]
    assert "one or more of mode, phase, compass" in error["message"]


def test_a_subscription_rate_out_of_range_is_refused(client):
    error = client.request("telemetry.subscribe", {"rate": 500})["error"]
    assert "rate = 500 is out of range" in error["message"]
    assert "from 0.1 to 50 Hz" in error["message"]


def test_subscriptions_per_client_are_capped(make_server):
    server = make_server(max_subscriptions=2)
    c = connect(server.config.path)
    for _ in range(2):
        assert "result" in c.request("telemetry.subscribe", {"rate": 0.1})
    assert "at most 2 subscriptions" in c.request("telemetry.subscribe")["error"]["message"]
    c.close()


def test_without_a_telemetry_source_subscribing_says_so(make_server):
    c = connect(make_server(telemetry=None).config.path)
    assert "no telemetry source" in c.request("telemetry.subscribe")["error"]["message"]
    c.close()


def test_a_failing_telemetry_source_is_logged_once_and_serving_goes_on(make_server, caplog):
    def broken() -> dict:
        raise OSError("ring buffer unmapped")
    c = connect(make_server(telemetry=broken).config.path)
    c.request("telemetry.subscribe", {"rate": 50})
    assert drain(c, 0.2) == []
    assert caplog.text.count("the telemetry source failed: OSError: ring buffer unmapped") == 1
    assert c.request("status")["result"] == STATUS
    c.close()
