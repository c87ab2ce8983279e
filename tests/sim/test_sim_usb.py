"""The FTDI chip between the CM-730 and the host: replies reach the host in 62-byte USB packets
or when the latency timer expires (1 ms with darwind's udev rule, 16 ms by the kernel's
default), and the daemon's deadline must leave room for it."""

import itertools

import pytest

from darwind.bus import Bus, DeviceTimeout, open_port
from darwind.sim.robot import Reply
from darwind.sim.usb import PACKET_DATA_BYTES, LatencyTimer

BYTE = 10e-6
_names = itertools.count()


def packet(at: float, n: int, device: int = 1) -> Reply:
    return Reply(at, bytes(range(n)), device)


def test_a_timer_of_zero_hands_every_reply_over_as_it_leaves_the_bus():
    replies = [packet(0.0105, 8), packet(0.0108, 16, 2)]
    assert LatencyTimer(0.0).deliver(replies, BYTE) == replies


def test_a_short_reply_waits_for_the_next_timer_expiry():
    usb = LatencyTimer(0.001, start=0.0)
    (chunk,) = usb.deliver([packet(0.0104, 8)], BYTE)
    assert chunk.at == pytest.approx(0.011) and chunk.data == bytes(range(8))


def test_a_long_reply_goes_in_full_packets_at_once_and_its_tail_at_the_expiry():
    usb = LatencyTimer(0.016, start=0.0)
    reply = packet(0.0100 + 99 * BYTE, 100)       # 100 bytes from 10.0 ms on
    chunks = usb.deliver([reply], BYTE)
    assert [len(c.data) for c in chunks] == [PACKET_DATA_BYTES, 100 - PACKET_DATA_BYTES]
    assert chunks[0].at == pytest.approx(0.0100 + 61 * BYTE)      # its 62nd byte came in
    assert chunks[1].at == pytest.approx(chunks[0].at + 0.016)     # the timer restarted then
    assert b"".join(c.data for c in chunks) == reply.data


def test_the_timer_runs_on_between_calls_and_several_replies_share_a_packet():
    usb = LatencyTimer(0.001, start=0.0)
    first = usb.deliver([packet(0.0002, 6)], BYTE)
    assert [c.at for c in first] == [pytest.approx(0.001)]
    chunks = usb.deliver([packet(0.0013, 6, 7), packet(0.0015, 8, 8)], BYTE)
    assert len(chunks) == 1 and chunks[0].at == pytest.approx(0.002)
    assert len(chunks[0].data) == 14


def test_a_timer_expiring_inside_a_reply_splits_it():
    usb = LatencyTimer(0.001, start=0.0)
    reply = packet(0.00095 + 9 * BYTE, 10)        # bytes at 0.95 .. 1.04 ms
    chunks = usb.deliver([reply], BYTE)
    assert [len(c.data) for c in chunks] == [6, 4]
    assert [c.at for c in chunks] == [pytest.approx(0.001), pytest.approx(0.002)]


# The miss is a wall-clock race the bus loses only when it is woken on time: a loaded machine
# that wakes it 13 ms late hands it the reply, as a late wake-up on the robot would (perf).
@pytest.mark.parametrize("timer_ms, margin_ms, answers", [
    pytest.param(16, 3.0, False, marks=pytest.mark.perf), (16, 30.0, True), (1, 3.0, True)])
def test_a_reply_deadline_without_room_for_the_latency_timer_misses_the_reply(timer_ms, margin_ms,
                                                                              answers):
    port = open_port(f"dxlsim://usb-{next(_names)}?power=on&boot_ms=0&usb_latency_ms={timer_ms}")
    try:
        bus = Bus(port, latency=margin_ms * 1e-3)
        if answers:
            assert bus.ping(200).id == 200
        else:
            with pytest.raises(DeviceTimeout):
                bus.ping(200)
    finally:
        port.close()
