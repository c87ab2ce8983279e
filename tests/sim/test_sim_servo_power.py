"""CM-730 DXL power gating and the MX-28 servo model."""

from __future__ import annotations

import pytest
from sim_helpers import Wire, powered, robot

from darwind.sim.devices import MX28_MAX_RPM_AT_12V, RATE_AT_P32
from protocol import instructions as ins
from protocol.errors import StatusError
from protocol.tables.mx28 import MX28, RESOLUTION

MAX_SPEED = MX28_MAX_RPM_AT_12V * RESOLUTION / 60.0   # counts/s at 12 V


def test_a_cold_robot_has_only_the_cm730_on_the_bus() -> None:
    wire = Wire(robot())
    assert wire.one(ins.ping(200)).id == 200
    assert wire.tx(ins.ping(1)) == []
    assert wire.tx(ins.ping(111)) == []
    assert wire.read(200, "dxl_power") == 0


def test_dxl_power_on_boots_the_servos_and_fsrs_after_the_boot_delay() -> None:
    wire = Wire(robot(boot_ms="150"))
    assert wire.write(200, "dxl_power", 1) == 0
    wire.wait(0.1)
    assert wire.tx(ins.ping(1)) == []              # still booting
    wire.wait(0.06)
    assert [wire.one(ins.ping(i)).id for i in (1, 20, 111, 112)] == [1, 20, 111, 112]


def test_dxl_power_off_silences_servos_and_resets_their_ram() -> None:
    wire = powered()
    wire.write(1, "return_delay_time", 0)          # EEPROM: survives
    wire.write(1, "torque_enable", 1)              # RAM: lost
    wire.write(1, "goal_position", 3000)
    wire.wait(0.5)
    wire.write(200, "dxl_power", 0)
    assert wire.tx(ins.ping(1)) == []
    wire.write(200, "dxl_power", 1)
    wire.wait(0.3)
    assert wire.read(1, "torque_enable") == 0
    assert wire.read(1, "return_delay_time") == 0
    assert wire.read(1, "goal_position") == wire.read(1, "present_position") == 3000


def test_power_on_option_starts_booted() -> None:
    wire = powered()
    assert wire.read(200, "dxl_power") == 1
    assert wire.one(ins.ping(7)).id == 7


def test_goal_approach_is_rate_limited_at_full_speed() -> None:
    wire = powered()
    wire.write(1, "torque_enable", 1)
    wire.write(1, "goal_position", 4000)
    start = wire.now
    wire.wait(0.1)
    moved = wire.read(1, "present_position") - 2048
    assert moved == pytest.approx(MAX_SPEED * (wire.now - start), abs=3)
    assert wire.read(1, "moving") == 1


def test_moving_speed_limits_the_rate() -> None:
    wire = powered()
    wire.write(2, "torque_enable", 1)
    wire.write(2, "moving_speed", 100)             # 11.4 rpm
    wire.write(2, "goal_position", 1000)
    start = wire.now
    wire.wait(0.2)
    moved = 2048 - wire.read(2, "present_position")
    rate = 100 * MX28["moving_speed"].scale * RESOLUTION / 60.0
    assert moved == pytest.approx(rate * (wire.now - start), abs=3)
    speed = wire.read(2, "present_speed")
    assert speed & 0x400                            # moving CW (counts falling)
    assert speed & 0x3FF == pytest.approx(100, abs=2)


def test_small_steps_settle_first_order_with_the_p_gain() -> None:
    def error_after(p_gain: int, seconds: float) -> float:
        wire = powered()
        wire.write(3, "p_gain", p_gain)
        wire.write(3, "torque_enable", 1)
        wire.write(3, "goal_position", 2048 + 60)   # small: never rate limited
        wire.wait(seconds)
        wire.robot.advance(wire.now)
        return 2048 + 60 - wire.robot.servos[3].position

    assert error_after(32, 0.025) == pytest.approx(60 * 2.718 ** -1.0, rel=0.05)
    assert error_after(16, 0.050) == pytest.approx(60 * 2.718 ** -1.0, rel=0.05)  # half as fast
    assert error_after(0, 0.5) == pytest.approx(60)                             # P 0 holds nothing
    assert RATE_AT_P32 == pytest.approx(40.0)


def test_the_servo_reaches_its_goal_and_comes_to_rest() -> None:
    wire = powered()
    wire.write(4, "torque_enable", 1)
    wire.write(4, "goal_position", 1500)
    wire.wait(1.0)
    assert wire.read(4, "present_position") == 1500
    assert wire.read(4, "present_speed") == 0
    assert wire.read(4, "present_load") == 0
    assert wire.read(4, "moving") == 0


def test_load_reports_the_p_scaled_error_with_its_direction() -> None:
    wire = powered()
    wire.write(5, "torque_enable", 1)
    wire.write(5, "goal_position", 2048 - 20)
    load = wire.read(5, "present_load")
    assert load & 0x400 and 0 < load & 0x3FF <= 1023


def test_torque_off_leaves_the_joint_where_it_is() -> None:
    wire = powered()
    wire.write(6, "goal_position", 3000)
    wire.wait(0.5)
    assert wire.read(6, "present_position") == 2048
    wire.write(6, "torque_enable", 1)
    wire.wait(0.05)
    wire.write(6, "torque_enable", 0)
    held = wire.read(6, "present_position")
    wire.wait(0.5)
    assert wire.read(6, "present_position") == held != 2048


def test_voltage_and_temperature_are_reported() -> None:
    wire = Wire(robot(power="on", voltage="11.1"))
    assert wire.read(7, "present_voltage") == 111
    assert wire.read(200, "present_voltage") == 111
    assert wire.read(111, "present_voltage") == 111
    assert wire.read(7, "present_temperature") == 36


def test_supply_outside_the_voltage_limits_raises_input_voltage() -> None:
    wire = Wire(robot(power="on", voltage="16.5"))
    assert wire.one(ins.ping(7)).error == StatusError.INPUT_VOLTAGE


def test_a_servo_heats_under_sustained_load_until_alarm_shutdown() -> None:
    wire = powered()
    wire.write(8, "temperature_limit", 40)
    wire.write(8, "torque_enable", 1)
    wire.write(8, "moving_speed", 1)               # 0.114 rpm: minutes of full load
    wire.write(8, "goal_position", 4000)
    errors = []
    while not errors or not errors[-1] and len(errors) < 20:
        wire.wait(10.0)
        errors.append(wire.one(ins.ping(8)).error)
    assert errors[0] == 0
    assert errors[-1] == StatusError.OVERHEATING
    assert wire.read(8, "present_temperature") > 40
    assert wire.read(8, "torque_enable") == 0      # overheating is in alarm shutdown (36)
    assert wire.read(8, "torque_limit") == 0
    wire.wait(120.0)                               # unloaded, it cools: a condition, not a latch
    assert wire.one(ins.ping(8)).error == 0
