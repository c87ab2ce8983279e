"""Status error bits of protocol 1.0, and the error raised for a packet that cannot be built."""

from __future__ import annotations

from enum import IntFlag


class StatusError(IntFlag):
    """The error byte of a status packet (bit 7 is always 0)."""

    INPUT_VOLTAGE = 0x01  # supply outside the min/max voltage limits
    ANGLE_LIMIT = 0x02    # goal position outside the CW/CCW angle limits
    OVERHEATING = 0x04    # internal temperature above the limit
    RANGE = 0x08          # a value out of its range
    CHECKSUM = 0x10       # the instruction packet's checksum was wrong
    OVERLOAD = 0x20       # the load cannot be held with the set torque
    INSTRUCTION = 0x40    # undefined instruction, or ACTION without REG_WRITE

    def describe(self) -> str:
        """Names of the bits set, e.g. 'OVERLOAD|OVERHEATING', or 'none'."""
        names = [bit.name for bit in StatusError if bit in self]
        return "|".join(n for n in names if n) or "none"


class PacketError(ValueError):
    """An instruction packet that protocol 1.0 cannot carry (bad ID, too long, empty)."""
