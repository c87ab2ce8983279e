"""Records for the telemetry tests: each field follows from the cycle number, so a torn record
(fields of two different records) shows."""

from __future__ import annotations

import numpy as np

from darwind.telemetry.record import SLOTS, blank_values


def record(cycle: int) -> list[float | int]:
    """A flat record whose fields all follow from its cycle number, so a torn one shows."""
    values = blank_values()
    values[SLOTS["cycle"]] = [cycle]
    values[SLOTS["t"]] = [cycle * 0.008]
    values[SLOTS["target"]] = [float(cycle % 1000 + k) for k in range(20)]
    return values


def whole(records: np.ndarray) -> bool:
    """Whether every record's fields agree with its cycle number (none is torn)."""
    cycles = records["cycle"].astype(np.int64)
    targets = (cycles % 1000)[:, None] + np.arange(20)[None, :]
    return bool(np.all(records["t"] == cycles * 0.008) and np.all(records["target"] == targets))
