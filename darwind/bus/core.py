"""The transaction layer: PING, READ, WRITE, SYNC_WRITE and BULK_READ over a pyserial-like port.

The port is anything with ``write``, ``read``, ``reset_input_buffer``, ``timeout``, ``baudrate``
and ``in_waiting``: serial.Serial, a `serial_for_url` result (the simulated bus), the capturing
wrapper or the replay port. The bus moves bytes through a link made for its port
(darwind.bus.link): a plain posix serial.Serial through its file descriptor, one system call per
frame and per reply set, anything else through its own methods.

Waiting. Every transaction has a deadline computed from what it puts on the wire::

    deadline = tx_end + rx_bytes * bits_per_byte / baud + replies * return_delay + latency
    tx_end   = max(now, end of bytes still in flight) + tx_bytes * bits_per_byte / baud

``latency`` is the USB margin (FTDI latency timer, host polling, the CM-730's forwarding);
``return_delay`` is each reply's device delay: its Return Delay Time (0 on a configured
DARwIn-OP) plus its turnaround. Bytes still in flight are the SYNC_WRITEs sent just before: the
bulk read's request queues behind them. The reader blocks in the kernel (``select``, or the
port's read) for at most the time left, never spinning, and returns as soon as every reply is
in, or once all the expected bytes have arrived (a corrupt reply costs no extra wait), or at the
deadline. A bulk read has a deadline per chain position (`Bus._receive_chain`): on the bus the
devices listed after a silent one never answer, so once a device's slot has passed with nothing
of its packet in, the rest of the chain is known lost and the wait ends there. A lost reply
costs its own slot plus the margin, never the whole read. On a tty a bulk read first sleeps
until its replies should be in (their wire time plus ``settle``), so that one read finds them all
(see `Bus._settle`). (The request then moves the silent device to the end of its chain, so the
devices after it lose one cycle: see BulkRead.)

Faults. A bulk read never raises for a device: its result says NO_ANSWER or CORRUPT per device.
Unicast transactions raise DeviceTimeout, DeviceCorrupt or DeviceRefused. Port failures raise
PortGone (the device node vanished: reopen, and assign the new port to `Bus.port` to keep the
counters) or BusError; either way the lock is released, the next transaction starts by
discarding stale input, and it works if the port does.

A reply later than its deadline (Return Delay Time not set to 0 on the devices while the bus
assumes it, a margin too small for the USB adapter) can arrive during the next transaction,
where its ID decides what it is taken for; size ``latency`` and ``return_delay`` for the real
adapter, and watch the timeout counters.

One file of ~500 lines because it is one object: unicast transactions, write-only frames and the
bulk read share the port, its lock, the deadlines and the counters. The parts that stand apart
are modules of their own: the request and its result (bulk), the port's I/O (link), the errors,
opening the port (port).
"""

from __future__ import annotations

import bisect
import logging
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Sequence

from darwind.bus.bulk import CORRUPT, ERROR_FLAGS, NO_ERROR, BulkRead, BulkResult
from darwind.bus.errors import (BusError, DeviceCorrupt, DeviceRefused, DeviceTimeout,
                                classify_port_error)
from darwind.bus.link import link_for
from protocol import instructions
from protocol.errors import StatusError
from protocol.packet import BITS_PER_BYTE, BROADCAST_ID, Corrupt, Packet, PacketParser

# USB margin: with the FTDI latency timer at 1 ms the last reply bytes reach the host within
# about 1 ms of leaving the bus, plus up to 1 ms of host polling per direction. 3 ms keeps a bulk
# read with a silent device (286 wire bytes + 3 ms = 5.9 ms) inside the 8 ms cycle.
DEFAULT_LATENCY = 0.003
# How long after a bulk read's replies have left the wire the bus first looks for them (on a
# port the kernel fills while the process sleeps): the FTDI latency timer at its required 1 ms
# holds the tail of a reply that long, and the simulator delivers each reply only once its own
# process has run. Looking any earlier finds the read short nearly every cycle, and the rest
# costs a second wake-up. Capped at `latency`: never later than the deadline.
DEFAULT_SETTLE = 0.001
STATUS_RETURN_LEVEL_ADDRESS = 16   # the same address on the MX-28, CM-730 and FSR boards
# Error bits meaning "the instruction was not carried out" (the rest report a condition).
NOT_DONE = StatusError.RANGE | StatusError.INSTRUCTION | StatusError.CHECKSUM
# Each error bit with its name (every one is named).
_BITS: tuple[tuple[StatusError, str], ...] = tuple((b, b.name) for b in StatusError if b.name)

log = logging.getLogger(__name__)


def _error_bit_counts() -> dict[str, int]:
    return {name: 0 for _, name in _BITS}


@dataclass(slots=True)
class DeviceStats:
    """What one device has done on this bus: answers, timeouts, corrupt replies, error bits."""

    id: int
    answers: int = 0           # valid status packets received
    timeouts: int = 0          # transactions (or bulk-read slots) with no bytes from it
    corrupt: int = 0           # replies that failed the checks
    error_bits: dict[str, int] = field(default_factory=_error_bit_counts)  # packets with each bit
    last_error: StatusError = NO_ERROR

    def count_error(self, code: int) -> None:
        """Count the bits of a non-zero error byte."""
        self.last_error = ERROR_FLAGS[code]
        bits = self.error_bits
        for bit, name in _BITS:
            if code & bit:
                bits[name] += 1


@dataclass(slots=True)
class BusStats:
    """Bus-wide counters."""

    transactions: int = 0      # unicast transactions and bulk reads started
    frames_sent: int = 0       # write-only frames (SYNC_WRITE, broadcast, no-reply writes)
    stray: int = 0             # valid packets from IDs nobody asked
    port_errors: int = 0       # exceptions raised by the port
    demotions: int = 0         # silent devices moved to the end of a bulk-read chain
    tx_bytes: int = 0          # bytes written to the port
    rx_bytes: int = 0          # bytes read from the port


@dataclass(frozen=True, slots=True)
class Reply:
    """A unicast status packet: who answered, its error bits and its data."""

    id: int
    error: StatusError
    data: bytes = b""


class Bus:
    """Transactions over one pyserial-like port, one at a time (a lock), counted per device."""

    def __init__(self, port: Any, *, latency: float = DEFAULT_LATENCY, return_delay: float = 0.0,
                 bits_per_byte: int = BITS_PER_BYTE, status_return_level: int = 2,
                 retries: int = 0, settle: float = DEFAULT_SETTLE) -> None:
        if latency < 0 or return_delay < 0 or settle < 0:
            raise ValueError(f"latency {latency} s, return_delay {return_delay} s and settle "
                             f"{settle} s must be >= 0")
        if status_return_level not in (0, 1, 2):
            raise ValueError(f"status return level {status_return_level} must be 0, 1 or 2")
        if retries < 0:
            raise ValueError(f"retries {retries} must be >= 0")
        self.port = port      # through the property: picks the link for the port
        self.latency = latency
        self.settle = settle
        self.return_delay = return_delay
        self.bits_per_byte = bits_per_byte
        self.retries = retries
        self.default_status_return_level = status_return_level
        self.status_return_levels: dict[int, int] = {}
        self.stats: dict[int, DeviceStats] = {}   # by device ID, the live counters
        self.totals = BusStats()
        self._lock = threading.Lock()
        self._tx_idle_at = 0.0   # monotonic time when the bytes written so far leave the wire

    @property
    def port(self) -> Any:
        """The port; assigning a new one (after a reopen) keeps the counters."""
        return self._port

    @port.setter
    def port(self, port: Any) -> None:
        self._port = port
        self._link = link_for(port)

    # ---- timing -------------------------------------------------------------------------------

    def byte_time(self) -> float:
        """Seconds one byte takes on the wire at the port's baud rate."""
        return self.bits_per_byte / self._port.baudrate

    def timeout_for(self, tx_bytes: int, rx_bytes: int, replies: int = 1) -> float:
        """The wait a transaction gets on an idle bus: wire time both ways plus the margins."""
        return ((tx_bytes + rx_bytes) * self.bits_per_byte / self._port.baudrate
                + replies * self.return_delay + self.latency)

    def _deadline(self, now: float, tx_bytes: int, rx_bytes: int, replies: int) -> float:
        """The transaction's timeout counted from when its request can start on the wire."""
        start = max(now, self._tx_idle_at)
        self._tx_idle_at = start + tx_bytes * self.bits_per_byte / self._port.baudrate
        return start + self.timeout_for(tx_bytes, rx_bytes, replies)

    # ---- counters and configuration ----------------------------------------------------------

    def device_stats(self, device_id: int) -> DeviceStats:
        """The counters of one device (created on first use)."""
        stats = self.stats.get(device_id)
        if stats is None:
            stats = self.stats[device_id] = DeviceStats(device_id)
        return stats

    def status_return_level(self, device_id: int) -> int:
        """The status return level the bus assumes for a device (0: PING only, 1: +READ, 2: all)."""
        return self.status_return_levels.get(device_id, self.default_status_return_level)

    def set_status_return_level(self, device_id: int, level: int) -> None:
        """Tell the bus a device's status return level (written through `write` it is tracked)."""
        if level not in (0, 1, 2):
            raise ValueError(f"status return level {level} must be 0, 1 or 2")
        self.status_return_levels[device_id] = level

    # ---- unicast transactions ----------------------------------------------------------------

    def ping(self, device_id: int) -> Reply:
        """PING a device (it answers at every status return level); DeviceTimeout if silent."""
        return self._unicast(device_id, instructions.ping(device_id), 0, "PING")

    def read(self, device_id: int, address: int, length: int) -> Reply:
        """READ `length` bytes at `address`; the Reply carries them and the error bits."""
        frame = instructions.read(device_id, address, length)
        if self.status_return_level(device_id) == 0:
            raise BusError(f"device {device_id} has status return level 0: it answers PING only, "
                           f"so READ cannot work; write 1 or 2 at address "
                           f"{STATUS_RETURN_LEVEL_ADDRESS} first")
        return self._unicast(device_id, frame, length, f"READ {length} B at {address}")

    def write(self, device_id: int, address: int, data: bytes | bytearray | Sequence[int]
              ) -> Reply | None:
        """WRITE `data` at `address`; the Reply, or None when no status packet comes back.

        No reply comes for a broadcast, or below status return level 2. A write that changes the
        status return level is tracked, and waits for a reply only if both levels are 2. A reply
        saying the write was not done (RANGE, INSTRUCTION or CHECKSUM) raises DeviceRefused;
        condition bits (OVERLOAD, OVERHEATING, ...) come back in the Reply: the write happened.
        """
        data = bytes(data)
        frame = instructions.write(device_id, address, data)
        new_level = None
        if address <= STATUS_RETURN_LEVEL_ADDRESS < address + len(data):
            new_level = data[STATUS_RETURN_LEVEL_ADDRESS - address]
            if new_level not in (0, 1, 2):
                raise BusError(f"status return level {new_level} written to device {device_id} "
                               "must be 0, 1 or 2")
        if device_id == BROADCAST_ID:
            self.send(frame)
            if new_level is not None:
                self.status_return_levels.clear()
                self.default_status_return_level = new_level
            return None
        old_level = self.status_return_level(device_id)
        if new_level is not None:
            self.status_return_levels[device_id] = new_level
        if old_level < 2 or (new_level is not None and new_level < 2):
            self.send(frame)
            return None
        return self._unicast(device_id, frame, 0, f"WRITE {len(data)} B at {address}", NOT_DONE)

    def _unicast(self, device_id: int, frame: bytes, length: int, what: str,
                 refused: int = 0) -> Reply:
        """Run a transaction, retrying timeouts, corrupt replies and CHECKSUM refusals."""
        attempt = 0
        while True:
            try:
                reply = self._transact(device_id, frame, length, what)
                if reply.error & refused:
                    raise DeviceRefused(device_id, what, reply.error)
                return reply
            except (DeviceTimeout, DeviceCorrupt, DeviceRefused) as exc:
                if attempt >= self.retries or (isinstance(exc, DeviceRefused)
                                               and not exc.error & StatusError.CHECKSUM):
                    raise
                attempt += 1

    def _transact(self, device_id: int, frame: bytes, length: int, what: str) -> Reply:
        expected = length + 6
        stats = self.device_stats(device_id)
        with self._lock:
            self.totals.transactions += 1
            link = self._link
            try:
                link.discard_input()
                self._write(frame)
                # The deadline runs from when the frame was handed over, so being preempted
                # between computing it and writing cannot eat the reply's time.
                start = time.monotonic()
                deadline = self._deadline(start, len(frame), expected, 1)
                buf = link.read(expected, max(0.0, deadline - time.monotonic()))
                self.totals.rx_bytes += len(buf)
                if (len(buf) == expected and buf[0] == 0xFF and buf[1] == 0xFF
                        and buf[2] == device_id and buf[3] == length + 2
                        and not buf[4] & 0x80 and sum(buf[2:]) & 0xFF == 0xFF):
                    stats.answers += 1
                    if buf[4]:
                        stats.count_error(buf[4])
                    return Reply(device_id, ERROR_FLAGS[buf[4]], buf[5:-1])
                parser = PacketParser(status=True, expect={device_id: length + 2})
                items, raw = self._collect(parser, buf, (device_id,), expected, deadline)
            except OSError as exc:
                raise self._port_failed(exc, what, device_id) from exc
            waited = time.monotonic() - start
            packet = None
            for item in items:
                if type(item) is Packet:
                    if item.id != device_id:
                        self.totals.stray += 1
                    elif packet is None:
                        packet = item
            if packet is not None:
                stats.answers += 1
                if packet.code:
                    stats.count_error(packet.code)
                return Reply(device_id, ERROR_FLAGS[packet.code], packet.params)
            if not raw:
                stats.timeouts += 1
                raise DeviceTimeout(device_id, what, waited, expected, 0, self._port.baudrate)
            refusal = next((p for p in PacketParser(status=True).feed(raw)
                            if p.id == device_id and type(p) is Packet and not p.params
                            and p.code), None)
            if refusal is not None:
                stats.answers += 1
                stats.count_error(refusal.code)
                raise DeviceRefused(device_id, what, ERROR_FLAGS[refusal.code])
            stats.corrupt += 1
        bad = next((p for p in items if type(p) is Corrupt), None)
        if bad is None:
            others = sorted({p.id for p in items})
            raise DeviceCorrupt(device_id, what, bytes(raw),
                                f"only packets from other IDs {others} came back")
        raise DeviceCorrupt(device_id, what, bad.raw, bad.reason)

    def _collect(self, parser: PacketParser, buf: bytes, ids: Sequence[int], expected: int,
                 deadline: float) -> tuple[list[Packet | Corrupt], bytearray]:
        """Parse `buf` and read on until every ID is accounted for, or the deadline.

        An ID is accounted for by a valid packet or a corrupt one carrying its ID. Once every
        expected byte is in and nothing is half-parsed, corrupt records with an ID nobody asked
        but a LEN one of the missing devices owes (its ID byte was hit) account for as many of
        them: nothing more is coming for them. Noise, or a late packet of an earlier
        transaction, does not end the wait early: a device not yet seen may still be on its way.
        Returns the records and every byte received.
        """
        link = self._link
        expect = parser.expect
        raw = bytearray(buf)
        need = set(ids)
        owed = {expect[i] for i in ids}
        unknown = 0
        items: list[Packet | Corrupt] = []
        new = parser.feed(buf)
        while True:
            for item in new:
                if item.id in need:
                    need.discard(item.id)
                elif (type(item) is Corrupt and item.id not in expect and len(item.raw) > 3
                        and item.raw[3] in owed):
                    unknown += 1
            items += new
            if not need or (len(raw) >= expected and not parser.pending and len(need) <= unknown):
                break
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                break
            chunk = link.read(max(expected - len(raw), link.in_waiting, 1), remaining)
            if not chunk:
                break      # the port's timeout ran out: a pyserial read only returns short then
            raw += chunk
            self.totals.rx_bytes += len(chunk)
            new = parser.feed(chunk)
        items += parser.flush()
        return items, raw

    def _receive_chain(self, request: BulkRead, deadline: float) -> bytes:
        """A bulk read's replies, read until all are in or the chain is known to be lost.

        Chain position k's status packet must be complete by its slot deadline: the request's
        end on the wire, the first k + 1 packets' wire time, k + 1 device delays and the USB
        latency margin. On the bus every device waits for the one listed before it, so once a
        slot deadline has passed with not one byte of that device's packet in, and nothing
        more comes for half the margin (bytes reach the host in bursts: the FTDI latency timer,
        a busy host), it sent nothing and nobody after it will answer: the wait ends there
        instead of at the last slot's deadline (`deadline`). A packet that came in only in
        part (bytes lost on the way) does not end the wait, the devices after it did send; nor
        does silence before the first byte, which a late chain and a lost one share.
        """
        link = self._link
        total = request.reply_length
        ends = request.slot_ends
        per_byte = self.bits_per_byte / self._port.baudrate
        gap = self.latency / 2
        # the last slot's deadline is `deadline`; slot k's is earlier by the bytes and device
        # delays of the slots after it
        last = len(ends) - 1
        self._settle(deadline)
        buf = b""
        while len(buf) < total:
            now = time.monotonic()
            if now >= deadline:   # woken late (a busy CPU): what came meanwhile still counts
                buf += link.read(total - len(buf), 0.0)
                break
            got = len(buf)
            k = bisect.bisect_right(ends, got)         # the first packet not complete
            if got > (ends[k - 1] if k else 0) and k < last:
                k += 1                                 # it came in part: the next one decides
            slot = deadline - (total - ends[k]) * per_byte - (last - k) * self.return_delay
            passed = got and now >= slot
            last_wait = False
            if passed:             # half a margin more for a burst still on its way
                timeout = min(gap, deadline - now)
            elif got or now < slot:
                timeout = slot - now
            else:                  # nothing at all by the first slot: only `deadline` decides
                timeout, last_wait = deadline - now, True
            chunk = link.read(total - got, timeout)
            if chunk:
                buf += chunk
            elif passed or last_wait:
                break                  # its slot (or the deadline) passed in silence: lost
        return buf

    def _settle(self, deadline: float) -> None:
        """Before a long read: sleep until the replies should all be in.

        A bulk read's replies trickle in over ~3 ms; blocking in read() wakes the process for
        every chunk (a dozen wake-ups a cycle on a pty, each costing tens of µs of CPU). On a link
        the kernel fills while the process sleeps (a tty: what the robot has) the bus instead
        sleeps until the wire time plus `settle` has passed, then waits at most the rest of the
        latency margin.
        """
        now = time.monotonic()
        wake = deadline - self.latency + min(self.settle, self.latency)
        if self._link.settles and wake - now > 0.0005:
            time.sleep(wake - now)

    def _port_failed(self, exc: BaseException, what: str, device_id: int | None) -> BusError:
        self.totals.port_errors += 1
        target = "broadcast" if device_id is None else f"device {device_id}"
        return classify_port_error(exc, f"{what} to {target}")

    def _write(self, frame: bytes) -> None:
        n = self._link.write(frame)
        self.totals.tx_bytes += len(frame)
        if n is not None and n != len(frame):
            raise BusError(f"the port took {n} of {len(frame)} bytes")

    # ---- write-only frames ------------------------------------------------------------------

    def send(self, frame: bytes) -> None:
        """Write a precomputed frame that gets no reply (a SYNC_WRITE from SyncWriteEncoder)."""
        with self._lock:
            self.totals.frames_sent += 1
            try:
                now = time.monotonic()
                self._tx_idle_at = (max(now, self._tx_idle_at)
                                    + len(frame) * self.bits_per_byte / self._port.baudrate)
                self._write(frame)
            except OSError as exc:
                raise self._port_failed(exc, "send", None) from exc

    def sync_write(self, address: int, entries: Sequence[tuple[int, bytes]]) -> None:
        """SYNC_WRITE the same-length block at `address` to several devices (no reply)."""
        self.send(instructions.sync_write(address, entries))

    # ---- bulk read ---------------------------------------------------------------------------

    def bulk_read(self, request: BulkRead) -> BulkResult:
        """Run a prebuilt BULK_READ; returns `request.result`, updated in place (copy to keep).

        Each device gets its data, NO_ANSWER or CORRUPT, and its error bits; a corrupt device
        never costs the others theirs, a silent one only for the cycle in which it stalls the
        devices listed after it (it is then moved to the end of the chain, see BulkRead).
        """
        if request.owner is not self:
            request.bind(self, tuple(self.device_stats(i) for i in request.ids))
        result = request.result
        total = request.reply_length
        with self._lock:
            self.totals.transactions += 1
            link = self._link
            try:
                link.discard_input()
                self._write(request.frame)
                start = time.monotonic()
                deadline = self._deadline(start, len(request.frame), total, len(request.ids))
                buf = self._receive_chain(request, deadline)
                self.totals.rx_bytes += len(buf)
                fast = request.decode_fast(buf)
                if fast is None:
                    # all bytes in but something off: the rest of the deadline for stragglers;
                    # short: the chain was found lost (see _receive_chain), wait no more
                    until = deadline if len(buf) >= total else time.monotonic()
                    items, _ = self._collect(request.parser(), buf, request.ids, total, until)
            except OSError as exc:
                result.clear()
                raise self._port_failed(exc, "BULK_READ", None) from exc
            result.done_at = time.monotonic()
            result.waited = result.done_at - start
            if fast is not None:
                if fast:
                    for st, err in zip(request.counters, result.errors):
                        st.answers += 1
                        if err:
                            st.count_error(err)
                else:
                    for st in request.counters:
                        st.answers += 1
                return result
            self.totals.stray += request.attribute(items)
            for st, d, err in zip(request.counters, result.data, result.errors):
                if d:
                    st.answers += 1
                    if err:
                        st.count_error(err)
                elif d is CORRUPT:
                    st.corrupt += 1
                else:
                    st.timeouts += 1
            if request.demote_silent and result.answered < len(request.ids):
                demoted = request.demote()
                if demoted is not None:
                    self.totals.demotions += 1
                    log.debug("BULK_READ: device %d did not answer; moved to the end of the "
                              "chain so the devices after it are heard", demoted)
            return result
