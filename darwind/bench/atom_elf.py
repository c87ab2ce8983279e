"""Hand-made static i386 Linux executables for the Atom machine: a loop of a known number of
instructions (the clock's calibration) and a spinner (keeps the guest from idling). Their own
module, so that the guest's bench and its walk both use them without importing each other."""

from __future__ import annotations

import struct


def count_loop_elf(n: int) -> bytes:
    """A static i386 Linux executable that runs exactly 2·n + 4 instructions and exits 0."""
    if not 1 <= n < 2**32:
        raise ValueError(f"loop count {n} must be in 1..2^32-1")
    return _elf(b"\xb9" + struct.pack("<I", n)      # mov ecx, n
                + b"\x49"                           # l: dec ecx
                + b"\x75\xfd"                       # jnz l
                + b"\x31\xdb"                       # xor ebx, ebx
                + b"\xb8\x01\x00\x00\x00"           # mov eax, 1 (exit)
                + b"\xcd\x80")                      # int 0x80


def spin_elf() -> bytes:
    """A static i386 Linux executable that spins until killed (``l: jmp l``)."""
    return _elf(b"\xeb\xfe")


def _elf(code: bytes) -> bytes:
    """The smallest static i386 ELF that loads `code` at 0x08048054 and runs it."""
    base, header, phdr = 0x08048000, 52, 32
    size = header + phdr + len(code)
    ident = b"\x7fELF\x01\x01\x01" + bytes(9)   # 32-bit, little-endian, version 1, System V
    elf = ident + struct.pack("<HHIIIIIHHHHHH", 2, 3, 1, base + header + phdr, header, 0, 0,
                              header, phdr, 1, 0, 0, 0)
    elf += struct.pack("<IIIIIIII", 1, 0, base, base, size, size, 5, 0x1000)  # PT_LOAD, R+X
    return elf + code
