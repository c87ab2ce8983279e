"""Port failures inside a transaction: classified, counted, and the next call works."""

import errno
import threading

import pytest
import serial
from bus_fakeport import ENTRIES, ROOMY, robot

from darwind.bus import NO_ANSWER, Bus, BulkRead, BusError, PortGone


def raising_inside_except(cause: OSError, outer: str) -> serial.SerialException:
    """pyserial's way: a SerialException raised while handling the OSError."""
    try:
        raise cause
    except OSError:
        try:
            raise serial.SerialException(outer)
        except serial.SerialException as exc:
            return exc


def next_call_works(bus: Bus, request: BulkRead) -> None:
    """A bulk read completes, in another thread so a lock left held fails instead of hanging."""
    done = []
    worker = threading.Thread(target=lambda: done.append(bus.bulk_read(request).complete))
    worker.start()
    worker.join(timeout=5)
    assert done == [True]


@pytest.mark.parametrize("op", ["write", "read", "reset"])
@pytest.mark.parametrize("exc", [
    OSError(errno.EIO, "Input/output error"),
    OSError(errno.ENODEV, "No such device"),
    serial.SerialException("device reports readiness to read but returned no data "
                           "(device disconnected or multiple access on port?)"),
    raising_inside_except(OSError(errno.EIO, "Input/output error"),
                          "read failed: [Errno 5] Input/output error"),
    serial.PortNotOpenError(),
], ids=["EIO", "ENODEV", "no-data", "chained-EIO", "not-open"])
def test_a_vanished_port_is_port_gone_and_the_bus_recovers(op, exc):
    fake, port = robot()
    bus = Bus(port, latency=ROOMY)
    request = BulkRead(ENTRIES)
    bus.bulk_read(request)
    port.fail, port.fail_on = exc, op
    with pytest.raises(PortGone) as caught:
        bus.bulk_read(request)
    assert "BULK_READ" in str(caught.value) and caught.value.__cause__ is exc
    assert request.result.data == [NO_ANSWER] * len(ENTRIES)   # no stale data looks fresh
    assert bus.totals.port_errors == 1
    next_call_works(bus, request)


def test_other_port_errors_are_bus_errors_not_port_gone():
    fake, port = robot()
    bus = Bus(port, latency=ROOMY)
    port.fail = serial.SerialTimeoutException("Write timeout")
    with pytest.raises(BusError) as caught:
        bus.read(3, 36, 2)
    assert not isinstance(caught.value, PortGone)
    text = str(caught.value)
    assert "READ 2 B at 36 to device 3" in text and "Write timeout" in text
    assert bus.read(3, 36, 2).id == 3


def test_send_failures_are_classified_too():
    fake, port = robot()
    bus = Bus(port, latency=ROOMY)
    port.fail = OSError(errno.EIO, "Input/output error")
    with pytest.raises(PortGone, match="send to broadcast"):
        bus.sync_write(30, [(1, b"\x00\x08")])
    bus.sync_write(30, [(1, b"\x00\x08")])
    assert fake.devices[1].memory[30:32] == b"\x00\x08"


def test_a_short_write_is_an_error():
    fake, port = robot()
    port.write = lambda data: len(data) - 1
    with pytest.raises(BusError, match="took 7 of 8 bytes"):
        Bus(port, latency=ROOMY).read(1, 36, 2)


def test_an_unexpected_exception_releases_the_lock():
    fake, port = robot()
    bus = Bus(port, latency=ROOMY)
    port.fail = KeyboardInterrupt()
    with pytest.raises(KeyboardInterrupt):
        bus.bulk_read(BulkRead(ENTRIES))
    next_call_works(bus, BulkRead(ENTRIES))
