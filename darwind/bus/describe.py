"""Dynamixel traffic in words, for people: packets, register values, where two requests differ.

Registers are named from the control table of the device an ID belongs to on a DARwIn-OP bus
(the CM-730, the two foot boards, an MX-28 otherwise). `darwind replay`'s listing and a
replay's mismatch report are written with these.
"""

from __future__ import annotations

from protocol import Corrupt, Instruction, Packet, PacketParser, StatusError
from protocol.packet import BROADCAST_ID
from protocol.tables import ControlTable, cm730, fsr
from protocol.tables.mx28 import MX28

CONTEXT = 8  # bytes of context shown either side of a difference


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
            if i == len(data) or reg is None:   # (reg is not None whenever i < len(data))
                break
            parts.append(f"{reg.name}={int.from_bytes(data[i:i + reg.size], 'little')}")
            i += reg.size
        else:
            if raw_from is None:
                raw_from = i
            i += 1
    return " ".join(parts)


def id_list(ids: list[int]) -> str:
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
                f"to {len(ids)} {noun}: {id_list(ids)}")
    if name == "BULK_READ" and len(p) >= 4 and (len(p) - 1) % 3 == 0:
        groups: list[tuple[int, int, list[int]]] = []
        for k in range(1, len(p), 3):
            length, device_id, address = p[k], p[k + 1], p[k + 2]
            if groups and groups[-1][:2] == (address, length):
                groups[-1][2].append(device_id)
            else:
                groups.append((address, length, [device_id]))
        parts = [f"{id_list(ids)} addr {a} len {n}{_register_span(table_for(ids[0]), a, n)}"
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


def describe_item(item: Packet | Corrupt, status: bool) -> str:
    """One parsed item in words: a status (if `status`) or instruction packet, or what is wrong
    with a corrupt or incomplete one."""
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
    return "; ".join(describe_item(item, status) for item in items)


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
                f"{decode_values(table, address, mine)}, "
                f"got {decode_values(table, address, theirs)}")
    if code in (Instruction.WRITE, Instruction.REG_WRITE) and p >= 1 and params:
        table = table_for(expected[2])
        reg = table.covering(params[0] + p - 1)
        name = reg.name if reg else f"address {params[0] + p - 1}"
        return (f"{Instruction(code).name} data ({name}): expected "
                f"{decode_values(table, params[0], params[1:])}, "
                f"got {decode_values(table, got[5], got[6:-1])}")
    if code == Instruction.BULK_READ and p >= 1:
        k, j = divmod(p - 1, 3)
        entry_id = params[1 + 3 * k + 1] if 1 + 3 * k + 1 < len(params) else None
        return (f"BULK_READ entry {k} (id {entry_id}): {('length', 'ID', 'address')[j]} "
                f"expected {expected[offset]}, got {got[offset]}")
    names: tuple[str, ...] = ("address", "length") if code == Instruction.READ else ()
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
