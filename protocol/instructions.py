"""Builders for every protocol 1.0 instruction, with the argument checks the wire needs.

Each builder returns the complete packet as bytes. `SyncWriteEncoder` is the hot-path form of
SYNC_WRITE for a fixed set of servos: it keeps a template and rewrites only the values.
"""

from __future__ import annotations

import struct
from typing import Iterable, Sequence

from protocol.errors import PacketError
from protocol.packet import BROADCAST_ID, MAX_ID, MAX_PARAMS, Instruction, encode_packet

CONTROL_TABLE_SIZE = 256  # addresses are one byte


def _check_id(device_id: int, what: str = "device ID") -> None:
    if not 0 <= device_id <= MAX_ID:
        raise PacketError(f"{what} {device_id} is out of range 0..{MAX_ID}")


def _check_span(address: int, length: int) -> None:
    if not 0 <= address < CONTROL_TABLE_SIZE:
        raise PacketError(f"address {address} is out of range 0..{CONTROL_TABLE_SIZE - 1}")
    if length < 1:
        raise PacketError(f"length {length} must be at least 1")
    if address + length > CONTROL_TABLE_SIZE:
        raise PacketError(f"address {address} + length {length} runs past the control table "
                          f"(end {CONTROL_TABLE_SIZE})")


def ping(device_id: int) -> bytes:
    """PING: a device answers with an empty status packet, even at status return level 0."""
    _check_id(device_id)
    return encode_packet(device_id, Instruction.PING)


def read(device_id: int, address: int, length: int) -> bytes:
    """READ `length` bytes from `address`; the reply carries them as data."""
    _check_id(device_id)
    _check_span(address, length)
    if length > MAX_PARAMS:
        raise PacketError(f"read length {length} exceeds one status packet ({MAX_PARAMS} bytes)")
    return encode_packet(device_id, Instruction.READ, bytes((address, length)))


def _write(code: Instruction, device_id: int, address: int, data: bytes) -> bytes:
    if device_id != BROADCAST_ID:
        _check_id(device_id)
    if not data:
        raise PacketError("write needs at least one data byte")
    _check_span(address, len(data))
    return encode_packet(device_id, code, bytes((address,)) + bytes(data))


def write(device_id: int, address: int, data: bytes) -> bytes:
    """WRITE `data` at `address` (broadcast allowed: no device replies then)."""
    return _write(Instruction.WRITE, device_id, address, data)


def reg_write(device_id: int, address: int, data: bytes) -> bytes:
    """REG_WRITE: like WRITE, but held until ACTION."""
    return _write(Instruction.REG_WRITE, device_id, address, data)


def action(device_id: int = BROADCAST_ID) -> bytes:
    """ACTION: execute the pending REG_WRITEs (usually broadcast)."""
    if device_id != BROADCAST_ID:
        _check_id(device_id)
    return encode_packet(device_id, Instruction.ACTION)


def reset(device_id: int) -> bytes:
    """RESET: restore factory defaults (ID 1, 57,600 baud on an MX-28). Never broadcast."""
    _check_id(device_id)
    return encode_packet(device_id, Instruction.RESET)


def sync_write(address: int, entries: Sequence[tuple[int, bytes]]) -> bytes:
    """SYNC_WRITE the same-length block at `address` to several devices; nobody replies."""
    if not entries:
        raise PacketError("empty sync write: give at least one (id, data) entry")
    length = len(entries[0][1])
    _check_span(address, length)
    seen: set[int] = set()
    params = bytearray((address, length))
    for device_id, data in entries:
        _check_id(device_id)
        if device_id in seen:
            raise PacketError(f"device ID {device_id} appears twice in one sync write")
        seen.add(device_id)
        if len(data) != length:
            raise PacketError(f"sync write data for ID {device_id} is {len(data)} bytes; "
                              f"every entry must be {length}")
        params.append(device_id)
        params += data
    return encode_packet(BROADCAST_ID, Instruction.SYNC_WRITE, params)


def bulk_read(entries: Iterable[tuple[int, int, int]]) -> bytes:
    """BULK_READ (id, address, length) per device; replies come back chained in this order."""
    params = bytearray((0x00,))
    seen: set[int] = set()
    for device_id, address, length in entries:
        _check_id(device_id)
        _check_span(address, length)
        if device_id in seen:
            raise PacketError(f"device ID {device_id} appears twice in one bulk read; protocol "
                              "1.0 allows one entry per device (read one wider span instead)")
        seen.add(device_id)
        params += bytes((length, device_id, address))
    if not seen:
        raise PacketError("empty bulk read: give at least one (id, address, length) entry")
    return encode_packet(BROADCAST_ID, Instruction.BULK_READ, params)


class SyncWriteEncoder:
    """SYNC_WRITE of little-endian words for a fixed list of IDs, rebuilt in place each call.

    Every 8 ms the daemon writes 20 goal positions: only the values and the checksum change,
    so the frame is a template; encode() packs the values in one struct call, scatters their
    bytes into the template with slice assignments and adds their byte sum to the checksum.
    A value outside 0..65535 raises PacketError instead of wrapping into a wrong position.
    """

    __slots__ = ("ids", "address", "words", "_frame", "_pack", "_slots", "_base_sum")

    def __init__(self, address: int, ids: Sequence[int], words: int = 1) -> None:
        width = 2 * words
        self.ids = tuple(ids)
        self.address = address
        self.words = words
        template = sync_write(address, [(i, bytes(width)) for i in self.ids])
        n = len(self.ids)
        stride = width + 1
        self._frame = bytearray(template)
        self._pack = struct.Struct(f"<{n * words}H").pack
        # byte j of every servo's data block <- every width-th byte of the packed values
        self._slots = tuple((slice(8 + j, 8 + j + stride * n, stride), slice(j, None, width))
                            for j in range(width))
        self._base_sum = sum(template[2:-1])

    def encode(self, values: Sequence[int]) -> bytes:
        """The frame for `values` (one int 0..65535 per ID and word, in ID order)."""
        try:
            packed = self._pack(*values)
        except struct.error as exc:
            raise PacketError(f"sync write values: {exc}; give {len(self.ids) * self.words} "
                              "ints in 0..65535, one per ID and word") from None
        frame = self._frame
        for dst, src in self._slots:
            frame[dst] = packed[src]
        frame[-1] = ~(self._base_sum + sum(packed)) & 0xFF
        return bytes(frame)
