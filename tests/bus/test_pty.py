"""The Bus over a real serial.Serial on a pty: pyserial's own timeouts, and no busy waiting."""

import time

import pytest
from bus_fakeport import ENTRIES, ROOMY, PtyRobot, expected_data, robot

from darwind.bus import NO_ANSWER, Bus, BulkRead, DeviceTimeout, open_port


@pytest.fixture
def served(tmp_path):
    fake, _ = robot()
    server = PtyRobot(fake)
    port = open_port(server.path, sysfs_root=str(tmp_path))
    yield fake, port
    port.close()
    server.close()


def test_bulk_read_through_a_real_serial_port(served):
    fake, port = served
    bus = Bus(port, latency=ROOMY)   # what arrives, not how fast: the server is a thread here
    request = BulkRead(ENTRIES)
    for _ in range(5):
        result = bus.bulk_read(request)
        assert result.complete, result.faults()
    for device_id, address, length in ENTRIES:
        assert result[device_id] == expected_data(fake, device_id, address, length)


def test_a_silent_servo_waits_in_the_kernel_not_on_the_cpu(served):
    fake, port = served
    fake.devices[7].silent = True
    bus = Bus(port, latency=ROOMY)  # long enough that spinning would show
    request = BulkRead(ENTRIES)
    wall, cpu = time.monotonic(), time.thread_time()
    result = bus.bulk_read(request)
    wall, cpu = time.monotonic() - wall, time.thread_time() - cpu
    assert result[7] is NO_ANSWER and result.answered == 6     # 8.. stalled behind it
    deadline = bus.timeout_for(len(request.frame), request.reply_length, len(request.ids))
    # it waits until 7's slot has passed (not for the 16 stalled devices after it: the perf test)
    slot = deadline - (request.reply_length - request.slot_ends[6]) * 10e-6
    assert wall >= slot - 0.001
    assert cpu < 0.25 * wall, f"{cpu * 1e3:.1f} ms of CPU in {wall * 1e3:.1f} ms"
    assert bus.bulk_read(request).faults() == {7: NO_ANSWER}   # 7 now last in the chain


def test_unicast_timeout_and_recovery_through_a_real_serial_port(served):
    fake, port = served
    bus = Bus(port, latency=ROOMY)
    fake.devices[3].silent = True
    with pytest.raises(DeviceTimeout):
        bus.ping(3)
    fake.devices[3].silent = False
    assert bus.ping(3).id == 3
    assert bus.write(3, 30, b"\x00\x08") is not None
    assert bus.read(3, 30, 2).data == b"\x00\x08"
