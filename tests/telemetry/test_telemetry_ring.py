"""The telemetry ring: the loop writes records without a lock, readers copy out what they have
not seen, in order, and learn how many the writer overwrote before they got to them."""

from __future__ import annotations

import threading

import numpy as np

from darwind.telemetry.ring import TelemetryRing
from telemetry_helpers import record, whole


def test_an_empty_ring_has_no_latest_and_nothing_to_read() -> None:
    ring = TelemetryRing(8)
    assert ring.latest() is None
    records, seq, lost = ring.read_since(0)
    assert (len(records), seq, lost) == (0, 0, 0)


def test_a_reader_gets_each_record_once_in_order() -> None:
    ring = TelemetryRing(8)
    for cycle in range(5):
        ring.push(record(cycle))
    records, seq, lost = ring.read_since(0)
    assert list(records["cycle"]) == [0, 1, 2, 3, 4] and (seq, lost) == (5, 0) and whole(records)
    assert len(ring.read_since(seq)[0]) == 0
    ring.push(record(5))
    records, seq, lost = ring.read_since(seq)
    assert list(records["cycle"]) == [5] and (seq, lost) == (6, 0)


def test_records_that_wrap_around_the_end_come_out_in_order() -> None:
    ring = TelemetryRing(8)
    for cycle in range(6):
        ring.push(record(cycle))
    _, seq, _ = ring.read_since(0)
    for cycle in range(6, 12):              # slots 6, 7, then 0..3
        ring.push(record(cycle))
    records, seq, lost = ring.read_since(seq)
    assert list(records["cycle"]) == list(range(6, 12)) and (seq, lost) == (12, 0)
    assert whole(records)


def test_a_lapped_reader_gets_the_newest_records_and_the_count_it_lost() -> None:
    ring = TelemetryRing(8)
    for cycle in range(20):
        ring.push(record(cycle))
    records, seq, lost = ring.read_since(0)
    # one slot is the writer's: a reader holds at most capacity - 1 records
    assert list(records["cycle"]) == list(range(13, 20)) and (seq, lost) == (20, 13)
    assert whole(records)


def test_what_a_reader_got_is_its_own_copy() -> None:
    ring = TelemetryRing(4)
    ring.push(record(1))
    newest = ring.latest()
    records, _, _ = ring.read_since(0)
    for cycle in range(2, 10):              # overwrite every slot, twice
        ring.push(record(cycle))
    assert newest["cycle"] == 1 and list(records["cycle"]) == [1]
    assert ring.latest()["cycle"] == 9


def test_a_reader_beside_a_writer_that_laps_it_never_sees_a_torn_or_repeated_record() -> None:
    ring = TelemetryRing(16)
    total = 3000
    got: list[np.ndarray] = []
    lost = 0
    done = threading.Event()

    def write() -> None:
        for cycle in range(total):
            ring.push(record(cycle))
        done.set()

    writer = threading.Thread(target=write)
    writer.start()
    seq = 0
    while True:
        finished = done.is_set()
        records, seq, dropped = ring.read_since(seq)
        got.append(records)
        lost += dropped
        if finished:
            break
    writer.join()
    records = np.concatenate(got)
    cycles = records["cycle"].astype(np.int64)
    assert whole(records)
    assert np.all(np.diff(cycles) >= 1), "a record out of order or read twice"
    # every record written was either read or counted as lost
    assert len(records) + lost == total and cycles[-1] == total - 1


class _LappedWhileCopying(TelemetryRing):
    """A ring whose writer pushes `laps` more records between a reader's indexing and its copy
    (as a writer thread may while the reader waits for the interpreter lock)."""

    def __init__(self, capacity: int, laps: int) -> None:
        super().__init__(capacity)
        self.laps = laps
        self._plain = self._view
        ring = self

        class View:
            def __getitem__(self, key: slice) -> np.ndarray:
                part = ring._plain[key]
                for _ in range(ring.laps):
                    ring.push(record(ring.seq))
                ring.laps = 0
                return part

        self._view = View()  # type: ignore[assignment]


def test_a_reader_lapped_during_its_copy_keeps_no_overwritten_record_and_counts_each_once() -> None:
    ring = _LappedWhileCopying(8, laps=0)
    for cycle in range(5):
        ring.push(record(cycle))
    ring.laps = 20                          # all 5 are overwritten before the copy is made
    records, seq, lost = ring.read_since(0)
    assert (len(records), seq, lost) == (0, 5, 5)
    records, seq, lost = ring.read_since(seq)
    assert list(records["cycle"]) == list(range(18, 25)) and (seq, lost) == (25, 13)
    ring.laps = 3                           # 3 of the next 7 go before the copy
    for cycle in range(25, 32):
        ring.push(record(cycle))
    records, seq, lost = ring.read_since(seq)
    assert list(records["cycle"]) == list(range(28, 32)) and (seq, lost) == (32, 3)
    assert whole(records)
