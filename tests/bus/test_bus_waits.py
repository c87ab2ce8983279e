"""How long the bus waits, on the wall clock: each wait is its computed deadline and no longer.

The other bus tests check what a wait yields and that it lasts at least its deadline (a busy
machine only lengthens a wait); these hold it to the deadline plus NOISY_MACHINE of scheduling
slack, which only a quiet machine guarantees: perf tests (`pytest -m perf`).
"""

import os
import threading
import time

import pytest
from bus_fakeport import (ENTRIES, FSR_LEFT, NOISY_MACHINE, ROOMY, FakeBus, FakeDevice, FakePort,
                          PtyRobot, full_timeout, robot)

from darwind.bus import NO_ANSWER, Bus, BulkRead, DeviceTimeout, open_port
from darwind.bus.link import link_for
from darwind.testing import wait_for
from protocol.instructions import SyncWriteEncoder

pytestmark = pytest.mark.perf


def timed(call):
    """call(): (its result or the exception it raised, the seconds it took)."""
    t0 = time.monotonic()
    try:
        result = call()
    except Exception as exc:    # the waits that end in a timeout
        result = exc
    return result, time.monotonic() - t0


@pytest.mark.parametrize("after_silent", ["delay", "answer"])
def test_a_silent_device_in_the_middle_costs_the_deadline(after_silent):
    fake, port = robot(after_silent=after_silent)
    fake.devices[7].silent = True
    bus = Bus(port, latency=ROOMY)
    request = BulkRead(ENTRIES)
    result, elapsed = timed(lambda: bus.bulk_read(request))
    assert result.faults() == {7: NO_ANSWER}
    assert elapsed < full_timeout(bus, request) + NOISY_MACHINE


def test_a_demoted_silent_device_costs_one_wait_a_cycle():
    fake, port = robot(after_silent="stall")
    fake.devices[7].silent = True
    bus = Bus(port, latency=ROOMY)
    request = BulkRead(ENTRIES)
    bus.bulk_read(request)                   # 7 stalls the chain once, then goes last
    for _ in range(3):
        result, elapsed = timed(lambda: bus.bulk_read(request))
        assert result.faults() == {7: NO_ANSWER}
        assert elapsed < full_timeout(bus, request) + NOISY_MACHINE


def test_the_wait_for_a_silent_device_is_its_own_deadline():
    fake, port = robot()
    fake.devices[FSR_LEFT].silent = True
    bus = Bus(port, latency=0.002)
    for request in (BulkRead(ENTRIES), BulkRead(ENTRIES[:-1] + [(FSR_LEFT, 0, 200)])):
        _, elapsed = timed(lambda: bus.bulk_read(request))
        assert elapsed < full_timeout(bus, request) + NOISY_MACHINE


def test_complete_and_all_silent_bulk_reads_wait_no_longer_than_their_deadline():
    fake, port = robot()
    bus = Bus(port, latency=ROOMY)
    request = BulkRead(ENTRIES)
    assert bus.bulk_read(request).waited < full_timeout(bus, request) + NOISY_MACHINE
    for d in fake.devices.values():
        d.silent = True
    bus = Bus(port)
    assert bus.bulk_read(request).waited < full_timeout(bus, request) + NOISY_MACHINE


@pytest.mark.parametrize("baud, length", [(1_000_000, 2), (57_600, 100)])
def test_a_silent_read_waits_no_longer_than_its_computed_timeout(baud, length):
    fake = FakeBus([FakeDevice(5, silent=True)], bps=baud)
    bus = Bus(FakePort(fake.respond, baudrate=baud))
    error, elapsed = timed(lambda: bus.read(5, 0, length))
    assert isinstance(error, DeviceTimeout)
    assert elapsed < bus.timeout_for(8, length + 6) + NOISY_MACHINE


def test_a_read_behind_a_sync_write_waits_the_backlog_and_its_timeout_only():
    fake = FakeBus([FakeDevice(1, silent=True)], bps=57_600)
    bus = Bus(FakePort(fake.respond, baudrate=57_600), latency=ROOMY)
    frame = SyncWriteEncoder(26, range(1, 21), words=3).encode([0] * 60)
    bus.send(frame)
    error, elapsed = timed(lambda: bus.ping(1))
    assert isinstance(error, DeviceTimeout)
    assert elapsed < len(frame) * 10 / 57_600 + bus.timeout_for(6, 6) + NOISY_MACHINE


def test_the_fd_link_returns_as_soon_as_the_bytes_are_in(tmp_path):
    master, slave = os.openpty()
    port = open_port(os.ttyname(slave), sysfs_root=str(tmp_path))
    try:
        link = link_for(port)
        os.write(master, bytes(range(50)))
        wait_for(lambda: port.in_waiting >= 50, 30.0, "the bytes to arrive")
        got, elapsed = timed(lambda: link.read(50, 1.0))
        assert got == bytes(range(50)) and elapsed < NOISY_MACHINE
        os.write(master, b"abc")
        later = threading.Timer(0.05, os.write, (master, b"defgh"))
        later.start()
        got, elapsed = timed(lambda: link.read(8, 2.0))
        later.join()
        assert got == b"abcdefgh" and elapsed < 0.05 + NOISY_MACHINE
        os.write(master, b"xy")
        got, elapsed = timed(lambda: link.read(10, 0.03))
        assert got == b"xy" and elapsed < 0.03 + NOISY_MACHINE
    finally:
        port.close()
        for fd in (master, slave):
            os.close(fd)


def test_a_silent_servo_over_a_pty_costs_its_slot_not_the_stalled_devices_after_it(tmp_path):
    fake, _ = robot()
    server = PtyRobot(fake)
    port = open_port(server.path, sysfs_root=str(tmp_path))
    try:
        fake.devices[7].silent = True
        bus = Bus(port, latency=0.02)
        request = BulkRead(ENTRIES)
        result, elapsed = timed(lambda: bus.bulk_read(request))
        assert result[7] is NO_ANSWER
        slot = full_timeout(bus, request) - (request.reply_length - request.slot_ends[6]) * 10e-6
        assert elapsed < slot + NOISY_MACHINE
    finally:
        port.close()
        server.close()
