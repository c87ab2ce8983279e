"""The committed captures through the Bus, and the commands that serve and record captures."""

from __future__ import annotations

import contextlib
import importlib.util

import pytest

from darwind.bus import CORRUPT, Bus, BusError
from darwind.bus.capture import CaptureWriter, CapturingPort, read_capture
from darwind.bus.port import open_port
from darwind.bus.replay import Replayer, ReplayMismatch, ReplayPort, group_exchanges
from darwind.sim.robot import ManualClock
from darwind.testing import pty_process, sim_bus
from protocol import encode_packet
from protocol import instructions as ins

from replay_helpers import CAPTURES


@pytest.fixture(scope="module")
def make_captures():
    """tests/captures/make_captures.py as a module: the request sequences and the generator."""
    spec = importlib.util.spec_from_file_location("make_captures",
                                                  CAPTURES / "make_captures.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def replay_bus(name: str, **kwargs) -> tuple[Bus, ReplayPort]:
    port = ReplayPort(CAPTURES / name, strict=True, **kwargs)
    return Bus(port), port


def test_the_committed_captures_are_what_the_script_makes(make_captures, tmp_path):
    made = make_captures.make(tmp_path)
    assert [p.name for p in made] == list(make_captures.CAPTURES)
    for path in made:
        assert path.read_bytes() == (CAPTURES / path.name).read_bytes(), (
            f"{path.name} differs from a fresh run of make_captures.py: regenerate it "
            f"(python tests/captures/make_captures.py) and say why in the commit")


def test_startup_replays_byte_for_byte_through_the_bus(make_captures):
    bus, port = replay_bus("startup.dxlcap")
    devices, measured = make_captures.startup(bus)
    assert port.replayer.made == port.replayer.requests
    port.close()                                        # strict: nothing left over
    assert sorted(devices) == [*range(1, 21), 111, 112, 200] and len(measured) == 20
    assert (devices[200].model_number, devices[200].firmware) == (0x7300, 19)
    assert (devices[7].model, devices[7].firmware) == ("MX-28", 30)
    assert (devices[111].model_number, devices[111].firmware) == (0x0154, 17)


def test_a_daemon_that_skips_a_step_gets_a_diff_naming_both_packets():
    bus, port = replay_bus("startup.dxlcap", timeout=0.01)
    bus.read(200, 24, 1)
    bus.write(200, 24, b"\x01")
    bus.ping(1)
    with pytest.raises(ReplayMismatch) as info:
        bus.ping(3)                                      # forgot servo 2
    err = info.value
    assert (err.request, err.offset, err.record) == (3, 2, 6) and not err.past_end
    assert "expected: PING id 2" in str(err) and "got:      PING id 3" in str(err)
    assert "[02]" in str(err) and "[03]" in str(err)
    assert "differs:  ID: expected 0x02, got 0x03" in str(err)


def test_walk_cycles_replay_and_decode_as_recorded(make_captures):
    bus, port = replay_bus("walk-cycles.dxlcap")
    faults = make_captures.walk(bus, make_captures.WALK_CYCLES)
    port.close()
    assert len(faults) == make_captures.WALK_CYCLES and not any(faults)


def test_walk_faults_replay_with_the_recorded_silences_and_corruption(make_captures):
    bus, port = replay_bus("walk-faults.dxlcap")
    faults = make_captures.walk(bus, make_captures.FAULT_CYCLES, torque_on=False)
    port.close()          # strict: the Bus reordered its bulk read exactly as when recorded
    assert [k for k, f in enumerate(faults) if 7 in f] == [2, 5, 8, 11]  # every 3rd reply
    assert set(faults[2]) == {*range(7, 21), 111, 112}   # the chain stalled behind 7, but
    assert not any(200 in f for f in faults)             # the CM-730 leads it: never stalled
    assert not any(8 in f for f in faults[3:])      # then 7 went last: it costs only itself
    assert any(f.get(112) is CORRUPT for f in faults)
    assert not any(set(f) & set(range(1, 7)) for f in faults)


def test_the_bus_over_a_capturing_simulator_records_what_it_said(tmp_path):
    path = tmp_path / "live.dxlcap"
    clock = ManualClock()
    sim = open_port("dxlsim://?seed=3&timing=instant", clock=clock, timeout=0.01)
    with CaptureWriter(path, meta={"source": "dxlsim://"}) as writer:
        bus = Bus(CapturingPort(sim, writer))
        assert bus.ping(200).id == 200
        bus.write(200, 24, b"\x01")
        clock.advance(0.3)
        assert bus.read(7, 36, 2).data == (2048).to_bytes(2, "little")
    sim.close()
    ex = group_exchanges(read_capture(path))
    assert [e.request for e in ex] == [ins.ping(200), ins.write(200, 24, b"\x01"),
                                      ins.read(7, 36, 2)]
    assert [b"".join(r.data for r in e.replies) for e in ex] == [
        encode_packet(200, 0), encode_packet(200, 0), encode_packet(7, 0, b"\x00\x08")]
    # and that capture replays the same session
    port = ReplayPort(path, strict=True)
    bus = Bus(port)
    bus.ping(200)
    bus.write(200, 24, b"\x01")
    assert bus.read(7, 36, 2).data == b"\x00\x08"
    port.close()


# A margin for replies from a server that is another process: what arrives, not how fast.
ROOMY_S = 0.5


@pytest.mark.e2e
def test_replay_serve_answers_the_startup_and_exits_0(make_captures):
    with pty_process("replay", str(CAPTURES / "startup.dxlcap"), "--serve", "--strict") as server:
        port = open_port(server.path, timeout=0.5)
        make_captures.startup(Bus(port, latency=ROOMY_S))
        port.close()
        assert server.stop() == 0, server.log_text()
    n = Replayer(read_capture(CAPTURES / "startup.dxlcap")).requests
    assert f"{n} of {n} recorded requests replayed" in server.log_text()


@pytest.mark.e2e
def test_replay_serve_exits_1_with_the_diff_on_a_wrong_request():
    with pty_process("replay", str(CAPTURES / "startup.dxlcap"), "--serve") as server:
        port = open_port(server.path, timeout=0.5)
        try:
            bus = Bus(port, latency=ROOMY_S)
            bus.read(200, 24, 1)
            with pytest.raises(BusError):  # no answer, or the pty gone with the server
                bus.ping(201)
            code = server.wait_exit()
        finally:
            port.close()
        err = server.log_text()
    assert code == 1
    assert "request 1 differs at byte 2" in err
    assert "expected: WRITE id 200 addr 24 dxl_power=1" in err and "got:      PING id 201" in err
    assert "differs:  ID: expected 0xc8, got 0xc9" in err


@pytest.mark.e2e
def test_replay_serve_strict_exits_1_when_requests_remain():
    with pty_process("replay", str(CAPTURES / "startup.dxlcap"), "--serve", "--strict") as server:
        port = open_port(server.path, timeout=0.5)
        Bus(port, latency=ROOMY_S).read(200, 24, 1)
        port.close()
        code = server.stop()
    assert code == 1
    n = Replayer(read_capture(CAPTURES / "startup.dxlcap")).requests
    assert (f"strict: {n - 1} of {n} recorded requests not made; the next is request 1"
            in server.log_text())


@pytest.mark.e2e
def test_capture_command_records_a_session_through_its_proxy(make_captures, tmp_path):
    """`darwind capture` in front of `darwind replay --serve`: the new capture holds the old."""
    out = tmp_path / "recorded.dxlcap"
    with pty_process("replay", str(CAPTURES / "startup.dxlcap"), "--serve", "--strict") as server:
        with pty_process("capture", "--port", server.path, "-o", str(out), "--meta",
                         "robot=test") as proxy:
            port = open_port(proxy.path, timeout=0.5)
            make_captures.startup(Bus(port, latency=ROOMY_S))
            port.close()
        device = server.path
    reader = read_capture(out)
    recorded = group_exchanges(reader)
    original = group_exchanges(read_capture(CAPTURES / "startup.dxlcap"))
    assert [e.request for e in recorded] == [e.request for e in original]
    assert [b"".join(r.data for r in e.replies) for e in recorded] == \
        [b"".join(r.data for r in e.replies) for e in original]
    assert reader.header.meta["robot"] == "test" and reader.header.meta["source"] == device


@pytest.mark.e2e
@pytest.mark.parametrize("far_end", ["sim-bus pty", "dxlsim URL"])
def test_capture_command_records_the_simulator_like_the_committed_startup(make_captures,
                                                                          tmp_path, far_end):
    """A live start-up through `darwind capture` has the committed capture's bytes, both ways."""
    out = tmp_path / "live.dxlcap"
    with contextlib.ExitStack() as stack:
        if far_end == "sim-bus pty":
            real = stack.enter_context(sim_bus("--seed", "2014", "--boot-ms", "0",
                                               realtime=True)).path
        else:
            real = "dxlsim://?seed=2014&boot_ms=0"
        with pty_process("capture", "--port", real, "-o", str(out)) as proxy:
            port = open_port(proxy.path, timeout=0.5)
            make_captures.startup(Bus(port, latency=ROOMY_S))
            port.close()
    live = group_exchanges(read_capture(out))
    committed = group_exchanges(read_capture(CAPTURES / "startup.dxlcap"))
    assert [e.request for e in live] == [e.request for e in committed]
    assert [b"".join(r.data for r in e.replies) for e in live] == \
        [b"".join(r.data for r in e.replies) for e in committed]
