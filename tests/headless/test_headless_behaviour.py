"""The pure parts of running without a laptop, stepped by dt: the buttons' debouncing, release
edges and long press, the mode menu and START's decision, the LEDs' values and the one write
that updates them, the battery's warning and latched cut-off."""

from __future__ import annotations

import math

import pytest

from darwind.behaviour.battery import (CLEARED, STEADY, TRIPPED, BatteryConfig,
                                       BatteryMonitor)
from darwind.behaviour.buttons import (BEGIN, BUSY, MODE, NONE, STAND_UP, START, START_LONG,
                                       STOP, ButtonConfig, Buttons, ModeMenu, menu_motion,
                                       start_action, unknown_motions)
from darwind.behaviour.leds import (BLINK_S, CUTOFF, FAULT, PANEL_PATTERNS, READY, SAFE,
                                    STARTING, WALKING, LedConfig, Leds, colour, eye_state)
from protocol.tables.cm730 import CM730

DT = 0.008
BUTTONS = ButtonConfig(enabled=True, debounce_s=0.03, long_press_s=2.0,
                       modes=("idle", "walk", "ball_follow"))


def press(buttons: Buttons, seconds: float, mode: bool = False, start: bool = False,
          then_release: float = 0.2) -> list[int]:
    """Hold the buttons for `seconds`, then release them for `then_release`; every event."""
    events = [buttons.step(mode, start, DT) for _ in range(round(seconds / DT))]
    events += [buttons.step(False, False, DT) for _ in range(round(then_release / DT))]
    return [e for e in events if e != NONE]


def test_a_press_counts_once_on_its_release_not_while_held() -> None:
    buttons = Buttons(BUTTONS)
    held = [buttons.step(False, True, DT) for _ in range(round(1.0 / DT))]
    assert set(held) == {NONE} and buttons.held == 2      # held a second: nothing yet
    released = [buttons.step(False, False, DT) for _ in range(10)]
    assert [e for e in released if e] == [START]
    assert buttons.count == 1 and buttons.last == START and buttons.held == 0


def test_bounces_shorter_than_the_debounce_are_not_presses() -> None:
    buttons = Buttons(BUTTONS)
    events = []
    for _ in range(20):               # a contact chattering every other cycle
        events += [buttons.step(True, False, DT), buttons.step(False, False, DT)]
    events += [buttons.step(False, False, DT) for _ in range(20)]
    assert set(events) == {NONE} and buttons.count == 0
    # a press whose release bounces is one press
    buttons.step(True, False, DT)
    events = [buttons.step(True, False, DT) for _ in range(10)]
    for raw in (False, True, False, True) + (False,) * 10:
        events.append(buttons.step(raw, False, DT))
    assert [e for e in events if e] == [MODE]


def test_a_reading_missing_keeps_the_last_one() -> None:
    buttons = Buttons(BUTTONS)
    events = [buttons.step(False, True, DT) for _ in range(10)]
    events += [buttons.step(None, None, DT) for _ in range(50)]   # the CM-730 unheard 0.4 s
    assert buttons.held == 2
    events += [buttons.step(False, False, DT) for _ in range(10)]
    assert [e for e in events if e] == [START]


def test_a_long_start_fires_at_two_seconds_while_held_and_its_release_is_nothing() -> None:
    buttons = Buttons(BUTTONS)
    events = [buttons.step(False, True, DT) for _ in range(round(3.0 / DT))]
    fired = [k for k, e in enumerate(events) if e]
    assert [events[k] for k in fired] == [START_LONG]
    assert fired[0] * DT == pytest.approx(2.0, abs=DT)   # counted from the first raw reading
    after = [buttons.step(False, False, DT) for _ in range(20)]
    assert set(after) == {NONE}
    assert press(buttons, 1.9, start=True) == [START]          # just under: a short press
    assert press(buttons, 2.5, mode=True) == [MODE]            # MODE has no long press


def test_the_menu_cycles_and_mode_while_running_stops_and_goes_back_to_the_first() -> None:
    menu = ModeMenu(BUTTONS.modes)
    assert menu.selected == "idle"
    assert [menu.on_mode(False) or menu.selected for _ in range(4)] == \
        ["walk", "ball_follow", "idle", "walk"]
    menu.on_mode(False)
    assert menu.selected == "ball_follow"
    assert menu.on_mode(True) is True and menu.selected == "idle"


@pytest.mark.parametrize("selected, mode, walking, action", [
    ("walk", "idle", False, BEGIN), ("walk", "walk", True, STOP), ("walk", "walk", False, BEGIN),
    ("ball_follow", "idle", False, BEGIN), ("ball_follow", "ball_follow", False, STOP),
    ("ball_follow", "walk", True, BEGIN), ("idle", "walk", True, BEGIN),
    ("idle", "idle", False, BEGIN), ("walk", "safe", False, STAND_UP),
    ("ball_follow", "starting", False, BUSY)])
def test_what_start_does(selected: str, mode: str, walking: bool, action: str) -> None:
    assert start_action(selected, mode, walking) == action


@pytest.mark.parametrize("mode, walking, playing, action", [
    ("idle", False, False, BEGIN),       # plays it
    ("walk", False, False, BEGIN),       # from a stopped walk too (a walking one refuses)
    ("motion", False, True, STOP),       # START again: stopped where it is
    ("motion", False, False, BEGIN),     # a get-up, not a motion: refused as a play would be
    ("walk", True, False, BEGIN),        # refused by the play: not while walking
    ("safe", False, False, STAND_UP), ("starting", False, False, BUSY)])
def test_what_start_does_with_a_motion_entry(mode: str, walking: bool, playing: bool,
                                             action: str) -> None:
    assert start_action("motion:wave", mode, walking, playing) == action


def test_a_motion_entry_names_its_motion_and_unknown_ones_are_found() -> None:
    assert menu_motion("motion:wave") == "wave" and menu_motion("walk") is None
    modes = ("idle", "motion:wave", "walk", "motion:bow")
    assert unknown_motions(modes, {"wave", "getup_front"}) == ["motion:bow"]
    assert unknown_motions(modes, {"wave", "bow"}) == []


# ---- LEDs -------------------------------------------------------------------------------------

LEDS = LedConfig(enabled=True, ready=(0, 255, 0), walking=(0, 0, 255), fault=(255, 255, 0),
                 safe=(255, 0, 0), ball=(255, 128, 0))
PANEL, HEAD, EYE = (CM730[n].address for n in ("led_panel", "led_head", "led_eye"))


def test_colours_are_the_framework_s_15_bit_ones() -> None:
    assert colour(255, 128, 0) == 0x021F          # the framework's orange at Connect
    assert colour(0, 255, 0) == 0x03E0            # its green at Disconnect
    assert colour(255, 255, 255) == 0x7FFF


@pytest.mark.parametrize("mode, walking, faulty, cutoff, state", [
    ("idle", False, False, False, READY), ("walk", True, False, False, WALKING),
    ("ball_follow", False, False, False, READY), ("walk", True, True, False, FAULT),
    ("safe", False, True, False, SAFE), ("starting", False, False, False, STARTING),
    ("safe", False, True, True, CUTOFF), ("walk", True, False, True, CUTOFF)])
def test_the_eyes_show_the_most_urgent_state(mode: str, walking: bool, faulty: bool,
                                             cutoff: bool, state: str) -> None:
    assert eye_state(mode, walking, faulty, cutoff) == state


def test_the_first_write_covers_every_led_then_only_what_changed() -> None:
    leds = Leds(LEDS)
    leds.step(DT, 0, READY, None)
    address, data = leds.pending()
    assert address == PANEL and data == bytes([0x07]) + (0).to_bytes(2, "little") + \
        colour(0, 255, 0).to_bytes(2, "little")
    leds.written()
    leds.step(DT, 0, READY, None)
    assert leds.pending() is None                  # nothing changed: nothing to write
    leds.step(DT, 1, READY, None)                  # MODE: the panel alone
    assert leds.pending() == (PANEL, bytes([PANEL_PATTERNS[1]]))
    leds.written()
    leds.step(DT, 1, WALKING, None)                # the eyes alone
    assert leds.pending() == (EYE, colour(0, 0, 255).to_bytes(2, "little"))
    leds.written()
    leds.step(DT, 2, WALKING, True)                # panel and head: one write spans 25..27
    address, data = leds.pending()
    assert (address, len(data)) == (PANEL, 3) and data[1:] == colour(255, 128, 0).to_bytes(2,
                                                                                           "little")
    leds.written()
    leds.forget()                                  # a reopened port: all three again
    assert leds.pending()[0] == PANEL and len(leds.pending()[1]) == 5


def test_the_head_shows_the_ball_with_a_short_hold() -> None:
    leds = Leds(LEDS)
    leds.step(DT, 0, READY, True)
    ball = colour(255, 128, 0)
    assert leds.head == ball
    heads = []
    for k in range(40):           # 30 Hz frames between 125 Hz cycles, none with the ball
        leds.step(DT, 0, READY, None)
        heads.append(leds.head)
    assert heads[0] == ball and heads[-1] == 0
    assert (heads.index(0) + 1) * DT == pytest.approx(0.2)     # lit 0.2 s from the sighting
    leds.step(DT, 0, READY, True)
    leds.step(DT, 0, READY, False)                # a frame without it: dark at once
    assert leds.head == 0


def test_starting_and_the_cutoff_blink_and_the_cutoff_blinks_the_panel_too() -> None:
    leds = Leds(LEDS)
    cycles = round(2 * BLINK_S / DT)
    eyes, panels = [], []
    for _ in range(cycles):
        leds.step(DT, 1, CUTOFF, None)
        eyes.append(leds.eye)
        panels.append(leds.panel)
    assert set(eyes) == {0, colour(255, 0, 0)} and set(panels) == {0, PANEL_PATTERNS[1]}
    assert eyes.count(0) == pytest.approx(cycles / 2, abs=2)
    starting = set()
    for _ in range(cycles):
        leds.step(DT, 1, STARTING, None)
        starting.add((leds.eye, leds.panel))
    assert starting == {(0, PANEL_PATTERNS[1]), (colour(0, 255, 0), PANEL_PATTERNS[1])}
    leds.step(DT, 1, SAFE, None)
    assert leds.eye == colour(255, 0, 0)


# ---- battery ----------------------------------------------------------------------------------

BATTERY = BatteryConfig(low_v=10.5, cutoff_v=10.0, cutoff_hold_s=5.0, resume_v=11.0)


def feed(monitor: BatteryMonitor, volts: float, seconds: float) -> list[int]:
    """The same reading for `seconds`; the non-STEADY results with their times."""
    return [(k * DT, r) for k in range(round(seconds / DT))
            if (r := monitor.step(volts, DT)) != STEADY]


def test_low_is_reported_at_10_5_volts() -> None:
    monitor = BatteryMonitor(BATTERY)
    feed(monitor, 11.5, 1.0)
    assert not monitor.low
    feed(monitor, 10.4, 3.0)
    assert monitor.low and not monitor.cutoff and not monitor.below_cutoff


def test_the_cutoff_trips_after_five_seconds_under_and_is_latched_until_resume() -> None:
    monitor = BatteryMonitor(BATTERY)
    feed(monitor, 11.5, 1.0)
    events = feed(monitor, 9.8, 8.0)
    assert [r for _, r in events] == [TRIPPED]
    # the filter (0.5 s) crosses 10.0 V from 11.5 V after 0.5 ln(1.7 / 0.2) s, then 5 s held
    assert events[0][0] == pytest.approx(5.0 + 0.5 * math.log(1.7 / 0.2), abs=0.05)
    assert monitor.cutoff and monitor.below_cutoff
    assert feed(monitor, 10.8, 10.0) == [] and monitor.cutoff     # a rested LiPo: still cut off
    assert not monitor.below_cutoff                                # but no longer under it
    assert [r for _, r in feed(monitor, 12.0, 3.0)] == [CLEARED]
    assert not monitor.cutoff


def test_walking_dips_do_not_trip_it() -> None:
    monitor = BatteryMonitor(BATTERY)
    events = []
    for _ in range(40):            # 20 s of steps: 0.3 s at 9.5 V, 0.3 s at 10.6 V
        events += feed(monitor, 9.5, 0.3) + feed(monitor, 10.6, 0.3)
    assert events == [] and not monitor.cutoff
    assert feed(monitor, 9.9, 6.0)                                 # but a spent one does


def test_noise_around_the_cutoff_is_smoothed_and_a_zero_cutoff_is_off() -> None:
    monitor = BatteryMonitor(BATTERY)
    events = []
    for k in range(round(8.0 / DT)):   # the register's 0.1 V steps flickering 9.9 / 10.0 V
        events.append(monitor.step(9.9 if k % 2 else 10.0, DT))
    assert TRIPPED in events
    off = BatteryMonitor(BatteryConfig(10.5, 0.0, 5.0, 11.0))
    assert feed(off, 8.0, 10.0) == [] and not off.below_cutoff and off.low


def test_a_missing_reading_changes_nothing() -> None:
    monitor = BatteryMonitor(BATTERY)
    assert monitor.step(None, DT) == STEADY and monitor.volts is None
    assert not monitor.below_cutoff
