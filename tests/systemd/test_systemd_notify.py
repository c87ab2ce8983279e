"""The sd_notify client against real datagram sockets: a path and an abstract address."""

from __future__ import annotations

import os
import socket
import time
import uuid
from typing import Iterator

import pytest

from darwind.systemd_notify import Notifier, notify_address, watchdog_timeout


@pytest.fixture
def receiver(tmp_path) -> Iterator[tuple[socket.socket, str]]:
    """A service manager's end: a datagram socket bound to a path."""
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    path = str(tmp_path / "notify")
    sock.bind(path)
    sock.settimeout(2.0)
    yield sock, path
    sock.close()


def test_the_life_cycle_messages_reach_a_path_socket(receiver):
    sock, path = receiver
    notifier = Notifier({"NOTIFY_SOCKET": path})
    assert notifier.enabled
    assert notifier.ready("standing in the offset posture")
    assert sock.recv(4096) == b"READY=1\nSTATUS=standing in the offset posture"
    assert notifier.status("fault: servo 7 overload\nwalk stopped")
    assert sock.recv(4096) == b"STATUS=fault: servo 7 overload walk stopped"  # one line
    assert notifier.watchdog()
    assert sock.recv(4096) == b"WATCHDOG=1"
    assert notifier.stopping()
    assert sock.recv(4096) == b"STOPPING=1"
    assert (notifier.sent, notifier.failures) == (4, 0)
    notifier.close()
    assert not notifier.ready() and notifier.sent == 4


def test_an_abstract_address_is_reached_through_its_nul_byte():
    name = f"darwind-test-{uuid.uuid4().hex}"
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(b"\0" + name.encode())
    sock.settimeout(2.0)
    try:
        notifier = Notifier({"NOTIFY_SOCKET": "@" + name})
        assert notifier.ready()
        assert sock.recv(4096) == b"READY=1"
        assert notifier.failures == 0
    finally:
        sock.close()


def test_without_notify_socket_everything_is_a_no_op():
    notifier = Notifier({})
    assert not notifier.enabled
    assert not notifier.ready() and not notifier.watchdog() and not notifier.keepalive(0.0)
    assert (notifier.sent, notifier.failures, notifier.ping_interval) == (0, 0, None)


def test_a_missing_socket_is_counted_not_raised(tmp_path):
    notifier = Notifier({"NOTIFY_SOCKET": str(tmp_path / "gone")})
    assert not notifier.ready()
    assert not notifier.watchdog()
    assert (notifier.sent, notifier.failures) == (0, 2)


def test_a_manager_that_does_not_read_never_blocks_the_sender(receiver):
    _, path = receiver  # bound, never read: its queue fills
    notifier = Notifier({"NOTIFY_SOCKET": path})
    started = time.monotonic()
    for _ in range(3000):
        notifier.watchdog()
    assert time.monotonic() - started < 1.0
    assert notifier.failures > 0 and notifier.sent + notifier.failures == 3000


def test_an_unusable_address_disables_notification_with_a_warning(caplog):
    notifier = Notifier({"NOTIFY_SOCKET": "vsock:2:1234"})
    assert not notifier.enabled and not notifier.ready()
    assert "not a path or an abstract address" in caplog.text


def test_addresses():
    assert notify_address("/run/systemd/notify") == "/run/systemd/notify"
    assert notify_address("@/org/freedesktop/systemd1/notify/123") == \
        b"\0/org/freedesktop/systemd1/notify/123"
    assert notify_address("") is None and notify_address(None) is None
    assert notify_address("relative/path") is None


@pytest.mark.parametrize("environ,expected", [
    ({"WATCHDOG_USEC": "2000000"}, 2.0),
    ({"WATCHDOG_USEC": "2000000", "WATCHDOG_PID": "1234"}, 2.0),   # 1234 is "us" below
    ({"WATCHDOG_USEC": "2000000", "WATCHDOG_PID": "999"}, None),   # meant for another process
    ({"WATCHDOG_USEC": "0"}, None),
    ({"WATCHDOG_USEC": "soon"}, None),
    ({}, None),
])
def test_the_watchdog_timeout_is_ours_only_if_watchdog_pid_says_so(environ, expected):
    assert watchdog_timeout(environ, 1234) == expected


def test_keepalive_pings_at_half_the_watchdog_timeout(receiver):
    sock, path = receiver
    notifier = Notifier({"NOTIFY_SOCKET": path, "WATCHDOG_USEC": "2000000",
                         "WATCHDOG_PID": str(os.getpid())})
    assert (notifier.watchdog_timeout, notifier.ping_interval) == (2.0, 1.0)
    # one call per 8 ms cycle over 3 s of loop time
    pinged = [t / 125 for t in range(375) if notifier.keepalive(t / 125)]
    assert pinged == [0.0, 1.0, 2.0]
    sock.settimeout(0.2)
    assert [sock.recv(64) for _ in pinged] == [b"WATCHDOG=1"] * 3


def test_keepalive_is_silent_without_a_watchdog(receiver):
    _, path = receiver
    notifier = Notifier({"NOTIFY_SOCKET": path})
    assert not any(notifier.keepalive(t / 125) for t in range(250))
    assert notifier.sent == 0
