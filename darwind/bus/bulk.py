"""BULK_READ built once, decoded every cycle into a per-device result updated in place.

`BulkRead` precomputes everything a cycle needs: the request frame, the LEN each device must
answer with (the parser's ``expect`` hint), the total reply length and the offset at which each
device's status packet must start when every device answers (replies chain in request order).

Decoding has two paths. The fast path checks that chain at its expected offsets in the one buffer
the port returned: one precompiled struct call splits it into every device's header, error byte,
data and checksum; the headers (FF FF ID LEN) are compared as one tuple, bit 7 of the error bytes
with one max(), and each checksum as a sum over that device's data. Anything off (a missing
device, noise, a corrupt byte) falls back to the general `protocol.packet.PacketParser`, whose
packets are attributed by ID; a corrupt record is attributed to the device whose ID it carries
or, when that ID is not one asked for (the ID byte itself was hit), to the next device in the
chain after the last good packet.

Measured on the development machine (darwind bench bus): the fast path decodes the DARwIn-OP's
23-device reply in about 6-8 µs; the general parser alone takes about 20 µs for the same bytes.
"""

from __future__ import annotations

import operator
import struct
from dataclasses import dataclass
from enum import Enum
from typing import Iterable, Literal, Mapping, Sequence

from protocol.errors import StatusError
from protocol.instructions import bulk_read
from protocol.packet import Corrupt, Packet, PacketParser


class Fault(Enum):
    """Why a device has no data this cycle; falsy, so ``if data:`` means "got bytes"."""

    NO_ANSWER = "no answer"
    CORRUPT = "corrupt"

    def __bool__(self) -> Literal[False]:   # so a checker narrows ``if data:`` to bytes
        return False


NO_ANSWER = Fault.NO_ANSWER
CORRUPT = Fault.CORRUPT

# One StatusError per possible error byte, so the hot path indexes instead of constructing flags.
ERROR_FLAGS: tuple[StatusError, ...] = tuple(StatusError(code) for code in range(0x80))
NO_ERROR = ERROR_FLAGS[0]


@dataclass(slots=True, eq=False)
class BulkResult:
    """Per-device outcome of one BULK_READ, in request order; overwritten by the next read.

    ``data[k]`` is the bytes device ``ids[k]`` returned, or NO_ANSWER, or CORRUPT;
    ``errors[k]`` is its status error byte (NO_ERROR when it gave no valid packet).
    ``answered == len(ids)`` and ``worst == 0`` together mean a clean read: everyone answered,
    no error bits, so a reader can skip looking at each device.
    """

    ids: tuple[int, ...]
    index: Mapping[int, int]
    data: list[bytes | Fault]
    errors: list[StatusError]
    answered: int = 0     # devices with valid data this cycle
    worst: int = 0        # the largest error byte among them (0: no error bits)
    waited: float = 0.0   # seconds from sending the request to the end of reception
    done_at: float = 0.0  # monotonic time reception ended (the last byte, or the chain lost)

    def __getitem__(self, device_id: int) -> bytes | Fault:
        """The data (or Fault) of one device, by ID."""
        return self.data[self.index[device_id]]

    def error(self, device_id: int) -> StatusError:
        """The status error bits of one device, by ID."""
        return self.errors[self.index[device_id]]

    @property
    def complete(self) -> bool:
        """Every device answered with a valid packet."""
        return self.answered == len(self.ids)

    def faults(self) -> dict[int, Fault]:
        """The devices without data this cycle and why (for logs and telemetry, not hot path)."""
        return {i: d for i, d in zip(self.ids, self.data) if isinstance(d, Fault)}

    def clear(self) -> None:
        """Mark every device NO_ANSWER (the state before any reply is decoded)."""
        n = len(self.ids)
        self.data[:] = [NO_ANSWER] * n
        self.errors[:] = [NO_ERROR] * n
        self.answered = 0
        self.worst = 0


class BulkRead:
    """A BULK_READ request for fixed (id, address, length) entries, built once and reused.

    The result keeps the order of `entries`; the order of the chain on the wire may change:
    with ``demote_silent`` (the default) a device that gave no answer is moved to the end of
    the chain after the read, because on the bus every device listed after a silent one waits
    for it and never answers (docs/hardware.md, "The bulk-read chain"; NUbots' driver does the
    same). A dead servo then costs the others one cycle, not every cycle. Only the first silent
    device in the chain moves each time, so several silent devices take turns at the head of
    the tail and one that comes back is heard again within as many cycles as there are silent.

    ``lead`` names a device that is always first in the chain and never moves: the CM-730,
    whose firmware answers at once only when it is listed first (listed after a device that
    stays silent it answers nothing and ignores the bus for 100 ms; docs/hardware.md). The
    reordering applies to the devices after it; a silent lead moves nobody, since every device
    after it is stalled alike.
    """

    __slots__ = ("entries", "ids", "index", "expect", "reply_length", "result", "demote_silent",
                 "lead", "order", "frame", "owner", "counters", "slot_ends", "_chain", "_headers",
                 "_sums", "_to_result", "_position", "_no_errors", "_parser")

    def __init__(self, entries: Iterable[tuple[int, int, int]], *,
                 demote_silent: bool = True, lead: int | None = None) -> None:
        self.entries: tuple[tuple[int, int, int], ...] = tuple(
            (int(i), int(a), int(n)) for i, a, n in entries)
        bulk_read(self.entries)  # checks IDs, spans, duplicates and emptiness before anything
        self.ids: tuple[int, ...] = tuple(i for i, _, _ in self.entries)
        self.index: dict[int, int] = {i: k for k, i in enumerate(self.ids)}
        self.expect: dict[int, int] = {i: n + 2 for i, _, n in self.entries}
        self.reply_length: int = sum(n + 6 for _, _, n in self.entries)
        self.demote_silent = demote_silent
        if lead is not None and lead not in self.index:
            raise ValueError(f"lead device {lead} is not among the entries {list(self.ids)}")
        self.lead = lead
        n = len(self.ids)
        self.result = BulkResult(self.ids, self.index, [NO_ANSWER] * n, [NO_ERROR] * n)
        self._parser = PacketParser(status=True, expect=self.expect)
        self._no_errors = [NO_ERROR] * n
        self.owner: object = None    # the Bus whose DeviceStats `counters` are (one per entry)
        self.counters: tuple = ()
        first = () if lead is None else (self.index[lead],)
        self._build(first + tuple(k for k in range(n) if k not in first))

    def _build(self, order: tuple[int, ...]) -> None:
        """Precompute the frame and the fast-path checks for a chain order (result indices)."""
        chain = [self.entries[k] for k in order]
        self.order = order
        self.frame: bytes = bulk_read(chain)
        # The whole healthy reply as one struct: per device FF FF ID LEN | error | data | checksum.
        self._chain = struct.Struct("<" + "".join(f"4sB{n}sB" for _, _, n in chain))
        self._headers = tuple(bytes((0xFF, 0xFF, i, n + 2)) for i, _, n in chain)
        # sum(data) + error + checksum must come to this, mod 256, for the packet to be valid
        self._sums = tuple((0xFF - i - (n + 2)) & 0xFF for i, _, n in chain)
        self._position = {k: p for p, k in enumerate(order)}   # result index -> chain position
        # Reply bytes owed once each chain position's status packet is complete (the host reads
        # a chain position as lost once its slot has passed with nothing new: Bus.bulk_read).
        ends, total = [], 0
        for _, _, n in chain:
            total += n + 6
            ends.append(total)
        self.slot_ends: tuple[int, ...] = tuple(ends)
        identity = order == tuple(range(len(order)))
        self._to_result = None if identity else operator.itemgetter(
            *(self._position[k] for k in range(len(order))))

    def bind(self, owner: object, counters: tuple) -> None:
        """Count into `counters` (one DeviceStats per entry, in entry order) for bus `owner`."""
        self.owner = owner
        self.counters = counters

    def length_of(self, device_id: int) -> int:
        """Data bytes asked of one device."""
        return self.entries[self.index[device_id]][2]

    def chain_ids(self) -> tuple[int, ...]:
        """The device IDs in the order the frame asks them to answer."""
        return tuple(self.ids[k] for k in self.order)

    def decode_fast(self, buf: bytes) -> int | None:
        """Decode a buffer holding exactly the expected chain into the result.

        Returns None (result untouched) if anything is off, else the largest error byte:
        0 means every device answered without error bits.
        """
        if len(buf) != self.reply_length:
            return None
        fields = self._chain.unpack(buf)
        if fields[0::4] != self._headers:
            return None
        codes = fields[1::4]
        worst = max(codes)
        if worst & 0x80:
            return None
        chunks = fields[2::4]
        for total, code, check, want in zip(map(sum, chunks), codes, fields[3::4], self._sums):
            if (total + code + check) & 0xFF != want:
                return None
        result = self.result
        if self._to_result is not None:
            chunks, codes = self._to_result(chunks), self._to_result(codes)
        result.data[:] = chunks
        result.errors[:] = map(ERROR_FLAGS.__getitem__, codes) if worst else self._no_errors
        result.answered = len(chunks)
        result.worst = worst
        return worst

    def attribute(self, items: Sequence[Packet | Corrupt]) -> int:
        """Fill the result from parsed records in stream order; returns how many were stray."""
        result = self.result
        result.clear()
        data = result.data
        errors = result.errors
        index = self.index
        order = self.order
        position = self._position
        n = len(order)
        cursor = 0   # chain position of the next device after the last good packet
        stray = 0
        answered = 0
        worst = 0
        for item in items:
            k = index.get(item.id)
            if type(item) is Packet:
                if k is None:
                    stray += 1
                elif not data[k]:
                    data[k] = item.params
                    errors[k] = ERROR_FLAGS[item.code]
                    answered += 1
                    worst = max(worst, item.code)
                    cursor = position[k] + 1
            else:
                if k is None or data[k]:
                    if cursor >= n:
                        continue
                    k = order[cursor]
                if not data[k]:
                    data[k] = CORRUPT
        result.answered = answered
        result.worst = worst
        return stray

    def demote(self) -> int | None:
        """Move the first silent device in the chain to its end; its ID, or None if none moved
        (none silent, the first silent one already last, or the lead silent)."""
        data = self.result.data
        fixed = 0 if self.lead is None else 1
        for p, k in enumerate(self.order):
            if data[k] is NO_ANSWER:
                if p < fixed or p == len(self.order) - 1:
                    return None
                self._build(self.order[:p] + self.order[p + 1:] + (k,))
                return self.ids[k]
        return None

    def parser(self) -> PacketParser:
        """The request's parser, emptied, for the general decoding path."""
        self._parser.reset()
        return self._parser

    def __repr__(self) -> str:
        return f"BulkRead({list(self.entries)!r})"
