"""Deadlines come from the bytes on the wire, the baud rate and the margins, never a constant."""

import time

import pytest
from bus_fakeport import FakeBus, FakeDevice, FakePort

from darwind.bus import BITS_PER_BYTE, DEFAULT_LATENCY, Bus, BulkRead, DeviceTimeout


@pytest.mark.parametrize("baud", [1_000_000, 115_200, 57_600])
def test_timeout_formula(baud):
    bus = Bus(FakePort(lambda f: [], baudrate=baud), latency=0.004, return_delay=0.0005)
    assert bus.byte_time() == BITS_PER_BYTE / baud
    assert bus.timeout_for(8, 8) == pytest.approx(16 * 10 / baud + 0.0005 + 0.004)
    assert bus.timeout_for(76, 219, 23) == pytest.approx(295 * 10 / baud + 23 * 0.0005 + 0.004)


def test_timeout_scales_with_bytes_and_inversely_with_baud():
    fast = Bus(FakePort(lambda f: [], baudrate=1_000_000), latency=0.0)
    slow = Bus(FakePort(lambda f: [], baudrate=500_000), latency=0.0)
    assert fast.timeout_for(100, 100) == pytest.approx(2 * fast.timeout_for(50, 50))
    assert slow.timeout_for(100, 100) == pytest.approx(2 * fast.timeout_for(100, 100))
    assert Bus(FakePort(lambda f: [])).timeout_for(0, 0) == DEFAULT_LATENCY


@pytest.mark.parametrize("baud, length", [(1_000_000, 2), (1_000_000, 200), (57_600, 2),
                                          (57_600, 100)])
def test_a_silent_read_waits_exactly_its_computed_timeout(baud, length):
    fake = FakeBus([FakeDevice(5, silent=True)], bps=baud)
    port = FakePort(fake.respond, baudrate=baud)
    bus = Bus(port)
    expected = bus.timeout_for(8, length + 6)
    t0 = time.monotonic()
    with pytest.raises(DeviceTimeout) as caught:
        bus.read(5, 0, length)
    elapsed = time.monotonic() - t0
    assert expected - 0.001 <= caught.value.waited <= elapsed   # and no longer: the perf test
    assert f"{caught.value.waited * 1e3:.2f} ms" in str(caught.value)
    assert 0 < port.timeout <= expected          # set to the time left, not a fixed constant
    assert len(port.reads) == 1                  # one blocking read to the deadline


def test_return_delay_is_allowed_per_reply():
    bus = Bus(FakePort(lambda f: []), latency=0.0, return_delay=0.0005)
    request = BulkRead([(i, 36, 2) for i in range(1, 21)])
    assert bus.timeout_for(len(request.frame), request.reply_length, 20) == pytest.approx(
        (len(request.frame) + request.reply_length) * 1e-5 + 20 * 0.0005)
