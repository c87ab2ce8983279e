"""The pty server in a thread, and the `darwind sim-bus` command line."""

from __future__ import annotations

import os
import queue
import threading
import time

import pytest
import serial

from darwind.cli import build_parser
from darwind.sim import build_robot, config_from_options
from darwind.sim.config import OPTIONS
from darwind.sim.ptyserver import PtyServer
from darwind.testing import wait_for
from protocol import Packet, PacketParser
from protocol import instructions as ins


class _Served:
    """A PtyServer running in a thread; `paths` gets every path it announces."""

    def __init__(self, link: str | None = None, **options: str) -> None:
        config = config_from_options({k: [v] for k, v in options.items()})
        self.robot = build_robot(config, start=time.monotonic())
        self.paths: queue.Queue[str] = queue.Queue()
        self.server = PtyServer(self.robot, announce=self.paths.put, link=link)
        self.thread = threading.Thread(target=self.server.serve, daemon=True)
        self.thread.start()

    def stop(self) -> None:
        self.server.stop()
        self.thread.join(2.0)
        assert not self.thread.is_alive()


def _ping(port: serial.Serial, device_id: int) -> list:
    port.reset_input_buffer()
    port.write(ins.ping(device_id))
    return PacketParser().feed(port.read(6))


def test_a_client_talks_to_the_robot_through_the_pty_path() -> None:
    served = _Served(power="on")
    try:
        path = served.paths.get(timeout=30)
        with serial.Serial(path, 1_000_000, timeout=0.5) as port:
            assert _ping(port, 1) == [Packet(1, 0, b"")]
        with serial.Serial(path, 1_000_000, timeout=0.5) as port:  # close and reopen
            assert _ping(port, 200) == [Packet(200, 0, b"")]
    finally:
        served.stop()


def test_many_replies_queue_up_when_the_client_does_not_read() -> None:
    served = _Served(power="on")
    try:
        path = served.paths.get(timeout=30)
        with serial.Serial(path, 1_000_000, timeout=1.0) as port:
            request = ins.write(0xFE, 5, b"\x00") + ins.read(1, 0, 60) * 200   # 13,200 bytes back
            port.write(request)
            time.sleep(0.3)
            data = bytearray()
            while len(data) < 66 * 200:
                chunk = port.read(66 * 200 - len(data))
                assert chunk, len(data)
                data += chunk
        packets = PacketParser().feed(bytes(data))
        assert len(packets) == 200 and all(isinstance(p, Packet) for p in packets)
    finally:
        served.stop()


def test_unplug_closes_the_pty_and_a_new_one_appears_under_the_link(tmp_path) -> None:
    link = str(tmp_path / "ttyCM730")
    # unplugged from 0.3 s to 1.5 s: long enough that a busy machine cannot miss the window
    served = _Served(link=link, power="on", unplug="0.3-1.5")
    try:
        first = served.paths.get(timeout=30)
        assert os.path.realpath(link) == first
        port = serial.Serial(link, 1_000_000, timeout=0.5)
        assert _ping(port, 2) == [Packet(2, 0, b"")]
        wait_for(lambda: not os.path.lexists(link), 30.0, "the link to go with the pty")
        with pytest.raises(serial.SerialException):
            for _ in range(3):       # the pty is gone: the read or the write fails
                port.write(ins.ping(2))
                port.read(6)
        port.close()
        second = served.paths.get(timeout=30)
        assert os.path.realpath(link) == second
        with serial.Serial(link, 1_000_000, timeout=0.5) as again:
            assert _ping(again, 2) == [Packet(2, 0, b"")]
    finally:
        served.stop()
    assert not os.path.lexists(link)


def test_sim_bus_help_documents_every_fault_option(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as stop:
        build_parser().parse_args(["sim-bus", "--help"])
    assert stop.value.code == 0
    text = capsys.readouterr().out
    assert "fault injection" in text and "stalls" in text
    for option in OPTIONS:
        assert "--" + option.name.replace("_", "-") in text


def test_sim_bus_refuses_bad_options(capsys: pytest.CaptureFixture[str]) -> None:
    args = build_parser().parse_args(["sim-bus", "--drop", "7:9"])
    assert args.func(args) == 2
    assert "drop" in capsys.readouterr().err
