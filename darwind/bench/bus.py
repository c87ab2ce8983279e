"""Bus encode/parse cost per 8 ms cycle, darwind against ROBOTIS dynamixel-sdk, side by side.

One cycle is the DARwIn-OP's: a SYNC_WRITE of 20 goal positions, then one BULK_READ of 20
present positions (2 B at 36), the CM-730 sensor block (30..50) and both FSR boards (26..35),
with the values extracted as integers. Both libraries run against the same `MemoryPort`, which
serves the precomputed reply bytes the instant the request is written, so the figures are CPU
cost only (the wire time is reported separately, from the bytes counted at that port).

Method: time.perf_counter_ns around each call, gc disabled while timing, darwind and SDK calls
interleaved (A, B, A, B, ...) so a noisy machine slows both alike; medians and p99 over
``--repeat`` repetitions after ``--warmup``. The SDK's protocol-1 GroupBulkRead is broken in
4.1.0 (txPacket passes an argument bulkReadTx does not take); a one-method subclass fixes it.
"""

from __future__ import annotations

import argparse
import gc
import struct
import time
from typing import Any, Callable, Iterable

from darwind.bus import Bus, BulkRead
from darwind.robot.joints import SERVO_IDS
from darwind.ticker import CYCLE_S
from protocol.instructions import SyncWriteEncoder
from protocol.packet import BITS_PER_BYTE, Instruction, encode_packet
from protocol.tables import cm730, fsr
from protocol.tables.mx28 import MX28

SERVOS = SERVO_IDS
POSITION = MX28["present_position"]
GOAL = MX28["goal_position"]
ENTRIES = ([(i, POSITION.address, POSITION.size) for i in SERVOS]
           + [(cm730.ID, cm730.SENSOR_BLOCK_START, cm730.SENSOR_BLOCK_LENGTH),
              (fsr.RIGHT_ID, fsr.SENSOR_BLOCK_START, fsr.SENSOR_BLOCK_LENGTH),
              (fsr.LEFT_ID, fsr.SENSOR_BLOCK_START, fsr.SENSOR_BLOCK_LENGTH)])
# The values a cycle uses, as (id, address, size): what the SDK's getData is asked for.
VALUES = ([(i, POSITION.address, 2) for i in SERVOS]
          + [(cm730.ID, cm730.CM730[n].address, cm730.CM730[n].size)
             for n in ("button", "gyro_z", "gyro_y", "gyro_x", "accel_x", "accel_y", "accel_z",
                       "present_voltage")]
          + [(dev, fsr.FSR[n].address, fsr.FSR[n].size) for dev in (fsr.RIGHT_ID, fsr.LEFT_ID)
             for n in ("fsr1", "fsr2", "fsr3", "fsr4", "fsr_x", "fsr_y")])
BAUD = 1_000_000


def _struct_for(address: int, length: int, fields: list[tuple[int, int]]) -> struct.Struct:
    """A little-endian Struct unpacking (address, size) fields out of a block read at `address`."""
    fmt, at = "<", address
    for addr, size in sorted(fields):
        fmt += f"{addr - at}x" if addr > at else ""
        fmt += {1: "B", 2: "H"}[size]
        at = addr + size
    return struct.Struct(fmt + (f"{address + length - at}x" if address + length > at else ""))


CM_BLOCK = _struct_for(cm730.SENSOR_BLOCK_START, cm730.SENSOR_BLOCK_LENGTH,
                       [(a, n) for i, a, n in VALUES if i == cm730.ID])
FSR_BLOCK = _struct_for(fsr.SENSOR_BLOCK_START, fsr.SENSOR_BLOCK_LENGTH,
                        [(a, n) for i, a, n in VALUES if i == fsr.RIGHT_ID])


def status_packets() -> dict[int, bytes]:
    """The status packet each device of ENTRIES sends on a healthy robot (fixed test data)."""
    return {device_id: encode_packet(device_id, 0, bytes((device_id * 7 + address + j * 13) & 0xFF
                                                         for j in range(length)))
            for device_id, address, length in ENTRIES}


class MemoryPort:
    """A pyserial-like port in memory: a BULK_READ written makes its replies readable at once.

    The replies are chained in the request's order, and a `silent` device stalls the ones after
    it, as on the bus. Both libraries drive it, so its own cost is in both figures (measured
    alone as ``memory_port_us``). It counts the bytes each way for the wire figures.
    """

    def __init__(self, packets: dict[int, bytes], silent: int | None = None,
                 baudrate: int = BAUD) -> None:
        self.packets = packets
        self.silent = silent
        self.baudrate = baudrate
        self.timeout: float | None = 0.0
        self.tx_bytes = 0
        self.rx_bytes = 0
        self._buf = b""
        self._replies: dict[bytes, bytes] = {}   # request frame -> its chained replies

    def _chain(self, frame: bytes) -> bytes:
        out = bytearray()
        for k in range(6, len(frame) - 1, 3):      # (length, id, address) triples
            device_id = frame[k + 1]
            if device_id == self.silent:
                break
            out += self.packets[device_id]
        return bytes(out)

    def write(self, data: Any) -> int:
        """Take a frame; a BULK_READ queues the replies."""
        data = bytes(data)
        self.tx_bytes += len(data)
        if data[4] == Instruction.BULK_READ:
            reply = self._replies.get(data)
            if reply is None:
                reply = self._replies[data] = self._chain(data)
            self._buf += reply
        return len(data)

    def read(self, size: int = 1) -> bytes:
        """Up to `size` queued bytes, at once."""
        out, self._buf = self._buf[:size], self._buf[size:]
        self.rx_bytes += len(out)
        return out

    @property
    def in_waiting(self) -> int:
        """Queued bytes."""
        return len(self._buf)

    def reset_input_buffer(self) -> None:
        """Drop queued bytes."""
        self._buf = b""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of `darwind bench bus`."""
    parser.add_argument("--repeat", type=int, default=20000,
                        help="timed repetitions per figure (default 20000)")
    parser.add_argument("--warmup", type=int, default=2000, help="untimed repetitions first")
    parser.add_argument("--no-sdk", action="store_true",
                        help="skip the dynamixel-sdk side (when it is not installed)")


def _stats(samples: list[int]) -> tuple[float, float]:
    samples.sort()
    n = len(samples)
    return samples[n // 2] / 1000.0, samples[min(n - 1, (n * 99) // 100)] / 1000.0


def _time_interleaved(fns: list[Callable[[], object]], repeat: int, warmup: int
                      ) -> list[tuple[float, float]]:
    """Median and p99 in µs of each function, calls interleaved, gc off."""
    for _ in range(warmup):
        for f in fns:
            f()
    samples: list[list[int]] = [[] for _ in fns]
    clock = time.perf_counter_ns
    gc_was = gc.isenabled()
    gc.disable()
    try:
        for _ in range(repeat):
            for f, out in zip(fns, samples):
                t0 = clock()
                f()
                out.append(clock() - t0)
    finally:
        if gc_was:
            gc.enable()
    return [_stats(s) for s in samples]


def _darwind_side(port: MemoryPort) -> tuple[Callable[[], object], Callable[[], object]]:
    bus = Bus(port)
    encoder = SyncWriteEncoder(GOAL.address, SERVOS)
    goals = [2048 + 3 * k for k in range(len(SERVOS))]
    request = BulkRead(ENTRIES)
    n_servos = len(SERVOS)
    cm_unpack, fsr_unpack = CM_BLOCK.unpack, FSR_BLOCK.unpack

    def sync_write() -> object:
        bus.send(encoder.encode(goals))
        return None

    def bulk_read() -> object:
        data: list[Any] = bus.bulk_read(request).data   # a clean read: every entry is bytes
        positions = [d[0] | d[1] << 8 for d in data[:n_servos]]
        return positions, cm_unpack(data[n_servos]), fsr_unpack(data[n_servos + 1]), \
            fsr_unpack(data[n_servos + 2])

    return sync_write, bulk_read


def _sdk_side(port: MemoryPort) -> tuple[Callable[[], object], Callable[[], object], Any]:
    try:
        import dynamixel_sdk as sdk
    except ImportError:
        raise SystemExit("darwind bench bus compares with ROBOTIS dynamixel-sdk, which is not "
                         "installed: pip install dynamixel-sdk==4.1.0 (in the [test] extra), "
                         "or pass --no-sdk") from None

    class MemoryPortHandler(sdk.PortHandler):
        """The SDK's PortHandler with its serial.Serial swapped for the MemoryPort."""

        def __init__(self, memory: MemoryPort) -> None:
            super().__init__("memory")
            self.ser = memory
            self.is_open = True
            self.baudrate = memory.baudrate
            self.tx_time_per_byte = (1000.0 / memory.baudrate) * 10.0

        def setupPort(self, cflag_baud: int) -> bool:
            return True

    class GroupBulkRead1(sdk.GroupBulkRead):
        """4.1.0's GroupBulkRead, txPacket fixed for protocol 1.0 (three-argument bulkReadTx)."""

        def txPacket(self) -> int:
            if not self.data_dict:
                return sdk.COMM_NOT_AVAILABLE
            if self.is_param_changed or not self.param:
                self.makeParam()
            return self.ph.bulkReadTx(self.port, self.param, len(self.data_dict) * 3)

    handler = MemoryPortHandler(port)
    ph = sdk.PacketHandler(1.0)
    group_write = sdk.GroupSyncWrite(handler, ph, GOAL.address, GOAL.size)
    goals = [2048 + 3 * k for k in range(len(SERVOS))]
    for i, g in zip(SERVOS, goals):
        group_write.addParam(i, [g & 0xFF, g >> 8])
    group_read = GroupBulkRead1(handler, ph)
    for device_id, address, length in ENTRIES:
        group_read.addParam(device_id, address, length)
    values = VALUES

    def sync_write() -> object:
        for i, g in zip(SERVOS, goals):
            group_write.changeParam(i, [g & 0xFF, g >> 8])
        return group_write.txPacket()

    def bulk_read() -> object:
        result = group_read.txRxPacket()
        out = []
        for device_id, address, size in values:
            if group_read.isAvailable(device_id, address, size):
                out.append(group_read.getData(device_id, address, size))
        return result, out

    return sync_write, bulk_read, group_read


def _figure(name: str, value: float, unit: str, **extra: object) -> dict:
    return {"figure": name, "value": round(value, 3) if isinstance(value, float) else value,
            "unit": unit, **extra}


def run(args: argparse.Namespace) -> Iterable[dict]:
    """Yield the figures: per-call µs (median, p99) of both sides, ratios, wire bytes."""
    repeat, warmup = args.repeat, args.warmup
    packets = status_packets()
    reply = b"".join(packets[i] for i, _, _ in ENTRIES)
    ours_port = MemoryPort(packets)
    sync_write, bulk_read = _darwind_side(ours_port)
    request = BulkRead(ENTRIES)

    def cycle() -> object:
        sync_write()
        return bulk_read()

    fns: list[Callable[[], object]] = [sync_write, bulk_read, cycle]
    if not args.no_sdk:
        sdk_port = MemoryPort(packets)
        sdk_sync_write, sdk_bulk_read, group_read = _sdk_side(sdk_port)

        def sdk_cycle() -> object:
            sdk_sync_write()
            return sdk_bulk_read()

        fns += [sdk_sync_write, sdk_bulk_read, sdk_cycle]
    port_alone = MemoryPort(packets)
    frame = request.frame

    def parse_only() -> object:
        return request.decode_fast(reply)

    def port_ops() -> object:
        port_alone.reset_input_buffer()
        port_alone.write(frame)
        return port_alone.read(len(reply))

    fns += [parse_only, port_ops, lambda: None]
    timed = _time_interleaved(fns, repeat, warmup)
    ours = dict(zip(("sync_write", "bulk_read", "cycle"), timed[:3]))
    parse, port_cost, overhead = timed[-3:]
    n = {"n": repeat}   # every timed figure says how many samples it is the median of
    yield _figure("darwind.sync_write_us", ours["sync_write"][0], "us", p99=ours["sync_write"][1],
                  what="SyncWriteEncoder.encode(20 goals) + Bus.send", **n)
    yield _figure("darwind.bulk_read_us", ours["bulk_read"][0], "us", p99=ours["bulk_read"][1],
                  what="Bus.bulk_read(23 devices) + 40 values unpacked", **n)
    yield _figure("darwind.cycle_us", ours["cycle"][0], "us", p99=ours["cycle"][1],
                  what="sync write + bulk read, timed as one", target="<= 25", **n)
    yield _figure("darwind.parse_only_us", parse[0], "us", p99=parse[1],
                  what="BulkRead.decode_fast of the 219 reply bytes, no port", **n)
    yield _figure("memory_port_us", port_cost[0], "us", p99=port_cost[1],
                  what="the in-memory port's own reset+write+read, inside both sides", **n)
    yield _figure("timer_overhead_us", overhead[0], "us", what="an empty call, inside every sample")
    if not args.no_sdk:
        sdk = dict(zip(("sync_write", "bulk_read", "cycle"), timed[3:6]))
        yield _figure("sdk.sync_write_us", sdk["sync_write"][0], "us", p99=sdk["sync_write"][1],
                      what="GroupSyncWrite changeParam x20 + txPacket", **n)
        yield _figure("sdk.bulk_read_us", sdk["bulk_read"][0], "us", p99=sdk["bulk_read"][1],
                      what="GroupBulkRead txRxPacket + isAvailable/getData x40", **n)
        yield _figure("sdk.cycle_us", sdk["cycle"][0], "us", p99=sdk["cycle"][1], **n)
        for key in ("sync_write", "bulk_read", "cycle"):
            yield _figure(f"ratio.{key}", sdk[key][0] / ours[key][0], "x",
                          what="sdk median / darwind median", **({"target": ">= 3"}
                                                                  if key == "cycle" else {}))
        yield _figure("sdk.wire_bytes_per_cycle", _wire_bytes(sdk_port, sdk_cycle), "B",
                      what="counted at the port, sync write + bulk read request + replies")
    per_cycle = _wire_bytes(ours_port, cycle)
    minimum = (8 + len(SERVOS) * (GOAL.size + 1)) + (7 + 3 * len(ENTRIES)) \
        + sum(length + 6 for _, _, length in ENTRIES)
    yield _figure("darwind.wire_bytes_per_cycle", per_cycle, "B",
                  what="counted at the port, sync write + bulk read request + replies")
    yield _figure("wire_bytes_minimum", minimum, "B",
                  what="protocol 1.0 floor for this register set: SYNC_WRITE 8+N(L+1), "
                       "BULK_READ 7+3D, replies sum(L+6)")
    yield _figure("wire_time_per_cycle_us", per_cycle * BITS_PER_BYTE / BAUD * 1e6, "us",
                  what=f"at {BAUD} baud, 10 bits/byte",
                  share_of_8ms=round(per_cycle * BITS_PER_BYTE / BAUD / CYCLE_S, 3))
    if not args.no_sdk:
        yield from _silent_servo(group_read)


def _wire_bytes(port: MemoryPort, cycle: Callable[[], object]) -> int:
    """Bytes one cycle puts through the port, both directions."""
    port.tx_bytes = port.rx_bytes = 0
    cycle()
    return port.tx_bytes + port.rx_bytes


def _silent_servo(group_read: Any) -> Iterable[dict]:
    """Servo 7 silent for two cycles: devices kept and time spent per cycle, both libraries."""
    packets = status_packets()
    bus = Bus(MemoryPort(packets, silent=7))
    request = BulkRead(ENTRIES)
    group_read.port.ser = MemoryPort(packets, silent=7)
    notes = ("the devices after 7 stall on the bus; 7 is then moved to the end of the chain",
             "only 7 missing; in-memory port, so ms is CPU time, not the wire wait")
    for cycle, note in enumerate(notes, 1):
        t0 = time.perf_counter()
        result = bus.bulk_read(request)
        ours_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        group_read.txRxPacket()
        sdk_s = time.perf_counter() - t0
        available = sum(group_read.isAvailable(i, a, n) for i, a, n in ENTRIES)
        yield _figure(f"darwind.silent_servo_cycle{cycle}_devices_kept", result.answered,
                      "devices", of=len(ENTRIES), ms=round(ours_s * 1e3, 3), note=note)
        yield _figure(f"sdk.silent_servo_cycle{cycle}_devices_kept", available, "devices",
                      of=len(ENTRIES), ms=round(sdk_s * 1e3, 3),
                      note="all-or-nothing, busy-spinning to its fixed 36 ms timeout")
