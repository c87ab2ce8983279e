"""A lock-free single-writer ring of telemetry records.

The loop packs each record into a preallocated bytearray (struct.pack_into, no numpy, no
allocation on the hot path) and bumps a sequence number. Readers (recorder, socket server)
copy out records they have not seen, and detect when the writer lapped them.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from darwind.telemetry.record import DTYPE, STRUCT


class TelemetryRing:
    """Fixed-capacity ring; `seq` counts records ever written."""

    def __init__(self, capacity: int = 4096) -> None:
        self.capacity = capacity
        self._buf = bytearray(capacity * STRUCT.size)
        self._view = np.frombuffer(self._buf, dtype=DTYPE)
        self.seq = 0

    def push(self, values: Sequence[float | int]) -> None:
        """Write one record (a flat sequence in STRUCT order). Called by the loop only."""
        STRUCT.pack_into(self._buf, (self.seq % self.capacity) * STRUCT.size, *values)
        self.seq += 1

    def latest(self) -> np.void | None:
        """A copy of the newest record, or None before the first push."""
        seq = self.seq
        if seq == 0:
            return None
        return self._view[(seq - 1) % self.capacity].copy()

    def read_since(self, seq: int) -> tuple[np.ndarray, int, int]:
        """Records written after `seq`: (records, new_seq, lost). `lost` counts records the
        writer overwrote before this reader got to them."""
        head = self.seq
        lost = 0
        if head - seq > self.capacity - 1:
            lost = head - seq - (self.capacity - 1)
            seq = head - (self.capacity - 1)
        if head == seq:
            return self._view[:0].copy(), head, lost
        start, end = seq % self.capacity, head % self.capacity
        if start < end:
            out = self._view[start:end].copy()
        else:
            out = np.concatenate((self._view[start:], self._view[:end]))
        if self.seq - seq > self.capacity - 1:  # lapped while copying: drop the torn part
            # (of what was copied only: records from head on are the next read's to count)
            overrun = min(self.seq - seq - (self.capacity - 1), len(out))
            out = out[overrun:]
            lost += overrun
        return out, head, lost
