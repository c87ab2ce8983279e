"""Bus ping/read/write/sync_write/send: replies, status return levels, errors that say why."""

import time

import pytest
from bus_fakeport import ROOMY, FakeBus, FakeDevice, FakePort, expected_data, robot

from darwind.bus import Bus, BusError, DeviceCorrupt, DeviceRefused, DeviceTimeout, Reply
from protocol import PacketError, StatusError, encode_packet
from protocol.instructions import SyncWriteEncoder


def test_ping_read_and_write():
    fake, port = robot()
    bus = Bus(port, latency=ROOMY)
    assert bus.ping(3) == Reply(3, StatusError(0), b"")
    reply = bus.read(200, 30, 21)
    assert reply.id == 200 and reply.data == expected_data(fake, 200, 30, 21)
    assert bus.write(5, 30, b"\x00\x08") == Reply(5, StatusError(0), b"")
    assert fake.devices[5].memory[30:32] == b"\x00\x08"
    assert bus.read(5, 30, 2).data == b"\x00\x08"
    assert bus.stats[5].answers == 2 and bus.totals.transactions == 4


def test_error_bits_come_back_with_the_data_and_are_counted():
    fake, port = robot()
    fake.devices[7].error = StatusError.OVERLOAD
    bus = Bus(port, latency=ROOMY)
    reply = bus.read(7, 36, 2)
    assert reply.error == StatusError.OVERLOAD and reply.data == expected_data(fake, 7, 36, 2)
    assert bus.stats[7].error_bits["OVERLOAD"] == 1


def test_timeout_names_the_device_what_was_asked_the_wait_and_what_to_check():
    fake, port = robot()
    fake.devices[9].silent = True
    bus = Bus(port, latency=ROOMY)
    t0 = time.monotonic()
    with pytest.raises(DeviceTimeout) as caught:
        bus.read(9, 36, 2)
    elapsed = time.monotonic() - t0
    err = caught.value
    timeout = bus.timeout_for(8, 8)
    assert err.device_id == 9 and err.expected == 8 and err.got == 0
    assert timeout - 0.001 <= err.waited <= elapsed   # and no longer: the perf test
    text = str(err)
    for words in ("device 9", "READ 2 B at 36", "ms", "powered", "ID really is 9",
                  "1000000 baud"):
        assert words in text
    assert bus.stats[9].timeouts == 1


def test_corrupt_reply_raises_device_corrupt_with_the_bytes():
    fake, port = robot()
    fake.devices[4].corrupt = True
    bus = Bus(port, latency=ROOMY)
    with pytest.raises(DeviceCorrupt) as caught:
        bus.ping(4)
    assert caught.value.device_id == 4 and caught.value.reason == "checksum"
    assert caught.value.raw[:4] == b"\xff\xff\x04\x02"
    assert "device 4" in str(caught.value) and "cable" in str(caught.value)
    assert bus.stats[4].corrupt == 1


def test_a_reply_with_error_bits_and_no_data_is_a_refusal():
    def refuse(frame):
        return [(len(frame) * 1e-5, encode_packet(3, StatusError.RANGE))]

    bus = Bus(FakePort(refuse))
    with pytest.raises(DeviceRefused) as caught:
        bus.read(3, 70, 20)
    assert caught.value.error == StatusError.RANGE and "RANGE" in str(caught.value)
    assert bus.stats[3].error_bits["RANGE"] == 1


def test_noise_before_a_reply_is_skipped():
    fake, port = robot()
    original = port.respond
    port.respond = lambda frame: [(t, b"\x00\xff\x13" + raw) for t, raw in original(frame)]
    assert Bus(port, latency=ROOMY).read(2, 36, 2).data == expected_data(fake, 2, 36, 2)


def test_status_return_level_1_answers_reads_only():
    fake, port = robot()
    fake.devices[6].status_return_level = 1
    bus = Bus(port, latency=0.05)
    bus.set_status_return_level(6, 1)
    reads = len(port.reads)
    assert bus.write(6, 30, b"\x00\x04") is None
    assert len(port.reads) == reads              # did not wait for a reply that never comes
    assert fake.devices[6].memory[30:32] == b"\x00\x04"
    assert bus.read(6, 30, 2).data == b"\x00\x04"


def test_status_return_level_0_makes_read_an_error_but_ping_works():
    fake, port = robot()
    bus = Bus(port, status_return_level=0)
    assert bus.ping(2).id == 2
    with pytest.raises(BusError, match="status return level 0"):
        bus.read(2, 36, 2)


def test_writing_the_status_return_level_is_tracked():
    fake, port = robot()
    bus = Bus(port, latency=ROOMY)
    assert bus.write(8, 16, b"\x01") is None      # 2 -> 1: no reply is waited for
    fake.devices[8].status_return_level = 1
    assert bus.status_return_level(8) == 1 and bus.status_return_level(9) == 2
    assert bus.write(8, 30, b"\x00\x02") is None
    assert bus.write(254, 16, b"\x02") is None    # broadcast: everybody back to 2
    assert bus.status_return_level(8) == 2
    with pytest.raises(BusError, match="must be 0, 1 or 2"):
        bus.write(8, 16, b"\x05")


def test_broadcast_write_sync_write_and_send_get_no_reply():
    fake, port = robot()
    bus = Bus(port, latency=ROOMY)
    assert bus.write(254, 25, b"\x01") is None
    assert all(d.memory[25] == 1 for d in fake.devices.values())
    bus.sync_write(30, [(1, b"\x10\x00"), (2, b"\x20\x00")])
    encoder = SyncWriteEncoder(30, range(1, 21))
    bus.send(encoder.encode([100 + k for k in range(20)]))
    assert fake.devices[20].memory[30:32] == (119).to_bytes(2, "little")
    assert fake.devices[1].memory[30:32] == b"\x64\x00"
    assert bus.totals.frames_sent == 3 and port.writes[1][4] == 0x83


def test_a_read_after_a_sync_write_waits_for_the_sync_write_to_leave_the_wire():
    # At 57,600 baud a 148-byte SYNC_WRITE is 25.7 ms on the wire; the read queues behind it.
    fake = FakeBus([FakeDevice(1, silent=True)], bps=57_600)
    port = FakePort(fake.respond, baudrate=57_600)
    bus = Bus(port, latency=ROOMY)
    frame = SyncWriteEncoder(26, range(1, 21), words=3).encode([0] * 60)
    bus.send(frame)
    with pytest.raises(DeviceTimeout) as caught:
        bus.ping(1)
    backlog = len(frame) * 10 / 57_600
    assert caught.value.waited >= backlog + bus.timeout_for(6, 6) - 0.002   # (no more: perf)


def test_retries_repeat_a_failed_transaction():
    answers = iter([[], [(6e-5, encode_packet(3, 0))]])
    port = FakePort(lambda frame: next(answers), realtime=False)
    with pytest.raises(DeviceTimeout):
        Bus(port, latency=0.001).ping(3)
    answers = iter([[], [(6e-5, encode_packet(3, 0))]])
    port.respond = lambda frame: next(answers)
    bus = Bus(port, latency=0.001, retries=1)
    assert bus.ping(3).id == 3
    assert bus.stats[3].timeouts == 1 and bus.stats[3].answers == 1


def test_bad_arguments_are_refused_before_anything_is_sent():
    fake, port = robot()
    bus = Bus(port, latency=ROOMY)
    with pytest.raises(ValueError, match="must be >= 0"):
        Bus(port, latency=-1)
    with pytest.raises(ValueError, match="must be 0, 1 or 2"):
        bus.set_status_return_level(1, 3)
    with pytest.raises(PacketError, match="out of range"):
        bus.ping(254)
    assert port.writes == []
