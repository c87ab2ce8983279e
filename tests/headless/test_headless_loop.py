"""The loop driven by the robot's own buttons, showing its state on the LEDs, and cutting off a
spent battery, cycle by cycle on the simulated robot.

The loop runs in this thread on the in-process simulated bus (``dxlsim://``), one
``Loop.cycle()`` at a time without its ticker, so that "a second" is 125 cycles whatever the
machine's speed; the test holds the CM-730's buttons down by setting its button register between
cycles and reads back what the loop wrote to its LED registers. The end-to-end runs over a pty
are in test_headless_e2e.py.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
from typing import Any, Callable, Iterator

import pytest

import darwind.sim  # noqa: F401  (registers dxlsim://, the simulated robot the loop runs on)
from darwind.control.replies import reply
from darwind.behaviour.buttons import MODE, START, START_LONG
from darwind.behaviour.leds import PANEL_PATTERNS, colour
from darwind.bus import Bus, open_port
from darwind.config import load_config
from darwind.loop import CommandError, Loop
from darwind.mailbox import Latest
from darwind.robot.body import BodyIO
from darwind.robot.calibration import load_calibration
from darwind.robot.joints import JOINTS
from darwind.sim.config import Ramp
from darwind.sim.robot import SimulatedRobot
from darwind.startup import bring_up
from darwind.telemetry.record import FAULT_BITS
from darwind.vision.observation import Detection, Observation, Status
from protocol.tables.cm730 import BUTTON_MODE, BUTTON_START

CYCLES_PER_S = 125
CONFIG = load_config(None)
GREEN, BLUE, RED = colour(0, 255, 0), colour(0, 0, 255), colour(255, 0, 0)
ORANGE = colour(255, 128, 0)


@dataclasses.dataclass
class Rig:
    """The loop and the simulated robot under it."""

    loop: Loop
    robot: SimulatedRobot
    bus: Bus

    def run(self, seconds: float, buttons: int = 0) -> None:
        """Run cycles for `seconds` of loop time with the button register at `buttons`."""
        self.robot.cm730.buttons = buttons
        for _ in range(round(seconds * CYCLES_PER_S)):
            self.loop.cycle()

    def press(self, bit: int, seconds: float = 0.2) -> None:
        """Hold a button for `seconds`, then let go for as long again."""
        self.run(seconds, bit)
        self.run(0.2)

    def until(self, condition: Callable[[], Any], seconds: float, what: str) -> int:
        """Cycles until `condition()`; fail naming `what` after `seconds` of loop time."""
        for k in range(round(seconds * CYCLES_PER_S)):
            if condition():
                return k
            self.loop.cycle()
        raise AssertionError(f"no {what} within {seconds:g} s of loop time")

    @property
    def leds(self) -> tuple[int, int, int]:
        """What the CM-730's LED registers hold: panel, head, eye."""
        return self.robot.cm730.leds

    def volts(self, volts: float) -> None:
        """The supply steps to `volts` now."""
        self.robot.faults.voltage_ramps[:] = [Ramp(volts, 0.0, 0.0)]


@contextlib.contextmanager
def make_rig(motions: Any = None, **changes: Any) -> Iterator[Rig]:
    """A loop on the simulated robot with `changes` to daemon.yaml's loop configuration (and
    `motions`, default the shipped ones), standing in mode idle."""
    config = CONFIG.loop_config
    config = dataclasses.replace(config, startup_move_s=2.0, **changes)
    port = open_port("dxlsim://")
    bus = Bus(port, latency=CONFIG.bus_latency_s)
    body = BodyIO(load_calibration(), JOINTS, feet=True)
    devices, measured = bring_up(bus, body, boot_wait_s=CONFIG.boot_wait_s, p_gain=CONFIG.p_gain)
    loop = Loop(bus, body, config, vision=Latest(), motions=motions)
    loop.devices = devices
    loop.begin(measured)
    rig = Rig(loop, port.robot, bus)
    rig.until(lambda: loop.ready, 5.0, "standing after start-up")
    assert loop.mode == "idle"
    try:
        yield rig
    finally:
        port.close()


@pytest.fixture
def rig() -> Iterator[Rig]:
    """A loop on the simulated robot, standing in mode idle, buttons and LEDs as daemon.yaml."""
    with make_rig() as standing:
        yield standing


def test_mode_selects_start_walks_and_start_again_stops(rig: Rig) -> None:
    loop = rig.loop
    assert rig.leds == (PANEL_PATTERNS[0], 0, GREEN)          # idle selected, ready
    rig.press(BUTTON_MODE)
    assert loop.menu.selected == "walk" and rig.leds[0] == PANEL_PATTERNS[1]
    assert loop.mode == "idle" and not loop.cpg.walking        # selecting starts nothing
    rig.press(BUTTON_START)
    assert loop.mode == "walk" and loop.cpg.walking and rig.leds[2] == BLUE
    rig.run(1.0)
    rig.press(BUTTON_START)
    assert loop.mode == "idle" and not loop.cpg.walking        # ramping down
    assert rig.leds[2] == BLUE                                 # still moving
    rig.until(lambda: loop.cpg.stopped, 10.0, "the walk's ramp-down")
    rig.run(0.02)
    assert rig.leds == (PANEL_PATTERNS[1], 0, GREEN)          # walk still selected, ready
    status = reply(loop.status())
    assert status["buttons"]["selected"] == "walk" and status["buttons"]["events"] == 3
    assert status["leds"] == {"enabled": True, "panel": PANEL_PATTERNS[1], "head": 0,
                              "eye": GREEN, "eyes": "ready", "ball": False}


def test_mode_cycles_the_list_and_stops_a_running_mode_back_to_the_first(rig: Rig) -> None:
    loop = rig.loop
    seen = []
    for _ in range(3):
        rig.press(BUTTON_MODE)
        seen.append((loop.menu.selected, rig.leds[0]))
    assert seen == [("walk", 0x01), ("ball_follow", 0x02), ("idle", 0x07)]
    rig.press(BUTTON_MODE)
    rig.press(BUTTON_MODE)
    rig.press(BUTTON_START)                      # ball following, as selected
    assert loop.mode == "ball_follow"
    rig.press(BUTTON_MODE)                       # MODE while it runs: stopped, back to idle
    assert loop.mode == "idle" and loop.menu.selected == "idle" and rig.leds[0] == 0x07


def test_a_held_button_does_nothing_until_released(rig: Rig) -> None:
    loop = rig.loop
    rig.run(1.5, BUTTON_MODE)
    assert loop.menu.selected == "idle" and loop.buttons.held == 1
    rig.run(0.1)
    assert loop.menu.selected == "walk"
    record = loop.ring.latest()
    assert record["button_event"] == MODE and record["button_events"] == 1
    assert record["buttons"] == 0 and list(record["leds"]) == [0x01, 0, GREEN]


def test_start_held_two_seconds_is_the_safe_state_at_once(rig: Rig) -> None:
    loop = rig.loop
    rig.press(BUTTON_MODE)
    rig.press(BUTTON_START)
    assert loop.cpg.walking
    rig.robot.cm730.buttons = BUTTON_START
    held = rig.until(lambda: loop.mode == "safe", 3.0, "the safe state")
    assert held / CYCLES_PER_S == pytest.approx(2.0, abs=0.05)   # while still held
    assert loop.faults & FAULT_BITS["estop"] and "START held 2 s" in loop.fault_text["estop"]
    assert loop.ring.latest()["button_event"] == START_LONG
    rig.run(0.5, BUTTON_START)
    rig.run(0.3)                                  # the release is nothing more
    assert loop.buttons.last == START_LONG and loop.mode == "safe"
    assert rig.leds[2] == RED
    rig.press(BUTTON_START)                       # a short START stands it up again
    assert loop.buttons.last == START and loop.mode == "starting"
    rig.until(lambda: loop.mode == "idle", 5.0, "standing up")
    assert not loop.faults & FAULT_BITS["estop"]


def test_start_while_standing_up_is_refused_and_the_eyes_blink(rig: Rig, caplog) -> None:
    loop = rig.loop
    loop.estop()
    rig.run(1.0)
    loop.set_mode("idle")
    eyes = set()
    for _ in range(CYCLES_PER_S):
        loop.cycle()
        eyes.add(rig.leds[2])
    assert eyes == {0, GREEN} and loop.mode == "starting"
    rig.press(BUTTON_START)
    assert "still standing up" in caplog.text


def test_buttons_switched_off_are_ignored() -> None:
    off = dataclasses.replace(CONFIG.loop_config.buttons, enabled=False)
    with make_rig(buttons=off) as rig:
        rig.press(BUTTON_MODE)
        rig.press(BUTTON_START)
        rig.run(2.5, BUTTON_START)
        assert rig.loop.mode == "idle" and rig.loop.buttons.count == 0
        assert reply(rig.loop.status())["buttons"]["enabled"] is False


def test_leds_switched_off_are_never_written() -> None:
    off = dataclasses.replace(CONFIG.loop_config.leds, enabled=False)
    with make_rig(leds=off) as rig:
        rig.press(BUTTON_MODE)
        assert rig.leds == (0, 0, 0) and rig.loop.menu.selected == "walk"


def test_an_led_change_rides_in_the_cycle_s_one_write(rig: Rig) -> None:
    totals = rig.bus.totals
    rig.run(0.1)
    before = (totals.transactions, totals.frames_sent, totals.tx_bytes)
    rig.run(1.0)                                  # nothing changes: goals only
    quiet = tuple(b - a for a, b in zip(before, (totals.transactions, totals.frames_sent,
                                                 totals.tx_bytes)))
    assert quiet[:2] == (CYCLES_PER_S, CYCLES_PER_S)
    per_cycle = quiet[2] / CYCLES_PER_S
    before = (totals.transactions, totals.frames_sent, totals.tx_bytes)
    rig.robot.cm730.buttons = BUTTON_MODE
    rig.run(0.2, BUTTON_MODE)
    rig.run(0.8)                                  # one LED change (the panel) in this second
    busy = tuple(b - a for a, b in zip(before, (totals.transactions, totals.frames_sent,
                                                totals.tx_bytes)))
    assert busy[:2] == (CYCLES_PER_S, CYCLES_PER_S)           # no second transaction, ever
    assert busy[2] == per_cycle * CYCLES_PER_S + 8            # WRITE of one byte: 8 bytes
    assert rig.leds[0] == PANEL_PATTERNS[1]


def test_the_head_shows_the_ball(rig: Rig) -> None:
    loop = rig.loop
    ball = Observation(0.0, Status.BALL, Detection((100.0, 120.0), 12.0, 5.0, 0.0, 450, 0.95))
    for _ in range(8):
        loop.vision.put(ball)
        rig.run(4 / CYCLES_PER_S)
    assert rig.leds[1] == ORANGE
    for _ in range(8):
        loop.vision.put(Observation(0.0, Status.NO_BALL))
        rig.run(4 / CYCLES_PER_S)
    assert rig.leds[1] == 0


def test_a_fault_shows_on_the_eyes(rig: Rig) -> None:
    rig.volts(10.3)                               # under 10.5 V: low, not cut off
    rig.run(2.0)
    assert rig.loop.faults & FAULT_BITS["low_voltage"] and rig.leds[2] == colour(255, 255, 0)
    rig.volts(12.0)
    rig.run(3.0)
    assert not rig.loop.faults & FAULT_BITS["low_voltage"] and rig.leds[2] == GREEN


def test_the_battery_cutoff_finishes_the_step_crouches_and_switches_torque_off(
        rig: Rig, caplog) -> None:
    loop = rig.loop
    loop.walk_start()
    rig.run(2.0)
    rig.volts(9.7)
    tripped = rig.until(lambda: loop.faults & FAULT_BITS["battery_cutoff"], 8.0, "the cut-off")
    # the 0.5 s filter crosses 10 V from 12 V after 0.5 ln(2.3 / 0.3) s, then 5 s held
    assert tripped / CYCLES_PER_S == pytest.approx(5.0 + 0.5 * math.log(2.3 / 0.3), abs=0.05)
    assert not loop.cpg.walking and loop.mode == "walk"        # the walk ramps down first
    assert "cut-off" in reply(loop.status())["faults"]["battery_cutoff"]
    rig.until(lambda: loop.mode == "safe", 10.0, "the crouch after the ramp-down")
    assert loop.cpg.stopped and loop.torque
    rig.until(lambda: not loop.torque, 3.0, "torque off after the crouch")
    assert all(s.get("torque_enable") == 0 for s in rig.robot.servos.values())
    eyes = set()
    for _ in range(CYCLES_PER_S):
        loop.cycle()
        eyes.add(rig.leds[2])
    assert eyes == {0, RED}                                    # the cut-off blinks
    assert "battery cut-off: torque off" in caplog.text
    status = reply(loop.status())
    assert status["battery"]["cutoff"] and status["mode"] == "safe"
    for refused in (loop.walk_start, lambda: loop.set_mode("idle"),
                    lambda: loop.set_torque(True)):
        with pytest.raises(CommandError, match="cut-off"):
            refused()
    rig.volts(10.8)                               # a rested LiPo: still cut off
    rig.run(3.0)
    assert loop.battery.cutoff
    rig.press(BUTTON_START)                       # nor does START stand it up
    assert loop.mode == "safe" and "cut-off" in caplog.text
    rig.volts(12.0)                               # the supply plugged in
    rig.run(3.0)
    assert not loop.faults & FAULT_BITS["battery_cutoff"]
    assert reply(loop.set_mode("idle")) == {"mode": "starting", "then": "idle"}


def test_no_walk_under_the_cutoff_even_before_it_trips(rig: Rig) -> None:
    rig.volts(9.9)
    rig.run(2.0)
    assert not rig.loop.battery.cutoff
    with pytest.raises(CommandError, match="under the 10 V cut-off"):
        rig.loop.walk_start()
    rig.press(BUTTON_MODE)
    rig.press(BUTTON_START)                       # the button is refused the same way
    assert not rig.loop.cpg.walking
