"""A scripted in-process port for bus tests: devices with memories, faults, and wire timing.

`FakeBus` answers PING/READ/WRITE/BULK_READ like protocol 1.0 devices; `FakePort` is the
pyserial-like object the Bus drives. Reply bytes become readable at the time they would reach the
host over a 1 Mbps wire (10 bits/byte after the request has gone out), and `read` blocks on a
condition variable until enough bytes are due or the timeout runs out: the port never spins, so
the Bus's waiting can be measured against wall time.
"""

from __future__ import annotations

import os
import select
import threading
import time
from dataclasses import dataclass, field
from typing import Callable

from darwind.bus import Bus, BulkRead
from protocol.packet import BROADCAST_ID, Instruction, Packet, PacketParser, encode_packet


@dataclass
class FakeDevice:
    """One device: a memory image, status return level, and the faults to play."""

    id: int
    memory: bytearray = field(default_factory=lambda: bytearray(256))
    error: int = 0                    # error byte in every status packet
    silent: bool = False              # never answers
    corrupt: bool = False             # flips the last data/checksum byte of every reply
    status_return_level: int = 2


class FakeBus:
    """Devices on one simulated wire; turns a request frame into timed reply chunks."""

    def __init__(self, devices: list[FakeDevice], *, bps: int = 1_000_000,
                 after_silent: str = "stall") -> None:
        self.devices = {d.id: d for d in devices}
        self.bps = bps
        # What the devices listed after a silent one in a BULK_READ do: "stall" = never answer
        # (the real bus, and darwind.sim), "delay" = answer when they would have (its slot stays
        # empty), "answer" = answer right away.
        self.after_silent = after_silent

    def byte_time(self) -> float:
        return 10 / self.bps

    def status(self, dev: FakeDevice, data: bytes = b"") -> bytes:
        raw = bytearray(encode_packet(dev.id, dev.error, data))
        if dev.corrupt:
            raw[-1] ^= 0x5A
        return bytes(raw)

    def respond(self, frame: bytes) -> list[tuple[float, bytes]]:
        """(seconds after the request is on the wire, bytes) for every reply to `frame`."""
        parser = PacketParser(status=False)
        out: list[tuple[float, bytes]] = []
        t = len(frame) * self.byte_time()
        for item in parser.feed(frame):
            if not isinstance(item, Packet):
                continue
            for raw, length in self._answer(item):
                if raw is None:
                    if self.after_silent == "stall":
                        break
                    if self.after_silent == "delay":
                        t += length * self.byte_time()
                    continue
                out.append((t, raw))
                t += len(raw) * self.byte_time()
        return out

    def _answer(self, p: Packet):
        code = p.code
        if code == Instruction.BULK_READ:
            params = p.params[1:]
            for k in range(0, len(params), 3):
                length, dev_id, address = params[k:k + 3]
                dev = self.devices.get(dev_id)
                if dev is None or dev.silent:
                    yield None, length + 6
                else:
                    raw = self.status(dev, bytes(dev.memory[address:address + length]))
                    yield raw, len(raw)
            return
        if code == Instruction.SYNC_WRITE:
            address, length = p.params[0], p.params[1]
            body = p.params[2:]
            for k in range(0, len(body), length + 1):
                dev = self.devices.get(body[k])
                if dev is not None:
                    dev.memory[address:address + length] = body[k + 1:k + 1 + length]
            return
        dev = self.devices.get(p.id)
        if p.id == BROADCAST_ID or dev is None or dev.silent:
            if code == Instruction.WRITE and p.id == BROADCAST_ID:
                for d in self.devices.values():
                    d.memory[p.params[0]:p.params[0] + len(p.params) - 1] = p.params[1:]
            return
        raw = None
        if code == Instruction.PING:
            raw = self.status(dev)
        elif code == Instruction.READ:
            address, length = p.params
            if dev.status_return_level >= 1:
                raw = self.status(dev, bytes(dev.memory[address:address + length]))
        elif code == Instruction.WRITE:
            dev.memory[p.params[0]:p.params[0] + len(p.params) - 1] = p.params[1:]
            if dev.status_return_level >= 2:
                raw = self.status(dev)
        if raw is not None:
            yield raw, len(raw)


class FakePort:
    """A pyserial-like port in front of a FakeBus (or any responder of timed reply chunks)."""

    def __init__(self, respond: Callable[[bytes], list[tuple[float, bytes]]],
                 baudrate: int = 1_000_000, *, realtime: bool = True) -> None:
        self.respond = respond
        self.baudrate = baudrate
        self.timeout: float | None = None
        self.realtime = realtime      # False: replies are readable at once
        self.writes: list[bytes] = []
        self.reads: list[int] = []    # sizes asked of read(), to see the reader's strategy
        self.fail: BaseException | None = None   # raised (once) by the next write or read
        self.fail_on = "write"
        self._pending: list[tuple[float, bytes]] = []
        self._buf = bytearray()
        self._cond = threading.Condition()

    def _maybe_fail(self, op: str) -> None:
        if self.fail is not None and self.fail_on == op:
            exc, self.fail = self.fail, None
            raise exc

    def write(self, data: bytes) -> int:
        self._maybe_fail("write")
        data = bytes(data)
        self.writes.append(data)
        now = time.monotonic()
        with self._cond:
            for t, raw in self.respond(data):
                self._pending.append((now + t if self.realtime else now, raw))
            self._cond.notify_all()
        return len(data)

    def _due(self) -> None:
        now = time.monotonic()
        keep = []
        for t, raw in self._pending:
            if t <= now:
                self._buf += raw
            else:
                keep.append((t, raw))
        self._pending = keep

    def read(self, size: int = 1) -> bytes:
        self._maybe_fail("read")
        self.reads.append(size)
        deadline = None if self.timeout is None else time.monotonic() + self.timeout
        with self._cond:
            while True:
                self._due()
                if len(self._buf) >= size:
                    break
                now = time.monotonic()
                wake = min((t for t, _ in self._pending), default=None)
                if deadline is not None and now >= deadline:
                    break
                until = [x for x in (wake, deadline) if x is not None]
                if not until:
                    break
                self._cond.wait(max(0.0, min(until) - now))
            out = bytes(self._buf[:size])
            del self._buf[:size]
            return out

    @property
    def in_waiting(self) -> int:
        with self._cond:
            self._due()
            return len(self._buf)

    def reset_input_buffer(self) -> None:
        self._maybe_fail("reset")
        with self._cond:
            self._buf.clear()
            self._pending.clear()

    def inject(self, raw: bytes) -> None:
        """Put stray bytes in the input buffer (stale replies, line noise)."""
        with self._cond:
            self._buf += raw


SERVOS = tuple(range(1, 21))
CM730_ID, FSR_RIGHT, FSR_LEFT = 200, 111, 112
ENTRIES = ([(i, 36, 2) for i in SERVOS]
           + [(CM730_ID, 30, 21), (FSR_RIGHT, 26, 10), (FSR_LEFT, 26, 10)])


def robot(bps: int = 1_000_000, *, after_silent: str = "stall", realtime: bool = True
          ) -> tuple[FakeBus, FakePort]:
    """The DARwIn-OP's 23 devices, each memory filled with a pattern of its own ID."""
    devices = [FakeDevice(i) for i in (*SERVOS, CM730_ID, FSR_RIGHT, FSR_LEFT)]
    for d in devices:
        d.memory[:] = bytes((d.id * 7 + k) & 0xFF for k in range(256))
    bus = FakeBus(devices, bps=bps, after_silent=after_silent)
    return bus, FakePort(bus.respond, baudrate=bps, realtime=realtime)


def expected_data(fake: FakeBus, device_id: int, address: int, length: int) -> bytes:
    return bytes(fake.devices[device_id].memory[address:address + length])


def full_timeout(bus: Bus, request: BulkRead) -> float:
    """How long the bus may wait for a whole BULK_READ's replies: its computed deadline."""
    return bus.timeout_for(len(request.frame), request.reply_length, len(request.ids))


class PtyRobot:
    """A FakeBus served on the master side of a pty, so a real serial.Serial can open `path`.

    Replies are written as soon as the request is in, not paced at wire speed.
    """

    def __init__(self, fake: FakeBus) -> None:
        self.fake = fake
        self.master, self._slave = os.openpty()
        self.path = os.ttyname(self._slave)
        self._stop_r, self._stop_w = os.pipe()
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        parser = PacketParser(status=False)
        while True:
            ready, _, _ = select.select([self.master, self._stop_r], [], [])
            if self._stop_r in ready:
                return
            for item in parser.feed(os.read(self.master, 4096)):
                if not isinstance(item, Packet):
                    continue
                # all replies at once: a thread cannot pace bytes at 10 µs, and early is harmless
                replies = self.fake.respond(encode_packet(item.id, item.code, item.params))
                os.write(self.master, b"".join(raw for _, raw in replies))

    def close(self) -> None:
        os.write(self._stop_w, b"x")
        self._thread.join(timeout=5)
        for fd in (self.master, self._slave, self._stop_r, self._stop_w):
            os.close(fd)


# A USB margin for tests that check what arrives rather than how fast: on a loaded 2-CPU test
# machine a thread can be off the CPU for tens of milliseconds, far longer than the robot's 3 ms.
ROOMY = 0.25
# Scheduling slack allowed on top of a computed deadline before a wait counts as too long (the
# perf tests: how long the bus waits is only judged on a quiet machine).
NOISY_MACHINE = 0.025
