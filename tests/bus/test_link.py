"""The bus's links: a posix serial.Serial through its file descriptor, anything else as a port."""

import os
import threading
import time

import pytest
import serial
from bus_fakeport import FakePort, PtyRobot, robot

from darwind.bus import Bus, BulkRead, PortGone, open_port
from darwind.bus.capture import CaptureWriter, CapturingPort
from darwind.bus.link import FdLink, PortLink, link_for
from darwind.testing import wait_for


@pytest.fixture
def pty_pair(tmp_path):
    """A serial.Serial opened on a pty's slave, and the master's file descriptor."""
    master, slave = os.openpty()
    port = open_port(os.ttyname(slave), sysfs_root=str(tmp_path))
    yield port, master
    port.close()
    for fd in (master, slave):
        try:
            os.close(fd)
        except OSError:
            pass


def test_a_serial_port_gets_the_fd_link_and_anything_else_the_port_link(pty_pair, tmp_path):
    port, _ = pty_pair
    assert type(link_for(port)) is FdLink
    fake = link_for(FakePort(lambda f: []))
    assert type(fake) is PortLink and not fake.settles           # no file descriptor
    with CaptureWriter(tmp_path / "c.dxlcap") as writer:
        captured = link_for(CapturingPort(port, writer))
    assert type(captured) is PortLink and captured.settles       # the capture sees every byte


def test_assigning_a_new_port_to_the_bus_picks_its_link(pty_pair):
    port, _ = pty_pair
    bus = Bus(FakePort(lambda f: []))
    assert type(bus._link) is PortLink
    bus.port = port
    assert bus.port is port and type(bus._link) is FdLink


def test_a_read_whose_bytes_are_in_returns_them_at_once(pty_pair):
    port, master = pty_pair
    link = link_for(port)
    os.write(master, bytes(range(50)))
    wait_for(lambda: port.in_waiting >= 50, 30.0, "the bytes to arrive")
    t0 = time.monotonic()
    assert link.read(50, 5.0) == bytes(range(50))
    assert time.monotonic() - t0 < 2.5   # long before its timeout (how soon: the perf test)


def test_a_short_read_waits_in_the_kernel_for_the_rest(pty_pair):
    port, master = pty_pair
    link = link_for(port)
    os.write(master, b"abc")
    later = threading.Timer(0.05, os.write, (master, b"defgh"))
    wall, cpu = time.monotonic(), time.thread_time()   # before the timer starts counting
    later.start()
    got = link.read(8, 5.0)
    wall, cpu = time.monotonic() - wall, time.thread_time() - cpu
    later.join()
    assert got == b"abcdefgh"
    # for the rest, and only until it came: long before the timeout (how soon: the perf test)
    assert 0.045 <= wall < 2.5
    assert cpu < 0.25 * wall, f"{cpu * 1e3:.1f} ms of CPU in {wall * 1e3:.1f} ms"


def test_a_read_returns_short_at_its_timeout(pty_pair):
    port, master = pty_pair
    link = link_for(port)
    os.write(master, b"xy")
    t0 = time.monotonic()
    assert link.read(10, 0.03) == b"xy"
    assert time.monotonic() - t0 >= 0.03      # (and no longer: the perf test)
    assert link.read(10, 0.0) == b""


def test_a_frame_bigger_than_the_kernel_buffer_is_written_whole(pty_pair):
    port, master = pty_pair
    frame = bytes(k & 0xFF for k in range(256 * 1024))
    got = bytearray()

    def drain():
        while len(got) < len(frame):
            got.extend(os.read(master, 65536))

    reader = threading.Thread(target=drain)
    reader.start()
    assert link_for(port).write(frame) == len(frame)
    reader.join(timeout=10)
    assert bytes(got) == frame


def test_discard_input_drops_what_was_received(pty_pair):
    port, master = pty_pair
    link = link_for(port)
    os.write(master, b"stale")
    wait_for(lambda: port.in_waiting >= 5, 30.0, "the bytes to arrive")
    link.discard_input()
    assert link.read(5, 0.0) == b""


def test_a_closed_port_is_a_port_gone(pty_pair):
    port, _ = pty_pair
    bus = Bus(port)
    port.close()
    with pytest.raises(PortGone):
        bus.ping(1)
    with pytest.raises(serial.PortNotOpenError):
        link_for(port).read(1, 0.0)


def test_a_vanished_pty_is_a_port_gone(pty_pair):
    port, master = pty_pair
    bus = Bus(port)
    os.close(master)                       # the other end hangs up, as on a USB unplug
    with pytest.raises(PortGone):
        bus.bulk_read(BulkRead([(1, 36, 2)]))


def test_a_bulk_read_through_the_fd_link_is_one_read_when_the_replies_are_in(tmp_path,
                                                                             monkeypatch):
    fake, _ = robot()
    server = PtyRobot(fake)
    port = open_port(server.path, sysfs_root=str(tmp_path))
    try:
        bus = Bus(port, latency=1.0)   # what arrives, not how fast: the server is a thread
        assert type(bus._link) is FdLink
        reads = []
        real_read = os.read
        def counting_read(fd, n):
            if fd == port.fd:
                reads.append(n)
            return real_read(fd, n)

        monkeypatch.setattr(os, "read", counting_read)
        request = BulkRead([(i, 36, 2) for i in range(1, 21)])
        assert bus.bulk_read(request).complete
        assert reads == [request.reply_length]
    finally:
        monkeypatch.undo()
        port.close()
        server.close()
