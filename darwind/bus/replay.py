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
around the difference and both decoded as Dynamixel packets (darwind.bus.describe); so does
writing past the last recorded request. The failure is sticky: every later write raises it
again, so a client that catches errors (a bus layer that turns port trouble into a failed
transaction) still cannot run on past it unnoticed, and a strict port raises it again at close.

Replies are served at once by default (a replay of an hour-long capture takes as long as the
client's own work); ``realtime=True`` serves each reply at its recorded delay after the request,
so clients that depend on timing (a reply arriving late, across a timeout) see the same thing;
one `ReplySchedule` decides when, for both servers.
A read with nothing pending blocks until the client's timeout, exactly like pyserial, never
spinning: a recorded silence (a device that did not answer) costs the client its own timeout.

The listing `darwind replay FILE` prints is darwind.bus.listing's.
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

from darwind.bus.capture import CaptureHeader, Damage, Direction, Record, read_capture
from darwind.bus.describe import describe_bytes, field_at, hex_window, packet_at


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


# -- when released replies arrive --------------------------------------------------------------

class ReplySchedule:
    """The replies a Replayer released, in order, each due at once or, ``realtime``, at its
    recorded delay after the request that released it. Both servers (ReplayPort, `serve`) hand
    out replies from one of these. Not thread-safe: ReplayPort calls it under its lock."""

    def __init__(self, *, realtime: bool = False,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.realtime = realtime
        self.clock = clock
        self._due: deque[tuple[float, bytes]] = deque()

    def add(self, releases: list[tuple[int, bytes]]) -> None:
        """Schedule the replies released now, as (delay_ns, data) from Replayer.feed."""
        now = self.clock()
        for delay_ns, data in releases:
            self._due.append((now + delay_ns / 1e9 if self.realtime else now, data))

    def take_due(self, now: float) -> Iterator[bytes]:
        """Each reply due by `now`, in order, taken off the schedule."""
        due = self._due
        while due and due[0][0] <= now:
            yield due.popleft()[1]

    @property
    def next_due(self) -> float | None:
        """When the next reply is due (clock time), or None when none is scheduled."""
        return self._due[0][0] if self._due else None

    @property
    def pending_bytes(self) -> int:
        """Bytes of replies scheduled and not yet taken."""
        return sum(len(data) for _, data in self._due)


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
        self.strict = strict
        self._schedule = ReplySchedule(realtime=realtime, clock=clock)
        self._cond = threading.Condition()
        self._rx = bytearray()
        super().__init__(None, baudrate=baudrate, timeout=timeout)
        self.port = name
        self._schedule.add(self.replayer.opening)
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

    @property
    def realtime(self) -> bool:
        """Whether replies arrive at their recorded delays (else at once)."""
        return self._schedule.realtime

    def _arrive(self) -> float:
        """Move replies that are due into the input buffer; return the clock reading used."""
        now = self._schedule.clock()
        for data in self._schedule.take_due(now):
            self._rx += data
        return now

    def write(self, data: bytes | bytearray | memoryview) -> int:
        """Match `data` against the recording; raises ReplayMismatch where it differs."""
        if not self.is_open:
            raise PortNotOpenError()
        with self._cond:
            self._schedule.add(self.replayer.feed(data))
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
                due = self._schedule.next_due
                if due is not None:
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
            unread = len(self._rx) + self._schedule.pending_bytes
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
    schedule = ReplySchedule(realtime=realtime, clock=clock)
    poller = select.poll()
    poller.register(fd, select.POLLIN)
    if stop_fd is not None:
        poller.register(stop_fd, select.POLLIN)
    schedule.add(replayer.opening)
    while True:
        now = clock()
        for data in schedule.take_due(now):
            _write_all(fd, data)
        due = schedule.next_due
        wait_ms = None if due is None else max(1, int((due - now) * 1000 + 0.999))
        for ready, events in poller.poll(wait_ms):
            if ready == stop_fd:
                return
            if events & (select.POLLERR | select.POLLNVAL):
                raise OSError(f"pty {fd} failed (poll events 0x{events:x})")
            if events & (select.POLLIN | select.POLLHUP):
                schedule.add(replayer.feed(os.read(fd, 4096)))


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view):]


