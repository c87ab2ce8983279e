"""Fault injection: dropped, corrupted and delayed replies, raised error bits, vanishing devices."""

from __future__ import annotations

import math

import pytest
from sim_helpers import Wire, robot

from darwind.sim import ALL, Rate, SimConfig, Window, config_from_options
from darwind.sim.config import Fall
from protocol import Packet
from protocol import instructions as ins
from protocol.errors import StatusError
from protocol.tables.mx28 import MX28


def _answered(wire: Wire, device_id: int, n: int) -> list[bool]:
    out = []
    for _ in range(n):
        got = wire.tx(ins.ping(device_id))
        out.append(bool(got))
        wire.wait(0.001)
    return out


def test_drop_with_a_probability_is_seeded_and_per_device() -> None:
    pattern = _answered(Wire(robot(power="on", seed="5", drop="7:0.5")), 7, 400)
    assert 150 < pattern.count(False) < 250
    assert pattern == _answered(Wire(robot(power="on", seed="5", drop="7:0.5")), 7, 400)
    assert pattern != _answered(Wire(robot(power="on", seed="6", drop="7:0.5")), 7, 400)
    assert all(_answered(Wire(robot(power="on", seed="5", drop="7:0.5")), 8, 50))


def test_drop_every_nth_reply() -> None:
    pattern = _answered(Wire(robot(power="on", drop="3:1/3")), 3, 9)
    assert pattern == [True, True, False] * 3


def test_drop_for_every_device() -> None:
    wire = Wire(robot(power="on", drop="*:1/1"))
    assert not any(wire.tx(ins.ping(i)) for i in (1, 20, 200, 111))


def test_the_device_still_executes_what_it_does_not_answer() -> None:
    wire = Wire(robot(power="on", drop="4:1/1"))
    assert wire.tx(ins.write(4, MX28["led"].address, b"\x01")) == []
    assert wire.robot.servos[4].get("led") == 1


def test_a_dropped_bulk_read_reply_stalls_the_devices_after_it() -> None:
    wire = Wire(robot(power="on", drop="2:1/1"))
    got = wire.tx(ins.bulk_read([(1, 36, 2), (2, 36, 2), (3, 36, 2)]))
    assert [p.id for p in got] == [1]


def test_corrupt_flips_a_byte_and_a_bulk_read_goes_on_after_it() -> None:
    wire = Wire(robot(power="on", seed="2", corrupt="5:1/1"))
    for _ in range(20):
        got = wire.tx(ins.bulk_read([(1, 36, 2), (5, 36, 2), (2, 36, 2)]))
        valid = [p.id for p in got if isinstance(p, Packet)]
        assert valid[0] == 1 and valid[-1] == 2 and 5 not in valid


def test_corrupt_reaches_the_wire_as_one_changed_byte() -> None:
    clean = Wire(robot(power="on")).send(ins.read(5, 0, 4))[0].data
    dirty = Wire(robot(power="on", corrupt="5:1/1")).send(ins.read(5, 0, 4))[0].data
    assert len(dirty) == len(clean) and sum(a != b for a, b in zip(clean, dirty)) == 1


def test_delay_postpones_replies() -> None:
    def arrival(**options: str) -> float:
        wire = Wire(robot(power="on", **options))
        return wire.send(ins.ping(6))[0].at

    base = arrival()
    assert arrival(delay_us="300") == pytest.approx(base + 300e-6)
    assert arrival(delay="6:1000") == pytest.approx(base + 1e-3)
    assert arrival(delay="7:1000") == pytest.approx(base)


def test_a_delayed_device_pushes_back_the_bulk_read_chain() -> None:
    entries = [(1, 36, 2), (2, 36, 2), (3, 36, 2)]
    plain = Wire(robot(power="on")).send(ins.bulk_read(entries))
    slow = Wire(robot(power="on", delay="2:800")).send(ins.bulk_read(entries))
    assert slow[0].at == pytest.approx(plain[0].at)
    assert [s.at - p.at for s, p in zip(slow[1:], plain[1:])] == pytest.approx([800e-6] * 2)


def test_raised_error_bits_show_in_every_status_and_trip_alarm_shutdown() -> None:
    wire = Wire(robot(power="on", errors="7:OVERLOAD"))
    assert wire.one(ins.ping(7)).error == StatusError.OVERLOAD
    assert wire.one(ins.ping(8)).error == 0
    assert wire.write(7, "torque_enable", 1) == StatusError.OVERLOAD
    wire.wait(0.01)
    assert wire.read(7, "torque_enable") == 0          # overload is in alarm shutdown (36)
    del wire.robot.faults.errors[7]
    assert wire.one(ins.ping(7)).error == 0
    assert wire.write(7, "torque_limit", 1023) == 0
    assert wire.write(7, "torque_enable", 1) == 0
    wire.wait(0.01)
    assert wire.read(7, "torque_enable") == 1


def test_raised_error_bits_outside_alarm_shutdown_keep_the_torque() -> None:
    wire = Wire(robot(power="on", errors="7:ANGLE_LIMIT|RANGE"))
    assert wire.write(7, "torque_enable", 1) == StatusError.ANGLE_LIMIT | StatusError.RANGE
    wire.wait(0.01)
    assert wire.robot.servos[7].get("torque_enable") == 1


def test_raised_error_bits_show_in_bulk_read_replies() -> None:
    wire = Wire(robot(power="on", errors="112:0x20"))
    got = wire.tx(ins.bulk_read([(200, 30, 1), (112, 26, 10)]))
    assert [p.error for p in got] == [0, StatusError.OVERLOAD]


def test_a_device_vanishes_and_reappears_with_its_state() -> None:
    wire = Wire(robot(power="on", vanish="9@0.1-0.2"))
    assert wire.write(9, "led", 1) == 0
    wire.now = 0.15
    assert wire.tx(ins.ping(9)) == []
    wire.send(ins.write(9, MX28["goal_position"].address, b"\x00\x01"))  # not heard
    wire.now = 0.25
    assert wire.read(9, "led") == 1
    assert wire.read(9, "goal_position") == 2048


def test_a_device_vanished_for_good() -> None:
    wire = Wire(robot(power="on", vanish="9"))
    assert wire.tx(ins.ping(9)) == []
    wire.wait(1000.0)
    assert wire.tx(ins.ping(9)) == []
    assert wire.one(ins.ping(10)).id == 10


def test_vanish_can_be_switched_at_run_time() -> None:
    wire = Wire(robot(power="on"))
    wire.robot.faults.vanish[200] = [Window()]
    assert wire.tx(ins.ping(200)) == []
    wire.robot.faults.vanish.clear()
    assert wire.one(ins.ping(200)).id == 200


def test_the_port_unplug_windows_are_reported_to_transports() -> None:
    sim = robot(unplug="1-2,5")
    assert [sim.port_present(t) for t in (0.5, 1.5, 3.0, 6.0)] == [True, False, True, False]
    assert sim.faults.next_unplug_edge(0.5) == 1.0
    assert sim.faults.next_unplug_edge(2.5) == 5.0
    assert sim.faults.next_unplug_edge(5.5) == math.inf


def test_options_parse_into_the_fault_config() -> None:
    config = config_from_options({
        "seed": ["9"], "drop": ["7:0.25,9:1/4"], "corrupt": ["*:0.01"], "delay_us": ["20"],
        "delay": ["200:5"], "errors": ["7:OVERLOAD|OVERHEATING", "8:0x01"],
        "vanish": ["9", "10@1.5-3"], "unplug": ["4-6"], "firmware": ["11:29"], "power": ["on"],
        "voltage": ["11.1"], "boot_ms": ["300"], "fall": ["Forward@2.5"]})
    faults = config.faults
    assert config.seed == 9 and config.power and config.voltage == 11.1
    assert config.boot_s == pytest.approx(0.3)
    assert faults.drop == {7: Rate(probability=0.25), 9: Rate(every=4)}
    assert faults.corrupt == {ALL: Rate(probability=0.01)}
    assert (faults.delay_us, faults.delay) == (20.0, {200: 5.0})
    assert faults.errors == {7: StatusError.OVERLOAD | StatusError.OVERHEATING, 8: 1}
    assert faults.vanish == {9: [Window()], 10: [Window(1.5, 3.0)]}
    assert faults.unplug == [Window(4.0, 6.0)]
    assert config.firmware == {11: 29}
    assert faults.fall == Fall("forward", 2.5)
    assert config_from_options({"fall": ["sideways"]}).faults.fall == Fall("sideways", 0.0)
    assert SimConfig().faults == type(faults)()


@pytest.mark.parametrize("name, value, words", [
    ("drop", "7:1.5", "outside 0..1"), ("drop", "7:1/0", "N >= 1"), ("drop", "7", "ID:RATE"),
    ("errors", "7:FOO", "unknown status bit"), ("vanish", "9@3-1", "ends before"),
    ("delay", "300:5", "out of range"), ("firmware", "111:29", "servos 1..20"),
    ("firmware", "3:256", "one-byte register"), ("fall", "up@2", "not one of forward"),
    ("fall", "forward@-1", "before the robot started"), ("fall", "forward@soon", "DIR"),
    ("power", "maybe", "on or off"), ("nonsense", "1", "unknown simulator option")])
def test_bad_options_are_refused_with_a_message_naming_them(name: str, value: str,
                                                           words: str) -> None:
    with pytest.raises(ValueError, match=words):
        config_from_options({name: [value]})
