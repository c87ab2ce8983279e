"""The ``dxlsim://`` pyserial URL: timing, timeouts without spinning, unplug, which robot a port
reaches (given, served under a name, or its own)."""

from __future__ import annotations

import threading
import time

import pytest
import serial

from darwind.sim import (ManualClock, SimulatedRobot, build_robot, config_from_options,
                         register_url_handler, serve)
from darwind.testing import wait_for
from protocol import Packet, PacketParser
from protocol import instructions as ins
from protocol.tables.mx28 import MX28

def _open(url: str = "dxlsim://?power=on", **kwargs) -> serial.SerialBase:
    kwargs.setdefault("baudrate", 1_000_000)
    kwargs.setdefault("timeout", 0.1)
    return serial.serial_for_url(url, **kwargs)


def _packets(data: bytes) -> list:
    return PacketParser().feed(data)


def _opens(url: str) -> bool:
    """Whether a port opens on `url` now (it is closed again at once)."""
    try:
        _open(url).close()
    except serial.SerialException:
        return False
    return True


def test_importing_the_simulator_registers_the_url_once_and_it_opens_a_robot() -> None:
    register_url_handler()          # again: importing darwind.sim did it first
    assert serial.protocol_handler_packages.count("darwind.sim.urlhandler") == 1
    with _open() as port:
        assert isinstance(port.robot, SimulatedRobot)
        port.write(ins.ping(1))
        assert _packets(port.read(6)) == [Packet(1, 0, b"")]


def test_a_reply_arrives_no_sooner_than_the_wire_allows() -> None:
    with _open() as port:
        request = ins.read(1, 0, 8)
        started = time.monotonic()
        port.write(request)
        reply = port.read(14)
        elapsed = time.monotonic() - started
    wire = (len(request) + 14) * 10e-6 + 500e-6          # bytes at 1 Mbps + return delay
    assert len(reply) == 14
    assert wire <= elapsed < wire + 0.5


def test_a_read_that_gets_nothing_waits_its_timeout_without_spinning() -> None:
    with _open(timeout=0.2) as port:
        port.write(ins.ping(99))                          # nobody has ID 99
        wall, cpu = time.monotonic(), time.process_time()
        assert port.read(6) == b""
        wall, cpu = time.monotonic() - wall, time.process_time() - cpu
    assert 0.2 <= wall < 0.5
    assert cpu < 0.05


def test_timeout_zero_returns_at_once() -> None:
    with _open(timeout=0) as port:
        port.write(ins.ping(99))                          # nobody has ID 99: nothing will come
        started = time.monotonic()
        assert port.read(6) == b""
        assert time.monotonic() - started < 0.5           # at once, not after some timeout
        port.write(ins.ping(1))                           # the wire, the FTDI latency timer,
        got = bytearray()                                 # then the reply is there to take
        wait_for(lambda: got.extend(port.read(6 - len(got))) or len(got) == 6, 10.0, "a reply")
        assert _packets(bytes(got)) == [Packet(1, 0, b"")]


def test_a_blocking_read_returns_when_the_bytes_arrive() -> None:
    with _open(timeout=None) as port:
        port.write(ins.ping(2))
        assert len(port.read(6)) == 6


def test_reset_input_buffer_discards_what_has_arrived() -> None:
    with _open() as port:
        port.write(ins.ping(1))
        time.sleep(0.005)
        assert port.in_waiting == 6
        port.reset_input_buffer()
        assert port.in_waiting == 0
        port.write(ins.ping(2))
        assert _packets(port.read(6)) == [Packet(2, 0, b"")]


def test_at_pyserials_default_baud_nothing_answers() -> None:
    with serial.serial_for_url("dxlsim://?power=on", timeout=0.02) as port:
        assert port.baudrate == 9600
        port.write(ins.ping(200))
        assert port.read(6) == b""
        port.baudrate = 1_000_000
        port.write(ins.ping(200))
        assert len(port.read(6)) == 6


def test_an_injected_clock_makes_time_deterministic() -> None:
    clock = ManualClock(100.0)
    with _open("dxlsim://?power=on", clock=clock) as port:
        goal = MX28["goal_position"]
        port.write(ins.write(1, MX28["torque_enable"].address, b"\x01"))
        port.write(ins.write(1, goal.address, goal.encode(3000)))
        assert port.in_waiting == 12                      # instant: both acks are there
        port.reset_input_buffer()
        clock.advance(0.1)
        port.write(ins.read(1, MX28["present_position"].address, 2))
        first = port.read(8)
    clock2 = ManualClock(100.0)
    with _open("dxlsim://?power=on", clock=clock2) as port:
        port.write(ins.write(1, MX28["torque_enable"].address, b"\x01"))
        port.write(ins.write(1, goal.address, goal.encode(3000)))
        port.reset_input_buffer()
        clock2.advance(0.1)
        port.write(ins.read(1, MX28["present_position"].address, 2))
        assert port.read(8) == first
    (packet,) = _packets(first)
    assert 2048 < int.from_bytes(packet.params, "little") < 3000


def test_a_given_robot_is_served() -> None:
    sim = SimulatedRobot()
    with _open("dxlsim://", robot=sim) as port:
        assert port.robot is sim
        port.write(ins.ping(200))
        assert len(port.read(6)) == 6


def test_a_served_robot_is_reached_by_its_name_while_the_block_lasts() -> None:
    sim = build_robot(config_from_options({"power": ["on"]}))
    with serve(sim, "keep") as url:
        assert url == "dxlsim://keep"
        with _open(url) as port:
            port.write(ins.write(3, MX28["led"].address, b"\x01"))
            port.read(6)
            assert port.robot is sim
        with _open(url + "?seed=4") as port:      # the options are the owner's business
            assert port.robot is sim
            port.write(ins.read(3, MX28["led"].address, 1))
            assert _packets(port.read(7))[0].params == b"\x01"
        with pytest.raises(ValueError, match="taken"), serve(build_robot(), "keep"):
            pass
    with _open("dxlsim://keep?power=on") as port:   # no longer served: a robot of its own
        assert port.robot is not sim
    with serve(sim) as a, serve(sim) as b:
        assert a != b                                 # a fresh name each time
    with _open("dxlsim://?power=on") as a, _open("dxlsim://?power=on") as b:
        assert a.robot is not b.robot
    assert sim.servos[3].get("led") == 1              # the port never reset or closed it


def test_unplug_kills_the_port_until_it_is_reopened_after_the_window() -> None:
    port = _open("dxlsim://?power=on&unplug=0.15-1.5", timeout=5.0)
    port.write(ins.ping(1))
    assert len(port.read(6)) == 6
    started = time.monotonic()
    with pytest.raises(serial.SerialException):
        port.read(6)                                      # wakes when the cable goes
    assert time.monotonic() - started < 1.35              # not at its timeout, nor the replug
    with serve(port.robot) as url:
        with pytest.raises(serial.SerialException, match="unplugged"):
            _open(url)                                    # no device to open meanwhile
        wait_for(lambda: _opens(url), 30.0, "the port to come back")
    with pytest.raises(serial.SerialException):           # back, but this fd is dead
        port.write(ins.ping(1))
    robot = port.robot
    port.close()
    port.open()
    port.write(ins.ping(1))
    assert len(port.read(6)) == 6
    assert port.robot is robot                            # its own robot, kept across reopening
    port.close()


def test_cancel_read_releases_a_blocked_reader() -> None:
    with _open(timeout=None) as port:
        got: list[bytes] = []
        reader = threading.Thread(target=lambda: got.append(port.read(6)))
        reader.start()
        time.sleep(0.05)
        port.cancel_read()
        reader.join(1.0)
        assert not reader.is_alive() and got == [b""]


@pytest.mark.parametrize("url, words", [("dxlsim://?drop=7:2", "outside 0..1"),
                                        ("dxlsim://?bogus=1", "unknown simulator option"),
                                        ("dxlsim://?timing=fast", "timing must be")])
def test_bad_urls_are_refused_at_open(url: str, words: str) -> None:
    with pytest.raises(serial.SerialException, match=words):
        _open(url)


def test_timing_instant_delivers_at_write() -> None:
    with _open("dxlsim://?power=on&timing=instant") as port:
        port.write(ins.ping(1))
        assert port.in_waiting == 6
