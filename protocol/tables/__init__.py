"""Control tables as data: the single source of register facts for the daemon and the simulator.

A `Register` says where a value lives (address, size), who may write it, its documented default
and write range, and how its raw value maps to a physical unit (``value * scale`` in ``unit``).
Facts and sources: docs/robot.md, Control tables.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator


@dataclass(frozen=True, slots=True)
class Register:
    """One control-table entry."""

    name: str
    address: int
    size: int               # bytes, little-endian
    access: str             # "R" or "RW"
    default: int | None = None
    min: int = 0
    max: int | None = None  # None: the full range of `size` bytes
    unit: str = ""
    scale: float = 1.0      # physical = raw * scale
    eeprom: bool = False    # EEPROM area: survives power-off; locked by Lock=1
    doc: str = ""

    @property
    def writable(self) -> bool:
        return self.access == "RW"

    @property
    def default_value(self) -> int:
        """The documented default, for a register that has one (ValueError otherwise)."""
        if self.default is None:
            raise ValueError(f"register {self.name} has no documented default")
        return self.default

    @property
    def limit(self) -> int:
        """Largest raw value allowed in a write."""
        return self.max if self.max is not None else (1 << (8 * self.size)) - 1

    def encode(self, value: int) -> bytes:
        """Raw value as the bytes a WRITE carries."""
        return int(value).to_bytes(self.size, "little")


class ControlTable:
    """The registers of one device model, looked up by name or address."""

    def __init__(self, name: str, model_number: int, registers: tuple[Register, ...],
                 size: int) -> None:
        self.name = name
        self.model_number = model_number
        self.registers = registers
        self.size = size  # bytes of memory the device exposes (0..size-1)
        self._by_name = {r.name: r for r in registers}
        self._by_address = {r.address: r for r in registers}
        if len(self._by_name) != len(registers) or len(self._by_address) != len(registers):
            raise ValueError(f"{name}: duplicate register name or address")
        for r in registers:
            if r.address + r.size > size:
                raise ValueError(f"{name}: {r.name} runs past the table end {size}")

    def __getitem__(self, name: str) -> Register:
        try:
            return self._by_name[name]
        except KeyError:
            raise KeyError(f"{self.name} has no register {name!r}; known: "
                           f"{', '.join(self._by_name)}") from None

    def __contains__(self, name: str) -> bool:
        return name in self._by_name

    def __iter__(self) -> Iterator[Register]:
        return iter(self.registers)

    def at(self, address: int) -> Register | None:
        """The register that starts at `address`, if any."""
        return self._by_address.get(address)

    def covering(self, address: int) -> Register | None:
        """The register whose bytes include `address`, if any."""
        for r in self.registers:
            if r.address <= address < r.address + r.size:
                return r
        return None

    def defaults(self) -> bytearray:
        """A memory image holding every documented default (0 elsewhere)."""
        image = bytearray(self.size)
        for r in self.registers:
            if r.default is not None:
                image[r.address:r.address + r.size] = r.encode(r.default)
        return image

    def __repr__(self) -> str:
        return (f"ControlTable({self.name!r}, model={self.model_number}, "
                f"{len(self.registers)} registers)")
