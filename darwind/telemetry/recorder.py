"""`--record FILE`: telemetry written to a .npy file from a thread of its own.

The file is a standard NumPy .npy (format 1.0) holding a 1-D array of
darwind.telemetry.record.DTYPE, so ``numpy.load(FILE)`` opens it. Records are appended as they
come; the header's length field is rewritten in place about once a second and at close, and its
room is reserved up front, so a file cut short by a crash is still readable: ``load()`` below
trusts the file size over a stale header and drops a torn last record.
"""

from __future__ import annotations

import logging
import os
import threading

import numpy as np

from darwind.telemetry.record import DTYPE
from darwind.telemetry.ring import TelemetryRing

log = logging.getLogger(__name__)

_MAGIC = b"\x93NUMPY\x01\x00"
_HEADER_LEN = 1024  # total header bytes including magic (a multiple of 64); room for any count


def _header(count: int) -> bytes:
    text = "{'descr': %r, 'fortran_order': False, 'shape': (%d,), }" % (DTYPE.descr, count)
    body_len = _HEADER_LEN - len(_MAGIC) - 2
    text = text.ljust(body_len - 1) + "\n"
    if len(text) != body_len:
        raise ValueError("telemetry dtype too large for the reserved .npy header")
    return _MAGIC + body_len.to_bytes(2, "little") + text.encode("latin1")


class NpyAppender:
    """Append-only .npy writer with an in-place count."""

    def __init__(self, path: str) -> None:
        self.path = path
        self._f = open(path, "wb")
        self.count = 0
        self._f.write(_header(0))
        self._f.flush()

    def append(self, records: np.ndarray) -> None:
        self._f.write(records.astype(DTYPE, copy=False).tobytes())
        self.count += len(records)

    def sync_header(self) -> None:
        """Make the header's length match what was written, and push it to the disk cache."""
        self._f.flush()
        os.pwrite(self._f.fileno(), _header(self.count), 0)

    def close(self) -> None:
        if not self._f.closed:
            self.sync_header()
            self._f.close()


def load(path: str) -> np.ndarray:
    """Read a telemetry file, including one whose writer died before its last header update."""
    with open(path, "rb") as f:
        version = np.lib.format.read_magic(f)
        if version == (1, 0):
            np.lib.format.read_array_header_1_0(f)
        else:
            np.lib.format.read_array_header_2_0(f)
        offset = f.tell()
    size = os.path.getsize(path) - offset
    return np.fromfile(path, dtype=DTYPE, count=size // DTYPE.itemsize, offset=offset)


class Recorder(threading.Thread):
    """Copies new records from the ring to a file, off the loop's thread."""

    def __init__(self, ring: TelemetryRing, path: str, period_s: float = 0.25,
                 header_every_s: float = 1.0) -> None:
        super().__init__(name="telemetry-recorder", daemon=True)
        self.ring = ring
        self.writer = NpyAppender(path)
        self.period_s = period_s
        self.header_every = max(1, round(header_every_s / period_s))
        self.lost = 0
        self._stop_event = threading.Event()
        self._seq = ring.seq

    def run(self) -> None:
        ticks = 0
        while not self._stop_event.wait(self.period_s):
            self._drain()
            ticks += 1
            if ticks % self.header_every == 0:
                self.writer.sync_header()
        self._drain()
        self.writer.close()
        if self.lost:
            log.warning("telemetry recorder fell behind and lost %d records", self.lost)

    def _drain(self) -> None:
        records, self._seq, lost = self.ring.read_since(self._seq)
        self.lost += lost
        if len(records):
            self.writer.append(records)

    def stop(self) -> None:
        """Write what is left and close the file."""
        self._stop_event.set()
        self.join()
