"""Replay a capture: serve its recorded replies to a client and fail loudly when it asks otherwise.

A capture of a half-duplex bus is a chain of *exchanges*: the bytes the host wrote (one or more
TX records in a row: a SYNC_WRITE and the BULK_READ after it are one request, since nothing
answered in between), then the bytes it read back (the RX records before the next TX). A
capture that starts with RX (line noise at open) has an exchange 0 with an empty request,
served as soon as the port opens.

`Replayer` is the matching core, shared by the in-process `ReplayPort` and the pty server
(`serve`): the client's writes are compared byte by byte with the next request, whatever
chunking either side used; when a request is complete its replies become readable. A byte that
differs raises `ReplayMismatch` with the request and record index, the offset, both sides in hex
around the difference and both decoded as Dynamixel packets; so does writing past the last
recorded request. The failure is sticky: every later write raises it again, so a client that
catches errors (a bus layer that turns port trouble into a failed transaction) still cannot
run on past it unnoticed, and a strict port raises it again at close.

Replies are served at once by default (a replay of an hour-long capture takes as long as the
client's own work); ``realtime=True`` serves each reply at its recorded delay after the request,
so clients that depend on timing (a reply arriving late, across a timeout) see the same thing.
A read with nothing pending blocks until the client's timeout, exactly like pyserial, never
spinning: a recorded silence (a device that did not answer) costs the client its own timeout.
"""

from __future__ import annotations

import bisect
import os
import select
import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import Callable, Iterable, Iterator

from serial.serialutil import PortNotOpenError, SerialBase

from darwind.bus.capture import (CaptureHeader, CaptureReader, Damage, Direction, Record,
                                  read_capture)
from protocol import Corrupt, Instruction, Packet, PacketParser, StatusError
from protocol.packet import BROADCAST_ID
from protocol.tables import ControlTable, cm730, fsr
from protocol.tables.mx28 import MX28

CONTEXT = 8  # bytes of context shown either side of a difference


@dataclass(frozen=True, slots=True)
class Exchange:
    """One request (consecutive TX records) and the replies read before the next request."""

    index: int
    request: bytes
    records: tuple[int, ...]  # capture record index of each TX record in the request
    starts: tuple[int, ...]   # offset in `request` where each of those records begins
    replies: tuple[Record, ...]
    t_ns: int                 # time of the request's last record (0 for exchange 0 without one)

    def record_at(self, offset: int) -> int:
        """Capture record index holding byte `offset` of the request."""
        return self.records[bisect.bisect_right(self.starts, offset) - 1]


def group_exchanges(records: Iterable[Record]) -> list[Exchange]:
    """Split a record stream into exchanges (empty records are ignored)."""
    out: list[Exchange] = []
    request = bytearray()
    tx: list[int] = []
    starts: list[int] = []
    replies: list[Record] = []
    t_ns = 0

    def close() -> None:
        out.append(Exchange(len(out), bytes(request), tuple(tx), tuple(starts), tuple(replies),
                            t_ns))

    for i, record in enumerate(records):
        if not record.data:
            continue
        if record.direction is Direction.TX:
            if replies:
                close()
                request.clear()
                tx.clear()
                starts.clear()
                replies.clear()
            tx.append(i)
            starts.append(len(request))
            request += record.data
            t_ns = record.t_ns
        else:
            replies.append(record)
    if request or replies:
        close()
    return out


# -- decoding, for people ---------------------------------------------------------------------

def table_for(device_id: int) -> ControlTable:
    """The control table used to name registers of a device on a DARwIn-OP bus, by its ID."""
    if device_id == cm730.ID:
        return cm730.CM730
    if device_id in (fsr.RIGHT_ID, fsr.LEFT_ID):
        return fsr.FSR
    return MX28


def _register_span(table: ControlTable, address: int, length: int) -> str:
    end = address + length
    names = [r.name for r in table if address <= r.address and r.address + r.size <= end]
    if not names:
        reg = table.covering(address)
        return f" ({reg.name})" if reg else ""
    return f" ({names[0]})" if len(names) == 1 else f" ({names[0]}..{names[-1]})"


def decode_values(table: ControlTable, address: int, data: bytes) -> str:
    """Register values in `data` read from or written at `address`: 'goal_position=2048 ...'."""
    parts = []
    i = 0
    raw_from = None
    while i <= len(data):
        reg = table.at(address + i) if i < len(data) else None
        if i == len(data) or (reg is not None and i + reg.size <= len(data)):
            if raw_from is not None:
                span = (f"[{address + raw_from}]" if i - raw_from == 1
                        else f"[{address + raw_from}..{address + i - 1}]")
                parts.append(f"{span}={data[raw_from:i].hex()}")
                raw_from = None
            if i == len(data):
                break
            parts.append(f"{reg.name}={int.from_bytes(data[i:i + reg.size], 'little')}")
            i += reg.size
        else:
            if raw_from is None:
                raw_from = i
            i += 1
    return " ".join(parts)


def _ids(ids: list[int]) -> str:
    """Compact ID list: '1..20, 200'."""
    runs: list[list[int]] = []
    for i in ids:
        if runs and i == runs[-1][-1] + 1:
            runs[-1].append(i)
        else:
            runs.append([i])
    return ", ".join(f"{r[0]}..{r[-1]}" if len(r) > 2 else ", ".join(map(str, r)) for r in runs)


def _target(device_id: int) -> str:
    return "broadcast" if device_id == BROADCAST_ID else f"id {device_id}"


def describe_request(packet: Packet) -> str:
    """One instruction packet in words, e.g. 'READ id 200 addr 0 len 3 (model_number..)'."""
    p = packet.params
    try:
        name = Instruction(packet.code).name
    except ValueError:
        return f"instruction 0x{packet.code:02x} {_target(packet.id)} params {p.hex(' ')}"
    who = _target(packet.id)
    table = table_for(packet.id)
    if name in ("PING", "ACTION", "RESET") and not p:
        return f"{name} {who}"
    if name == "READ" and len(p) == 2:
        return f"READ {who} addr {p[0]} len {p[1]}{_register_span(table, p[0], p[1])}"
    if name in ("WRITE", "REG_WRITE") and len(p) >= 2:
        return f"{name} {who} addr {p[0]} {decode_values(table, p[0], p[1:])}"
    if name == "SYNC_WRITE" and len(p) >= 2 and p[1] and (len(p) - 2) % (p[1] + 1) == 0:
        address, width = p[0], p[1]
        ids = [p[k] for k in range(2, len(p), width + 1)]
        noun = "device" if len(ids) == 1 else "devices"
        return (f"SYNC_WRITE addr {address} len {width}"
                f"{_register_span(table_for(ids[0]), address, width)} "
                f"to {len(ids)} {noun}: {_ids(ids)}")
    if name == "BULK_READ" and len(p) >= 4 and (len(p) - 1) % 3 == 0:
        groups: list[tuple[int, int, list[int]]] = []
        for k in range(1, len(p), 3):
            length, device_id, address = p[k], p[k + 1], p[k + 2]
            if groups and groups[-1][:2] == (address, length):
                groups[-1][2].append(device_id)
            else:
                groups.append((address, length, [device_id]))
        parts = [f"{_ids(ids)} addr {a} len {n}{_register_span(table_for(ids[0]), a, n)}"
                 for a, n, ids in groups]
        count = (len(p) - 1) // 3
        return f"BULK_READ of {count} device{'s' if count != 1 else ''}: {'; '.join(parts)}"
    return f"{name} {who} (malformed: {len(p)} parameter bytes {p.hex(' ')})"


def expected_replies(packet: Packet) -> list[tuple[int, int | None, int]]:
    """(id, address, length) of each status packet a request asks for, in answer order."""
    p = packet.params
    if packet.code == Instruction.BULK_READ:
        return [(p[k + 1], p[k + 2], p[k]) for k in range(1, len(p) - 2, 3)]
    if packet.id == BROADCAST_ID:
        return []
    if packet.code == Instruction.READ and len(p) == 2:
        return [(packet.id, p[0], p[1])]
    return [(packet.id, None, 0)]


def describe_status(packet: Packet, address: int | None = None) -> str:
    """One status packet in words, its data named as registers when `address` is known."""
    error = StatusError(packet.code).describe() if packet.code else "ok"
    head = f"status id {packet.id} {error}"
    if not packet.params:
        return head
    if address is None:
        return f"{head} data {packet.params.hex(' ')}"
    return f"{head} {decode_values(table_for(packet.id), address, packet.params)}"


def _describe_item(item: Packet | Corrupt, status: bool) -> str:
    if isinstance(item, Corrupt):
        what = "incomplete" if item.reason == "truncated" else f"corrupt ({item.reason})"
        return f"{what} packet id {item.id}: {item.raw.hex(' ')}"
    return describe_status(item) if status else describe_request(item)


def describe_bytes(data: bytes, *, status: bool = False) -> str:
    """Every packet in `data` in words, '; '-separated (instruction packets unless `status`)."""
    parser = PacketParser(status=status)
    items = parser.feed(data) + parser.flush()
    if not items:
        return f"no packet ({len(data)} bytes)" if data else "nothing"
    return "; ".join(_describe_item(item, status) for item in items)


def packet_at(data: bytes, offset: int) -> tuple[int, bytes]:
    """(start, bytes) of the frame of `data` holding byte `offset`, walking FF FF ID LEN frames.

    Bytes that do not start a frame (noise, a broken header) form one span up to the next
    FF FF, so a diff can name the packet where two byte streams part.
    """
    pos = 0
    while pos < len(data):
        if data[pos:pos + 2] == b"\xff\xff" and pos + 3 < len(data):
            end = pos + 4 + data[pos + 3]
        else:
            nxt = data.find(b"\xff\xff", pos + 1)
            end = len(data) if nxt < 0 else nxt
        if offset < end:
            return pos, data[pos:end]
        pos = end
    return pos, b""


_FRAME_FIELDS = {0: "header", 1: "header", 2: "ID", 3: "LEN", 4: "instruction"}


def field_at(expected: bytes, got: bytes, offset: int) -> str:
    """Which field of an instruction frame byte `offset` is, with both sides' values if known.

    `expected` and `got` are the two frames holding the first difference, both starting where
    it lies `offset` bytes in; e.g. 'SYNC_WRITE entry 12 (id 13): expected goal_position=2556,
    got goal_position=2557'.
    """
    if offset in _FRAME_FIELDS:
        return f"{_FRAME_FIELDS[offset]}: expected {expected[offset]:#04x}, got {got[offset]:#04x}"
    if offset == len(expected) - 1:
        return f"checksum: expected {expected[offset]:#04x}, got {got[offset]:#04x}"
    code, p, params = expected[4], offset - 5, expected[5:-1]
    if code == Instruction.SYNC_WRITE and len(params) >= 2 and p >= 2:
        address, width = params[0], params[1]
        k, within = divmod(p - 2, width + 1)
        at = 2 + k * (width + 1)
        device_id = params[at]
        if within == 0:
            return f"SYNC_WRITE entry {k}: ID expected {device_id}, got {got[5 + at]}"
        table = table_for(device_id)
        mine, theirs = params[at + 1:at + 1 + width], got[5 + at + 1:5 + at + 1 + width]
        return (f"SYNC_WRITE entry {k} (id {device_id}): expected "
                f"{decode_values(table, address, mine)}, got {decode_values(table, address, theirs)}")
    if code in (Instruction.WRITE, Instruction.REG_WRITE) and p >= 1 and params:
        table = table_for(expected[2])
        reg = table.covering(params[0] + p - 1)
        name = reg.name if reg else f"address {params[0] + p - 1}"
        return (f"{Instruction(code).name} data ({name}): expected "
                f"{decode_values(table, params[0], params[1:])}, "
                f"got {decode_values(table, got[5], got[6:-1])}")
    if code == Instruction.BULK_READ and p >= 1:
        k, j = divmod(p - 1, 3)
        device_id = params[1 + 3 * k + 1] if 1 + 3 * k + 1 < len(params) else None
        return (f"BULK_READ entry {k} (id {device_id}): {('length', 'ID', 'address')[j]} "
                f"expected {expected[offset]}, got {got[offset]}")
    names = {Instruction.READ: ("address", "length")}.get(code, ())
    what = names[p] if p < len(names) else f"parameter {p}"
    return f"{what}: expected {expected[offset]}, got {got[offset]}"


def hex_window(data: bytes, offset: int, mark: int | None = None) -> str:
    """Hex of `data` around `offset`, the byte at `mark` in brackets, prefixed by its offset."""
    start = max(0, offset - CONTEXT)
    end = min(len(data), offset + CONTEXT + 1)
    cells = [f"[{b:02x}]" if start + k == mark else f"{b:02x}"
             for k, b in enumerate(data[start:end])]
    lead = "... " if start else ""
    tail = " ..." if end < len(data) else ""
    return f"@{start:<4} {lead}{' '.join(cells) or '(nothing)'}{tail}"


# -- the matching core ------------------------------------------------------------------------

class ReplayError(AssertionError):
    """The client did not behave as the capture recorded (an assertion about the client)."""


class ReplayMismatch(ReplayError):
    """The client wrote bytes the capture does not have at this point, or wrote past its end."""

    def __init__(self, message: str, *, request: int, record: int | None, offset: int,
                 expected: bytes, got: bytes) -> None:
        super().__init__(message)
        self.request = request    # exchange index (== number of requests replayed before it)
        self.record = record      # capture record index of the differing byte; None past the end
        self.offset = offset      # byte offset of the first difference within the request
        self.expected = expected  # the whole recorded request (b"" past the end)
        self.got = got            # what the client wrote for it, up to the end of that write

    @property
    def past_end(self) -> bool:
        """True when every recorded request had been replayed and the client wrote more."""
        return self.record is None


class ReplayUnconsumed(ReplayError):
    """A strict replay closed before the client made every recorded request or read every reply."""


class Replayer:
    """Matches a client's byte stream against a capture's requests and hands out the replies.

    `feed` returns the replies a completed request releases as (delay_ns, data): the delay is
    the recorded time from the request's last byte to that reply. `opening` holds the replies
    of a capture that starts with RX. Not thread-safe: ReplayPort calls it under its lock.
    """

    def __init__(self, records: Iterable[Record]) -> None:
        self.exchanges = group_exchanges(records)
        self.next = 0       # index of the exchange whose request is being matched
        self.matched = 0    # bytes of that request already matched
        self.failure: ReplayMismatch | None = None
        self.opening: list[tuple[int, bytes]] = []
        if self.exchanges and not self.exchanges[0].request:
            self.opening = self._release(self.exchanges[0])
            self.next = 1

    @property
    def done(self) -> bool:
        """Every recorded request has been made."""
        return self.next >= len(self.exchanges)

    @property
    def requests(self) -> int:
        """Number of recorded requests (exchanges with a request)."""
        return sum(1 for e in self.exchanges if e.request)

    @property
    def made(self) -> int:
        """Number of recorded requests the client has made in full."""
        return self.next - (1 if self.exchanges and not self.exchanges[0].request else 0)

    def _release(self, exchange: Exchange) -> list[tuple[int, bytes]]:
        return [(max(0, r.t_ns - exchange.t_ns), r.data) for r in exchange.replies]

    def feed(self, data: bytes | bytearray | memoryview) -> list[tuple[int, bytes]]:
        """Match the client's next bytes; return the replies released; raise ReplayMismatch."""
        if self.failure is not None:
            raise self.failure
        data = bytes(data)
        out: list[tuple[int, bytes]] = []
        i = 0
        while i < len(data):
            if self.done:
                self.failure = self._past_end(data[i:])
                raise self.failure
            exchange = self.exchanges[self.next]
            want = exchange.request[self.matched:]
            chunk = data[i:i + len(want)]
            if not want.startswith(chunk):
                j = next(k for k in range(len(chunk)) if chunk[k] != want[k])
                got = exchange.request[:self.matched] + data[i:]
                self.failure = self._mismatch(exchange, self.matched + j, got)
                raise self.failure
            self.matched += len(chunk)
            i += len(chunk)
            if self.matched == len(exchange.request):
                out += self._release(exchange)
                self.next += 1
                self.matched = 0
        return out

    def _mismatch(self, exchange: Exchange, offset: int, got: bytes) -> ReplayMismatch:
        record = exchange.record_at(offset)
        start = exchange.starts[exchange.records.index(record)]
        t = exchange.t_ns / 1e9
        start_of, mine = packet_at(exchange.request, offset)
        theirs = packet_at(got, offset)[1]
        message = (
            f"replay mismatch: request {exchange.index} differs at byte {offset} "
            f"(capture record {record}, byte {offset - start} of it; recorded at t={t:.6f} s)\n"
            f"  expected {hex_window(exchange.request, offset, offset)}\n"
            f"  got      {hex_window(got, offset, offset)}\n"
            f"  expected: {describe_bytes(mine)}\n"
            f"  got:      {describe_bytes(theirs)}")
        if mine.startswith(b"\xff\xff") and len(mine) >= 6 and len(theirs) > offset - start_of:
            message += f"\n  differs:  {field_at(mine, theirs, offset - start_of)}"
        return ReplayMismatch(message, request=exchange.index, record=record, offset=offset,
                              expected=exchange.request, got=got)

    def _past_end(self, got: bytes) -> ReplayMismatch:
        message = (
            f"replay mismatch: the client wrote {len(got)} bytes after the capture's last "
            f"request (all {self.requests} recorded requests were replayed)\n"
            f"  got      {hex_window(got, 0)}\n"
            f"  got:      {describe_bytes(got)}")
        return ReplayMismatch(message, request=len(self.exchanges), record=None, offset=0,
                              expected=b"", got=got)

    def unconsumed(self) -> str | None:
        """What the client has not asked for yet, in words, or None when every request was made."""
        if self.done:
            return None
        exchange = self.exchanges[self.next]
        return (f"{self.requests - self.made} of {self.requests} recorded requests not "
                f"made; the next is request {exchange.index} (capture record "
                f"{exchange.records[0]}, {self.matched} of {len(exchange.request)} bytes "
                f"written): {describe_bytes(exchange.request)}")


# -- an in-process port -----------------------------------------------------------------------

class ReplayPort(SerialBase):
    """A pyserial port that answers a client with a capture's recorded replies.

    ``source`` is a capture path or an iterable of Records. ``strict``: close() raises the
    mismatch if one happened (even if the client swallowed it), else ReplayUnconsumed when
    requests were not made or replies not read. The baud rate defaults to the capture's ``baud``
    metadata. Safe to read and write from different threads.
    """

    def __init__(self, source: str | os.PathLike[str] | Iterable[Record], *,
                 realtime: bool = False, strict: bool = False, timeout: float | None = None,
                 baudrate: int | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.header: CaptureHeader | None = None
        self.damage: Damage | None = None
        if isinstance(source, (str, os.PathLike)):
            reader = read_capture(source)
            with reader:
                records = list(reader)
            self.header, self.damage = reader.header, reader.damage
            name = os.fspath(source)
        else:
            records, name = list(source), "replay://records"
        if baudrate is None:
            baudrate = int(self.header.meta.get("baud", 1_000_000)) if self.header else 1_000_000
        self.replayer = Replayer(records)
        self.realtime = realtime
        self.strict = strict
        self._clock = clock
        self._cond = threading.Condition()
        self._rx = bytearray()
        self._future: deque[tuple[float, bytes]] = deque()
        super().__init__(None, baudrate=baudrate, timeout=timeout)
        self.port = name
        self._schedule(self.replayer.opening)
        self.open()

    @property
    def failure(self) -> ReplayMismatch | None:
        """The mismatch that ended the replay, if any."""
        return self.replayer.failure

    def open(self) -> None:
        """Mark the port open (the replay keeps its place across close and open)."""
        self.is_open = True

    def _reconfigure_port(self) -> None:
        """Settings (timeout, baud rate) are read on use; there is nothing to reconfigure."""

    def _schedule(self, releases: list[tuple[int, bytes]]) -> None:
        now = self._clock()
        for delay_ns, data in releases:
            self._future.append((now + delay_ns / 1e9 if self.realtime else now, data))

    def _arrive(self) -> float:
        """Move replies that are due into the input buffer; return the clock reading used."""
        now = self._clock()
        future = self._future
        while future and future[0][0] <= now:
            self._rx += future.popleft()[1]
        return now

    def write(self, data: bytes | bytearray | memoryview) -> int:
        """Match `data` against the recording; raises ReplayMismatch where it differs."""
        if not self.is_open:
            raise PortNotOpenError()
        with self._cond:
            self._schedule(self.replayer.feed(data))
            self._cond.notify_all()
        return len(data)

    def read(self, size: int = 1) -> bytes:
        """pyserial read: up to `size` bytes, waiting at most `timeout` (forever if None)."""
        if not self.is_open:
            raise PortNotOpenError()
        timeout = self._timeout
        with self._cond:
            now = self._arrive()
            deadline = None if timeout is None else now + timeout
            while len(self._rx) < size and timeout != 0:
                wake = deadline
                if self._future:
                    due = self._future[0][0]
                    wake = due if wake is None else min(wake, due)
                if deadline is not None and now >= deadline:
                    break
                self._cond.wait(None if wake is None else wake - now)
                now = self._arrive()
            data = bytes(self._rx[:size])
            del self._rx[:size]
        return data

    @property
    def in_waiting(self) -> int:
        """Bytes readable now."""
        with self._cond:
            self._arrive()
            return len(self._rx)

    def reset_input_buffer(self) -> None:
        """Discard replies that have arrived and not been read (later ones still arrive)."""
        with self._cond:
            self._arrive()
            self._rx.clear()

    def reset_output_buffer(self) -> None:
        """Writes are matched at once, so there is never output to discard."""

    def close(self) -> None:
        """Close; a strict port raises the mismatch, or ReplayUnconsumed, here."""
        if not self.is_open:
            return
        self.is_open = False
        if not self.strict:
            return
        if self.failure is not None:
            raise self.failure
        with self._cond:
            self._arrive()
            unread = len(self._rx) + sum(len(d) for _, d in self._future)
        problems = [p for p in (self.replayer.unconsumed(),
                                f"{unread} bytes of recorded replies not read" if unread else None)
                    if p]
        if problems:
            raise ReplayUnconsumed(f"strict replay of {self.port}: " + "; ".join(problems))


# -- a pty server -----------------------------------------------------------------------------

def serve(fd: int, replayer: Replayer, *, realtime: bool = False, stop_fd: int | None = None,
          clock: Callable[[], float] = time.monotonic) -> None:
    """Serve recorded replies on a pty master `fd` until `stop_fd` is readable.

    Raises ReplayMismatch when the client on the other side departs from the recording.
    """
    future: deque[tuple[float, bytes]] = deque()

    def schedule(releases: list[tuple[int, bytes]]) -> None:
        now = clock()
        for delay_ns, data in releases:
            future.append((now + delay_ns / 1e9 if realtime else now, data))

    poller = select.poll()
    poller.register(fd, select.POLLIN)
    if stop_fd is not None:
        poller.register(stop_fd, select.POLLIN)
    schedule(replayer.opening)
    while True:
        now = clock()
        while future and future[0][0] <= now:
            _write_all(fd, future.popleft()[1])
        wait_ms = None if not future else max(1, int((future[0][0] - now) * 1000 + 0.999))
        for ready, events in poller.poll(wait_ms):
            if ready == stop_fd:
                return
            if events & (select.POLLERR | select.POLLNVAL):
                raise OSError(f"pty {fd} failed (poll events 0x{events:x})")
            if events & (select.POLLIN | select.POLLHUP):
                schedule(replayer.feed(os.read(fd, 4096)))


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view):]


# -- a listing, for people ----------------------------------------------------------------------

def listing(reader: CaptureReader, *, hexdump: bool = False) -> Iterator[str]:
    """The capture as decoded, timestamped lines: one per packet, requests paired with replies."""
    meta = " ".join(f"{k}={v}" for k, v in reader.header.meta.items())
    yield f"# {reader.path}: DXLCAP {reader.header.version}{' ' + meta if meta else ''}"
    yield f"# {'record':>6} {'t (s)':>11}  dir  bytes  decoded"
    requests = PacketParser(status=False)
    replies = PacketParser(status=True)
    waiting: list[tuple[int, int | None, int]] = []
    last = None
    counts = {Direction.TX: 0, Direction.RX: 0}
    volume = {Direction.TX: 0, Direction.RX: 0}
    t_ns = 0

    def end_of_replies() -> Iterator[str]:
        for item in replies.flush():
            yield f"{'':29}      {_describe_item(item, True)}"
        if waiting:
            silent = [device_id for device_id, _, _ in waiting]
            yield f"{'':29}      no reply from {'id' if len(silent) == 1 else 'ids'} {_ids(silent)}"
        waiting.clear()

    for index, record in enumerate(reader):
        d = record.direction
        counts[d] += 1
        volume[d] += len(record.data)
        t_ns = record.t_ns
        if d is Direction.TX and last is Direction.RX:
            yield from end_of_replies()
        last = d
        if d is Direction.TX:
            items = requests.feed(record.data)
            words = []
            for item in items:
                words.append(_describe_item(item, False))
                if isinstance(item, Packet):
                    waiting += expected_replies(item)
        else:
            items = replies.feed(record.data)
            words = []
            for item in items:
                k = next((k for k, w in enumerate(waiting) if w[0] == item.id), None)
                address = waiting.pop(k)[1] if k is not None else None
                words.append(describe_status(item, address) if isinstance(item, Packet)
                             else _describe_item(item, True))
        lead = f"  {index:>6} {record.t_ns / 1e9:>11.6f}  {d.name}  {len(record.data):>5}"
        yield f"{lead}  {words[0] if words else '(part of a packet)'}"
        for word in words[1:]:
            yield f"{'':29}      {word}"
        if hexdump:
            for k in range(0, len(record.data), 16):
                yield f"{'':29}      | {record.data[k:k + 16].hex(' ')}"
    if last is Direction.RX:
        yield from end_of_replies()
    for item in requests.flush():
        yield f"{'':29}      {_describe_item(item, False)}"
    yield (f"# {counts[Direction.TX] + counts[Direction.RX]} records over {t_ns / 1e9:.6f} s: "
           f"TX {counts[Direction.TX]} records {volume[Direction.TX]} bytes, "
           f"RX {counts[Direction.RX]} records {volume[Direction.RX]} bytes")
    if reader.damage is not None:
        dmg = reader.damage
        yield (f"# stopped at byte {dmg.offset} after {dmg.records} whole records: {dmg.reason}")
