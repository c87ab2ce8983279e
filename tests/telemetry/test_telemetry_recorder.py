"""The recorder: every record the loop pushed, in a file numpy.load opens, readable while it is
written and after a crash (the header is rewritten in place; a file cut short keeps its whole
records)."""

from __future__ import annotations

import logging
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from darwind.telemetry.record import DTYPE
from darwind.telemetry.recorder import NpyAppender, Recorder, load
from darwind.telemetry.ring import TelemetryRing
from darwind.testing import wait_for
from telemetry_helpers import record, whole


def test_every_record_pushed_is_in_the_file_numpy_opens(tmp_path: Path) -> None:
    path = tmp_path / "t.npy"
    ring = TelemetryRing(64)
    recorder = Recorder(ring, str(path), period_s=0.01)
    recorder.start()
    for cycle in range(300):                # more than the ring holds: the recorder keeps up
        ring.push(record(cycle))
        if cycle % 50 == 49:
            wait_for(lambda: recorder.writer.count == ring.seq, 30.0, "the recorder to catch up")
    recorder.stop()
    records = np.load(path)
    assert records.dtype == DTYPE and list(records["cycle"]) == list(range(300))
    assert whole(records) and recorder.lost == 0


def test_the_file_opens_while_it_is_written(tmp_path: Path) -> None:
    path = tmp_path / "t.npy"
    ring = TelemetryRing(64)
    recorder = Recorder(ring, str(path), period_s=0.01, header_every_s=0.02)
    recorder.start()
    try:
        for cycle in range(40):
            ring.push(record(cycle))
        # the header's count is rewritten as it goes: numpy.load itself sees the records
        records = wait_for(lambda: r if len(r := np.load(path)) == 40 else None, 30.0,
                           "numpy.load to see the 40 records")
        assert whole(records)
    finally:
        recorder.stop()


def test_a_recorder_that_falls_behind_keeps_the_newest_and_says_how_many_it_lost(
        tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    path = tmp_path / "t.npy"
    ring = TelemetryRing(64)
    recorder = Recorder(ring, str(path), period_s=3600.0)    # drains only when stopped
    recorder.start()
    for cycle in range(200):
        ring.push(record(cycle))
    with caplog.at_level(logging.WARNING):
        recorder.stop()
    records = np.load(path)
    assert list(records["cycle"]) == list(range(137, 200)) and recorder.lost == 137
    assert "fell behind and lost 137 records" in caplog.text


CRASH = """
import sys
from darwind.telemetry.recorder import NpyAppender
from darwind.telemetry.ring import TelemetryRing
sys.path.insert(0, sys.argv[2])
from telemetry_helpers import record
ring = TelemetryRing(256)
for cycle in range(110):
    ring.push(record(cycle))
appender = NpyAppender(sys.argv[1])
appender.append(ring.read_since(0)[0][:10])
appender.sync_header()                    # the header says 10
appender.append(ring.read_since(10)[0])   # 100 more reach the file (a write this large is not
print("written", flush=True)              # held in the buffer); then the process dies
sys.stdin.read()
"""


def test_a_file_cut_short_by_a_crash_keeps_every_whole_record(tmp_path: Path) -> None:
    path = tmp_path / "t.npy"
    child = subprocess.Popen([sys.executable, "-c", CRASH, str(path), str(Path(__file__).parent)],
                             stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline().strip() == "written"
    finally:
        child.send_signal(signal.SIGKILL)   # no close, no last header update
        child.wait()
    assert len(np.load(path)) == 10          # what the stale header says: numpy opens it still
    records = load(str(path))                # the file's size, not the header, says how many
    assert list(records["cycle"]) == list(range(110)) and whole(records)
    with open(path, "r+b") as f:             # and a record torn by the crash is dropped
        f.truncate(os.path.getsize(path) - DTYPE.itemsize // 2)
    assert list(load(str(path))["cycle"]) == list(range(109))


def test_a_closed_file_holds_its_count_in_a_standard_header(tmp_path: Path) -> None:
    path = tmp_path / "t.npy"
    appender = NpyAppender(str(path))
    ring = TelemetryRing(16)
    for cycle in range(5):
        ring.push(record(cycle))
    appender.append(ring.read_since(0)[0])
    appender.close()
    with open(path, "rb") as f:
        assert np.lib.format.read_magic(f) == (1, 0)
        shape, fortran, dtype = np.lib.format.read_array_header_1_0(f)
    assert (shape, fortran, dtype) == ((5,), False, DTYPE)
    assert list(np.load(path)["cycle"]) == [0, 1, 2, 3, 4]
