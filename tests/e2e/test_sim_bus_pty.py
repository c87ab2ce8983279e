"""`darwind sim-bus` as a user runs it: a separate process serving a pty, opened by path."""

from __future__ import annotations

import os
import signal
import time

import pytest
import serial

from protocol import Packet, PacketParser
from protocol import instructions as ins
from protocol.errors import StatusError
from protocol.packet import BROADCAST_ID
from protocol.tables import cm730, fsr
from protocol.tables.mx28 import MX28
from darwind.testing import sim_bus, wait_for

pytestmark = pytest.mark.e2e

FAULTS = ["--drop", "3:1/2", "--errors", "7:OVERLOAD", "--vanish", "9", "--corrupt", "5:1/1",
          "--delay", "4:3000"]
POSITION = MX28["present_position"].address


# How long a read waits for a reply that should come (it returns as soon as it is in: only a
# broken run waits this long), and for one that should not (a reply later than that would be
# taken for none, which can hide a fault but never fail a good run).
REPLY_S = 5.0
SILENCE_S = 0.1


def _tx(port: serial.Serial, packet: bytes, expect: int, wait: float = REPLY_S) -> list:
    """Write a request, read `expect` reply bytes (or what comes by `wait`), parse them."""
    port.reset_input_buffer()
    port.write(packet)
    port.timeout = wait
    data = port.read(expect)
    parser = PacketParser()
    return parser.feed(data) + parser.flush()


def _power_on(port: serial.Serial) -> None:
    """What the framework's Connect does: DXL power on, wait for the servos, return delay 0."""
    assert _tx(port, ins.write(cm730.ID, cm730.CM730["dxl_power"].address, b"\x01"), 6) == \
        [Packet(cm730.ID, 0, b"")]
    wait_for(lambda: _tx(port, ins.ping(1), 6, wait=SILENCE_S) or None, 30.0, "the servos to boot")
    port.write(ins.write(BROADCAST_ID, MX28["return_delay_time"].address, b"\x00"))


def test_raw_transactions_and_injected_faults_over_the_pty() -> None:
    with sim_bus(*FAULTS, realtime=True) as sim, \
            serial.Serial(sim.path, 1_000_000, timeout=REPLY_S) as port:
        assert _tx(port, ins.ping(1), 6, wait=SILENCE_S) == []        # cold: servos unpowered
        assert _tx(port, ins.ping(cm730.ID), 6) == [Packet(cm730.ID, 0, b"")]
        _power_on(port)
        # read and write
        (model,) = _tx(port, ins.read(1, MX28["model_number"].address, 3), 9)
        assert model == Packet(1, 0, bytes([29, 0, 30]))
        assert _tx(port, ins.write(1, MX28["led"].address, b"\x01"), 6) == [Packet(1, 0, b"")]
        assert _tx(port, ins.read(1, MX28["led"].address, 1), 7) == [Packet(1, 0, b"\x01")]
        assert _tx(port, ins.write(1, POSITION, b"\x00\x00"), 6) == [Packet(1, StatusError.RANGE,
                                                                            b"")]
        # faults: vanished, every other reply dropped, raised error bits, delay
        assert _tx(port, ins.ping(9), 6, wait=SILENCE_S) == []
        # (the dropped ones wait a whole second, so that a late answer is not taken for none)
        assert [bool(_tx(port, ins.ping(3), 6, wait=1.0)) for _ in range(4)] == [True, False] * 2
        assert _tx(port, ins.ping(7), 6)[0].error == StatusError.OVERLOAD
        started = time.monotonic()
        assert _tx(port, ins.ping(4), 6)[0].id == 4
        assert time.monotonic() - started >= 0.003
        # bulk read: chained replies, a vanished device stalls those after it
        sensors = ins.bulk_read([(cm730.ID, cm730.SENSOR_BLOCK_START, cm730.SENSOR_BLOCK_LENGTH),
                                 (fsr.RIGHT_ID, fsr.SENSOR_BLOCK_START, fsr.SENSOR_BLOCK_LENGTH),
                                 (fsr.LEFT_ID, fsr.SENSOR_BLOCK_START, fsr.SENSOR_BLOCK_LENGTH),
                                 (1, POSITION, 2)])
        got = _tx(port, sensors, cm730.SENSOR_BLOCK_LENGTH + 6 + 16 + 16 + 8)
        assert [p.id for p in got] == [cm730.ID, fsr.RIGHT_ID, fsr.LEFT_ID, 1]
        loads = [sum(int.from_bytes(p.params[k:k + 2], "little") for k in range(0, 8, 2))
                 for p in got[1:3]]
        assert sum(loads) == pytest.approx(2.9 * 9.81 * 1000, rel=0.02)
        stalled = _tx(port, ins.bulk_read([(1, POSITION, 2), (2, POSITION, 2), (9, POSITION, 2),
                                           (10, POSITION, 2)]), 32, wait=1.0)
        assert [p.id for p in stalled] == [1, 2]
        # a corrupted reply does not stall the chain
        chain = _tx(port, ins.bulk_read([(1, POSITION, 2), (5, POSITION, 2), (6, POSITION, 2)]),
                    24)
        valid = [p.id for p in chain if isinstance(p, Packet)]
        assert valid[0] == 1 and valid[-1] == 6 and 5 not in valid


def test_the_bus_layer_over_the_pty() -> None:
    from darwind.bus import NO_ANSWER, Bus, BulkRead, DeviceTimeout

    with sim_bus(*FAULTS, realtime=True) as sim, \
            serial.Serial(sim.path, 1_000_000, timeout=REPLY_S) as port:
        _power_on(port)
        bus = Bus(port, latency=0.25)   # what arrives, not how fast: room for a busy machine
        assert bus.ping(2).id == 2
        assert bus.read(1, MX28["model_number"].address, 2).data == bytes([29, 0])
        assert bus.write(8, MX28["led"].address, b"\x01").error == 0
        assert bus.read(8, MX28["led"].address, 1).data == b"\x01"
        assert bus.read(7, POSITION, 2).error == StatusError.OVERLOAD
        with pytest.raises(DeviceTimeout):
            bus.ping(9)
        request = BulkRead([(1, POSITION, 2), (fsr.RIGHT_ID, fsr.SENSOR_BLOCK_START,
                                               fsr.SENSOR_BLOCK_LENGTH),
                            (7, POSITION, 2), (9, POSITION, 2), (10, POSITION, 2)])
        result = bus.bulk_read(request)
        assert len(result[1]) == 2 and len(result[fsr.RIGHT_ID]) == 10
        assert result.error(7) == StatusError.OVERLOAD
        assert result[9] is NO_ANSWER and result[10] is NO_ANSWER   # stalled behind 9
        assert bus.stats[9].timeouts >= 2


def test_sim_bus_serves_until_sigint_too() -> None:
    with sim_bus("--power", "on") as sim:
        assert os.path.exists(sim.path)
        with serial.Serial(sim.path, 1_000_000, timeout=REPLY_S) as port:
            assert _tx(port, ins.ping(20), 6) == [Packet(20, 0, b"")]
        assert sim.stop(signal.SIGINT) == 0
