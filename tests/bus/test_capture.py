"""Capture files and the recording port: round trips, torn tails, crash safety, faithful copies."""

from __future__ import annotations

import os
import select
import subprocess
import sys
import threading
import time
import tty

import pytest
import serial
from hypothesis import given, settings
from hypothesis import strategies as st

from darwind.bus.capture import (
    MAX_DATA,
    RECORD,
    CaptureFormatError,
    CaptureWriter,
    CapturingPort,
    Direction,
    Record,
    decode_header,
    encode_header,
    forward,
    read_capture,
)
from darwind.bus.replay import ReplayPort
from darwind.testing import wait_for
from protocol import encode_packet
from protocol import instructions as ins

records_st = st.lists(
    st.builds(Record, st.integers(0, 2**64 - 1), st.sampled_from(Direction),
              st.binary(max_size=300)),
    max_size=30)


class Clock:
    """Nanosecond clock that advances by a fixed step per reading."""

    def __init__(self, step: int = 1000) -> None:
        self.now = 5_000_000
        self.step = step

    def __call__(self) -> int:
        self.now += self.step
        return self.now


def write_records(path, records, meta=None):
    with CaptureWriter(path, meta=meta) as writer:
        for record in records:
            writer.write_record(record)


@settings(max_examples=60, deadline=None)
@given(records=records_st, meta=st.dictionaries(
    st.from_regex(r"[a-z][a-z0-9_.-]{0,10}", fullmatch=True), st.text(max_size=20), max_size=4))
def test_random_records_round_trip(tmp_path_factory, records, meta):
    path = tmp_path_factory.mktemp("cap") / "x.dxlcap"
    write_records(path, records, meta)
    reader = read_capture(path)
    assert list(reader) == records
    assert reader.damage is None
    assert reader.header.meta == meta
    assert reader.records == len(records)


@settings(max_examples=60, deadline=None)
@given(records=records_st.filter(bool), cut=st.integers(1, 10_000))
def test_torn_file_reads_up_to_last_whole_record(tmp_path_factory, records, cut):
    path = tmp_path_factory.mktemp("cap") / "torn.dxlcap"
    write_records(path, records)
    sizes = [RECORD.size + len(r.data) for r in records]
    header = len(encode_header())
    cut_at = header + (cut % (sum(sizes) + 1))
    with open(path, "r+b") as f:
        f.truncate(cut_at)
    reader = read_capture(path)
    got = list(reader)
    boundaries = [header + sum(sizes[:k]) for k in range(len(records) + 1)]
    whole = max(k for k, b in enumerate(boundaries) if b <= cut_at)
    assert got == records[:whole]
    if cut_at in boundaries:
        assert reader.damage is None
    else:
        assert reader.damage is not None
        assert reader.damage.offset == boundaries[whole]
        assert reader.damage.records == whole
        assert "torn" in reader.damage.reason


def test_damaged_direction_byte_stops_reading(tmp_path, caplog):
    records = [Record(1, Direction.TX, b"\x01\x02"), Record(2, Direction.RX, b"\x03"),
               Record(3, Direction.TX, b"\x04")]
    path = tmp_path / "bad.dxlcap"
    write_records(path, records)
    second = len(encode_header()) + RECORD.size + 2
    data = bytearray(path.read_bytes())
    data[second + 8] = 0x00
    path.write_bytes(bytes(data))
    reader = read_capture(path)
    assert list(reader) == records[:1]
    assert reader.damage.offset == second and reader.damage.records == 1
    assert "direction byte 0x00" in reader.damage.reason
    assert "reading stops there" in caplog.text


def test_header_metadata_survives_spaces_and_equals():
    line = encode_header({"source": "spy:///dev/ttyUSB0?file=a b", "note": "x=1\ny"})
    assert line.count(b"\n") == 1 and line.startswith(b"DXLCAP 1 ")
    assert decode_header(line).meta == {"source": "spy:///dev/ttyUSB0?file=a b", "note": "x=1\ny"}


@pytest.mark.parametrize("content, words", [
    (b"", "not a darwind capture"),
    (b"hello world\n", "not a darwind capture"),
    (b"DXLCAP 2\n", "version 2"),
    (b"DXLCAP 1 baud", "torn"),
    (b"DXLCAP 1 noequals\n", "not key=value"),
])
def test_not_a_capture_is_refused(tmp_path, content, words):
    path = tmp_path / "x.dxlcap"
    path.write_bytes(content)
    with pytest.raises(CaptureFormatError, match=words):
        read_capture(path)


def test_writer_timestamps_from_injected_clock_and_splits_long_data(tmp_path):
    path = tmp_path / "t.dxlcap"
    big = bytes(range(256)) * 300  # 76,800 bytes: more than one record holds
    with CaptureWriter(path, clock=Clock(1000)) as writer:
        writer.write(Direction.TX, b"\xff\xff\x01\x02\x01\xfb")
        writer.write(Direction.RX, big)
    got = list(read_capture(path))
    assert [r.t_ns for r in got] == [1000, 2000, 2000]
    assert [len(r.data) for r in got] == [6, MAX_DATA, len(big) - MAX_DATA]
    assert b"".join(r.data for r in got[1:]) == big


def test_records_reach_the_file_before_close_so_a_crash_loses_nothing(tmp_path):
    path = tmp_path / "crash.dxlcap"
    code = (
        "import os, sys\n"
        "from darwind.bus.capture import CaptureWriter, Direction\n"
        "w = CaptureWriter(sys.argv[1])\n"
        "for i in range(3):\n"
        "    w.write(Direction.TX, bytes([i]) * 10)\n"
        "os._exit(0)\n")  # no close, no flush at exit: as if killed
    subprocess.run([sys.executable, "-c", code, str(path)], check=True)
    reader = read_capture(path)
    assert [r.data for r in reader] == [bytes([i]) * 10 for i in range(3)]
    assert reader.damage is None


def test_writing_to_a_closed_capture_fails(tmp_path):
    writer = CaptureWriter(tmp_path / "c.dxlcap")
    writer.close()
    with pytest.raises(ValueError, match="closed"):
        writer.write(Direction.TX, b"x")


@pytest.fixture
def pty_pair():
    """(master fd, pyserial Serial on the slave) of a fresh pty."""
    master, slave = os.openpty()
    port = serial.Serial(os.ttyname(slave), baudrate=1_000_000, timeout=0.2)
    yield master, port
    port.close()
    os.close(slave)
    os.close(master)


def test_capturing_port_records_both_directions_of_a_pty(tmp_path, pty_pair):
    master, real = pty_pair
    path = tmp_path / "pty.dxlcap"
    reply = encode_packet(1, 0, b"\x00\x08")
    with CaptureWriter(path, meta={"source": real.port}) as writer:
        port = CapturingPort(real, writer)
        port.write(ins.read(1, 36, 2))
        assert os.read(master, 100) == ins.read(1, 36, 2)
        os.write(master, reply[:3])
        assert port.read(3) == reply[:3]
        os.write(master, reply[3:])
        assert port.read(100) == reply[3:]   # returns at timeout with what came
        assert port.read(1) == b""            # timeouts are not recorded
        os.write(master, b"line one\nrest")
        assert port.readline() == b"line one\n"
        assert port.read_until(b"t") == b"rest"
    got = list(read_capture(path))
    assert [(r.direction, r.data) for r in got[:3]] == [
        (Direction.TX, ins.read(1, 36, 2)), (Direction.RX, reply[:3]), (Direction.RX, reply[3:])]
    assert b"".join(r.data for r in got[3:]) == b"line one\nrest"
    assert all(r.direction is Direction.RX for r in got[3:])
    times = [r.t_ns for r in got]
    assert times == sorted(times) and times[-1] < 10**10


def test_capturing_port_delegates_settings_and_the_rest(tmp_path, pty_pair):
    master, real = pty_pair
    with CaptureWriter(tmp_path / "d.dxlcap") as writer:
        port = CapturingPort(real, writer)
        port.timeout = 0.05
        assert real.timeout == 0.05 and port.timeout == 0.05
        assert port.baudrate == 1_000_000 and port.fileno() == real.fileno()
        assert port.is_open and port.port == real.port
        os.write(master, b"\x01\x02\x03")
        wait_for(lambda: port.in_waiting >= 3, 30.0, "the bytes to arrive")
        buf = bytearray(2)
        assert port.readinto(buf) == 2 and buf == b"\x01\x02"
        assert port.read_all() == b"\x03"
        os.write(master, b"stale")
        wait_for(lambda: port.in_waiting >= 5, 30.0, "the stale bytes to arrive")
        port.reset_input_buffer()
        assert port.read(5) == b""
        with port:
            pass
        assert not real.is_open
    assert [r.data for r in read_capture(tmp_path / "d.dxlcap")] == [b"\x01\x02", b"\x03"]


class SlowEchoPort:
    """A port whose reply becomes readable (in another thread) before write() returns."""

    timeout = 1.0

    def __init__(self) -> None:
        self._ready = threading.Event()
        self._written = b""

    def write(self, data: bytes) -> int:
        self._written = bytes(data)
        self._ready.set()
        time.sleep(0.05)  # the reply is already on its way while the write is still "in progress"
        return len(data)

    def read(self, size: int = 1) -> bytes:
        self._ready.wait(self.timeout)
        return b"reply:" + self._written


def test_a_reply_read_in_another_thread_is_recorded_after_its_request(tmp_path):
    path = tmp_path / "order.dxlcap"
    with CaptureWriter(path) as writer:
        port = CapturingPort(SlowEchoPort(), writer)
        replies = []
        reader = threading.Thread(target=lambda: replies.append(port.read(100)))
        reader.start()
        port.write(b"request")
        reader.join()
    assert replies == [b"reply:request"]
    assert [r.direction for r in read_capture(path)] == [Direction.TX, Direction.RX]


def _fake_device(master: int, stop: threading.Event) -> None:
    """Answer every PING on a pty master with an empty status packet from that ID."""
    buf = b""
    while not stop.is_set():
        if not select.select([master], [], [], 0.05)[0]:
            continue
        buf += os.read(master, 100)
        while len(buf) >= 6:
            os.write(master, encode_packet(buf[2], 0))
            buf = buf[6:]


@pytest.fixture
def far_port(request):
    """The "real" port behind the proxy: a pty with a fake device, or an in-process port."""
    if request.param == "pty":
        master, slave = os.openpty()
        stop = threading.Event()
        device = threading.Thread(target=_fake_device, args=(master, stop))
        device.start()
        port = serial.Serial(os.ttyname(slave), timeout=0.2)
        yield port
        stop.set()
        device.join()
        port.close()
        os.close(master)
        os.close(slave)
    else:  # no file descriptor: answered from a recording of the same pings
        script = [Record(0, d, b) for i in PING_IDS
                  for d, b in ((Direction.TX, ins.ping(i)), (Direction.RX, encode_packet(i, 0)))]
        port = ReplayPort(script, timeout=0.05)
        yield port
        port.close()


PING_IDS = (1, 2, 200)


@pytest.mark.parametrize("far_port", ["pty", "in-process"], indirect=True)
def test_forward_proxies_a_client_and_records_both_ways(tmp_path, far_port):
    """The `darwind capture` proxy: a client on one pty, the real port behind, all recorded."""
    stop_r, stop_w = os.pipe()
    master, slave = os.openpty()
    tty.setraw(slave)
    path = tmp_path / "proxy.dxlcap"
    with CaptureWriter(path) as writer:
        proxy = threading.Thread(target=forward, args=(master, CapturingPort(far_port, writer)),
                                 kwargs={"stop_fd": stop_r})
        proxy.start()
        client = serial.Serial(os.ttyname(slave), timeout=1.0)
        try:
            for i in PING_IDS:
                client.write(ins.ping(i))
                assert client.read(6) == encode_packet(i, 0)
        finally:
            os.write(stop_w, b"x")
            proxy.join(5)
            client.close()
            for fd in (master, slave, stop_r, stop_w):
                os.close(fd)
    assert not proxy.is_alive()
    got = [(r.direction, r.data) for r in read_capture(path)]
    want = [(d, b) for i in PING_IDS
            for d, b in ((Direction.TX, ins.ping(i)), (Direction.RX, encode_packet(i, 0)))]
    assert _coalesce(got) == want


def _coalesce(items):
    """Merge consecutive same-direction chunks: chunking across the pty is not fixed."""
    out = []
    for d, b in items:
        if out and out[-1][0] == d:
            out[-1] = (d, out[-1][1] + b)
        else:
            out.append((d, b))
    return out
