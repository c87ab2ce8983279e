"""Capture files: every byte a host wrote to and read from its bus, with when, append-only.

A capture is what `CapturingPort` records around any pyserial-like port and what
`darwind.bus.replay.ReplayPort` serves back. The format (also in docs/capture-format.md):

One header line of ASCII, then records until the end of the file::

    DXLCAP 1 baud=1000000 source=/dev/ttyUSB0\\n      magic, format version, key=value metadata

    offset  size  field
    0       8     t_ns    u64 LE  nanoseconds since the capture started (monotonic clock)
    8       1     dir     u8      0x54 'T' = TX, host to bus; 0x52 'R' = RX, bus to host
    9       2     length  u16 LE  number of data bytes that follow
    11      len   data            the bytes of one write() (TX) or one non-empty read() (RX)

Metadata values are percent-encoded (urllib.parse.quote: space, %, control and non-ASCII
characters), so they hold no space or newline; the line is at most MAX_HEADER bytes. A write
or read longer than 65,535 bytes becomes several records with the same time; readers treat
consecutive records of one direction as one stream.

Each record reaches the operating system in one write() call as soon as it happens, so a crash
of the recording process loses nothing already recorded, and a power cut or a kill mid-write
leaves at most one torn record at the end. `read_capture` stops cleanly at a torn or damaged
record and reports it in `CaptureReader.damage` (and logs a warning) instead of raising.

A fixed 11-byte record header rather than varints: a reader in any language is one struct
call, a torn header is unambiguous, and the overhead (about 10 % of a walking cycle's 350 bytes)
does not matter beside the wire. The direction byte doubles as a sanity check: any other value
means the file is damaged from there on.
"""

from __future__ import annotations

import logging
import os
import select
import struct
import threading
import time
from dataclasses import dataclass, field
from enum import IntEnum
from typing import Any, BinaryIO, Callable, Iterator, Mapping
from urllib.parse import quote, unquote

log = logging.getLogger(__name__)

MAGIC = b"DXLCAP"
VERSION = 1
MAX_HEADER = 4096
RECORD = struct.Struct("<QBH")
MAX_DATA = 0xFFFF
_SAFE = "".join(chr(c) for c in range(0x21, 0x7F) if chr(c) != "%")  # kept as is in values


class Direction(IntEnum):
    """Which way the bytes went, as stored in the record's dir byte."""

    TX = 0x54  # 'T': written by the host
    RX = 0x52  # 'R': read by the host


@dataclass(frozen=True, slots=True)
class Record:
    """One captured write (TX) or read (RX): when, which way, what."""

    t_ns: int
    direction: Direction
    data: bytes


@dataclass(frozen=True, slots=True)
class CaptureHeader:
    """The header line: format version and free-form metadata (baud, source, tool, ...)."""

    version: int
    meta: dict[str, str] = field(default_factory=dict)


@dataclass(frozen=True, slots=True)
class Damage:
    """Where and why reading stopped early: a torn last record or a damaged one."""

    offset: int    # file offset of the record that could not be read
    records: int   # whole records read before it
    reason: str


class CaptureFormatError(ValueError):
    """The file is not a capture (bad magic or header), or of a version this code cannot read."""


def encode_header(meta: Mapping[str, str] | None = None) -> bytes:
    """The header line for `meta`; keys must be plain words, values anything printable."""
    parts = [MAGIC.decode(), str(VERSION)]
    for key, value in (meta or {}).items():
        if not key or not key.replace("_", "").replace("-", "").replace(".", "").isalnum():
            raise ValueError(f"capture metadata key {key!r} must be letters, digits, _ - .")
        parts.append(f"{key}={quote(str(value), safe=_SAFE)}")
    line = (" ".join(parts) + "\n").encode("ascii")
    if len(line) > MAX_HEADER:
        raise ValueError(f"capture header is {len(line)} bytes; at most {MAX_HEADER}")
    return line


def decode_header(line: bytes) -> CaptureHeader:
    """Parse a header line (with or without its newline); raises CaptureFormatError."""
    try:
        words = line.rstrip(b"\n").decode("ascii").split(" ")
    except UnicodeDecodeError:
        raise CaptureFormatError("capture header is not ASCII: not a darwind capture") from None
    if words[0] != MAGIC.decode() or len(words) < 2 or not words[1].isdigit():
        raise CaptureFormatError(f"not a darwind capture: the file starts with {line[:16]!r}, "
                                 f"expected {MAGIC.decode()} <version>")
    version = int(words[1])
    if version != VERSION:
        raise CaptureFormatError(f"capture format version {version}; this darwind reads "
                                 f"version {VERSION}")
    meta = {}
    for word in words[2:]:
        key, sep, value = word.partition("=")
        if not sep:
            raise CaptureFormatError(f"capture header item {word!r} is not key=value")
        meta[key] = unquote(value)
    return CaptureHeader(version, meta)


def encode_record(record: Record) -> bytes:
    """One record as stored (header + data); data longer than MAX_DATA is refused."""
    if len(record.data) > MAX_DATA:
        raise ValueError(f"record of {len(record.data)} bytes; split it at {MAX_DATA}")
    return RECORD.pack(record.t_ns, record.direction, len(record.data)) + record.data


class CaptureWriter:
    """Appends records to a new capture file, one write() per record, safe across threads.

    ``clock`` returns nanoseconds (default time.monotonic_ns); inject one to make captures
    reproducible. The file is truncated if it exists.
    """

    def __init__(self, path: str | os.PathLike[str], *, meta: Mapping[str, str] | None = None,
                 clock: Callable[[], int] = time.monotonic_ns) -> None:
        self.path = os.fspath(path)
        self.clock = clock
        self.records = 0
        self._lock = threading.Lock()
        self._file: BinaryIO = open(self.path, "wb", buffering=0)
        try:
            self._write_all(encode_header(meta))
        except BaseException:
            self._file.close()
            raise
        self.start_ns = clock()

    def _write_all(self, data: bytes) -> None:
        view = memoryview(data)
        while view:
            view = view[self._file.write(view):]

    def write(self, direction: Direction, data: bytes | bytearray | memoryview) -> None:
        """Record `data` as going `direction` now (several records if over 64 KiB)."""
        data = bytes(data)
        with self._lock:
            if self._file.closed:
                raise ValueError(f"capture {self.path} is closed")
            t_ns = self.clock() - self.start_ns
            for i in range(0, max(len(data), 1), MAX_DATA):  # an empty write: one empty record
                self._write_all(encode_record(Record(t_ns, direction, data[i:i + MAX_DATA])))
                self.records += 1

    def write_record(self, record: Record) -> None:
        """Append a record with its own timestamp (for filtering or converting captures)."""
        with self._lock:
            if self._file.closed:
                raise ValueError(f"capture {self.path} is closed")
            self._write_all(encode_record(record))
            self.records += 1

    def close(self) -> None:
        """Close the file; further writes raise ValueError."""
        with self._lock:
            self._file.close()

    def __enter__(self) -> CaptureWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class CaptureReader:
    """Iterates over a capture's records; stops at a torn or damaged one and sets `damage`."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = os.fspath(path)
        self.damage: Damage | None = None
        self.records = 0
        self._file: BinaryIO = open(self.path, "rb")
        try:
            line = self._file.readline(MAX_HEADER)
            if not line.endswith(b"\n"):
                if line.startswith(MAGIC):
                    raise CaptureFormatError(f"{self.path}: capture header is torn or longer "
                                             f"than {MAX_HEADER} bytes")
                raise CaptureFormatError(f"{self.path}: not a darwind capture "
                                         f"(starts with {line[:16]!r})")
            self.header = decode_header(line)
        except BaseException:
            self._file.close()
            raise
        self._offset = len(line)

    def __iter__(self) -> Iterator[Record]:
        return self

    def __next__(self) -> Record:
        if self._file.closed:
            raise StopIteration
        head = self._file.read(RECORD.size)
        if len(head) < RECORD.size:
            self._stop(bool(head), f"torn record: {len(head)} of {RECORD.size} header bytes")
        t_ns, direction, length = RECORD.unpack(head)
        if direction not in (Direction.TX, Direction.RX):
            self._stop(True, f"damaged record: direction byte 0x{direction:02x} is neither "
                          f"TX (0x54) nor RX (0x52)")
        data = self._file.read(length)
        if len(data) < length:
            self._stop(True, f"torn record: {len(data)} of {length} data bytes")
        self._offset += RECORD.size + length
        self.records += 1
        return Record(t_ns, Direction(direction), data)

    def _stop(self, damaged: bool, reason: str) -> None:
        """End the iteration; a damaged tail (not a clean end of file) is kept and logged."""
        self._file.close()
        if damaged:
            self.damage = Damage(self._offset, self.records, reason)
            log.warning("%s: %s at byte %d, after %d whole records; reading stops there",
                        self.path, reason, self._offset, self.records)
        raise StopIteration

    def close(self) -> None:
        """Stop reading and close the file."""
        self._file.close()

    def __enter__(self) -> CaptureReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def read_capture(path: str | os.PathLike[str]) -> CaptureReader:
    """Open a capture: an iterator of Records, with `.header` and, once exhausted, `.damage`."""
    return CaptureReader(path)


class CapturingPort:
    """Wraps any pyserial-like port, records each write (TX) and non-empty read (RX).

    Everything else (timeout, baudrate, in_waiting, reset_input_buffer, fileno, close, ...) is
    the wrapped port's, read and set through this object. Reads that pyserial builds on read()
    (read_until, readline, readinto, read_all) are rebuilt here on this read(), so they are
    recorded too. A TX is recorded before any RX read after its write() began, even from
    another thread, so a request never appears after its reply. The writer is not closed with
    the port: a daemon that reopens a vanished port keeps recording into the same file.
    """

    __slots__ = ("wrapped", "writer", "_order")

    def __init__(self, port: Any, writer: CaptureWriter) -> None:
        object.__setattr__(self, "wrapped", port)
        object.__setattr__(self, "writer", writer)
        object.__setattr__(self, "_order", threading.Lock())

    def __getattr__(self, name: str) -> Any:
        return getattr(self.wrapped, name)

    def __setattr__(self, name: str, value: Any) -> None:
        setattr(self.wrapped, name, value)

    def write(self, data: bytes | bytearray | memoryview) -> int | None:
        """Write through to the port and record what it accepted."""
        with self._order:
            n = self.wrapped.write(data)
            sent = bytes(data) if n is None else bytes(data)[:n]  # None: no count, took all
            if sent:
                self.writer.write(Direction.TX, sent)
        return n

    def read(self, size: int = 1) -> bytes:
        """Read from the port and record what came back, if anything."""
        data = self.wrapped.read(size)
        if data:
            with self._order:
                self.writer.write(Direction.RX, data)
        return data

    def read_until(self, expected: bytes = b"\n", size: int | None = None) -> bytes:
        """pyserial's read_until (byte by byte, one timeout overall), built on this read()."""
        line = bytearray()
        timeout = self.wrapped.timeout
        deadline = None if timeout is None else time.monotonic() + timeout
        while size is None or len(line) < size:
            chunk = self.read(1)
            if not chunk:
                break
            line += chunk
            if line.endswith(expected) or (deadline is not None and time.monotonic() >= deadline):
                break
        return bytes(line)

    def readline(self, size: int | None = None) -> bytes:
        """One line, up to and including b'\\n' (pyserial semantics), recorded."""
        return self.read_until(b"\n", size)

    def readinto(self, buffer: bytearray | memoryview) -> int:
        """Read into `buffer` (io.RawIOBase semantics), recorded."""
        data = self.read(len(buffer))
        buffer[:len(data)] = data
        return len(data)

    def read_all(self) -> bytes:
        """Whatever is waiting now, recorded."""
        return self.read(self.wrapped.in_waiting)

    def __enter__(self) -> CapturingPort:
        return self

    def __exit__(self, *exc: object) -> None:
        self.wrapped.close()

    def __repr__(self) -> str:
        return f"CapturingPort({self.wrapped!r} -> {self.writer.path})"


def _fileno(port: Any) -> int | None:
    """The port's file descriptor if it has one that poll() can watch."""
    try:
        fd = port.fileno()
    except (AttributeError, OSError, ValueError):
        return None
    return fd if isinstance(fd, int) and fd >= 0 else None


def forward(fd: int, port: Any, *, stop_fd: int, chunk: int = 4096) -> None:
    """Copy bytes both ways between a pty master `fd` and `port` until `stop_fd` is readable.

    Wrap `port` in a CapturingPort to record the traffic. A port with a file descriptor is
    watched by the same poll() as the pty; one without (an in-process URL port) is read by a
    helper thread that blocks in port.read(), so neither side ever spins. An error on either
    side (the port vanished) is raised here.
    """
    poller = select.poll()
    for watched in (fd, stop_fd):
        poller.register(watched, select.POLLIN)
    port_fd = _fileno(port)
    stop = threading.Event()
    failed: list[BaseException] = []
    reader = None
    wake_r, wake_w = os.pipe()
    try:
        if port_fd is not None:
            poller.register(port_fd, select.POLLIN)
        else:
            if port.timeout is None:
                port.timeout = 0.1  # so the helper notices `stop` within 0.1 s
            poller.register(wake_r, select.POLLIN)
            reader = threading.Thread(target=_pump_port, args=(port, fd, stop, failed, wake_w),
                                      name="capture-rx", daemon=True)
            reader.start()
        while True:
            for ready, events in poller.poll():
                if ready == stop_fd:
                    return
                if ready == wake_r:
                    raise failed[0]
                if ready == port_fd:
                    _write_all(fd, port.read(max(1, port.in_waiting)))
                elif events & (select.POLLIN | select.POLLHUP | select.POLLERR):
                    port.write(os.read(fd, chunk))
    finally:
        stop.set()
        if reader is not None:
            reader.join()
        os.close(wake_r)
        os.close(wake_w)


def _pump_port(port: Any, fd: int, stop: threading.Event, failed: list[BaseException],
               wake_fd: int) -> None:
    """Helper thread of forward(): port replies to the pty; an error wakes forward() to raise it."""
    try:
        while not stop.is_set():
            data = port.read(max(1, port.in_waiting))
            if data:
                _write_all(fd, data)
    except BaseException as exc:  # handed to forward(), which raises it in the main thread
        failed.append(exc)
        os.write(wake_fd, b"!")


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view):]
