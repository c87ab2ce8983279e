"""The Bus over the capture wrapper and the replay port: both are just more pyserial-like ports."""

from bus_fakeport import ENTRIES, ROOMY, expected_data, robot

from darwind.bus import NO_ANSWER, Bus, BulkRead
from darwind.bus.capture import CaptureWriter, CapturingPort, Direction, read_capture
from darwind.bus.replay import ReplayPort
from protocol.instructions import SyncWriteEncoder


def one_session(bus: Bus) -> list:
    request = BulkRead(ENTRIES)
    encoder = SyncWriteEncoder(30, range(1, 21))
    out = []
    for cycle in range(3):
        bus.send(encoder.encode([2048 + cycle] * 20))
        result = bus.bulk_read(request)
        out.append((list(result.data), list(result.errors)))
    out.append(bus.read(200, 24, 1).data)
    return out


def test_record_through_capturing_port_then_replay_gives_the_same_results(tmp_path):
    fake, port = robot()
    fake.devices[7].silent = True
    path = tmp_path / "cycle.dxlcap"
    with CaptureWriter(path, meta={"baud": "1000000"}) as writer:
        live = one_session(Bus(CapturingPort(port, writer), latency=ROOMY))
    assert live[0][0][6] is NO_ANSWER
    assert live[0][0][0] == expected_data(fake, 1, 36, 2)
    records = list(read_capture(path))
    assert records[0].direction is Direction.TX and records[0].data[4] == 0x83
    assert {r.direction for r in records} == {Direction.TX, Direction.RX}

    replay = ReplayPort(path, strict=True)
    replayed = one_session(Bus(replay, latency=ROOMY))
    replay.close()                      # strict: raises if a request differed or was left out
    assert replayed == live
