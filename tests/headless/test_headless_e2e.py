"""End to end over a pty, as a DARwIn-OP owner runs the robot without a laptop: ``darwind
sim-bus`` with a finger on the CM-730's buttons (``--press``) and a battery running down
(``--voltage-ramp``), ``darwind run --port <its pty>`` driving it. The daemon's telemetry record
says what it did cycle by cycle (mode, walking, button events, the LED values it wrote); the
simulated board's log says what its LED registers were set to.

The presses are scripted in the simulator's time (seconds since sim-bus built the robot), so
they come after the daemon has stood up: FIRST_PRESS_S leaves a start-up on a loaded machine
several times what it takes on an idle one (about 4 s), and a test that finds the robot not yet
standing then says so rather than judging presses it never saw.
"""

from __future__ import annotations

import io
import re
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator

import numpy as np
import pytest

from darwind.behaviour.buttons import EVENTS
from darwind.behaviour.leds import PANEL_PATTERNS, colour
from darwind.control import ctl
from darwind.control.jsonrpc import RpcError
from darwind.telemetry.record import FAULT_BITS, MODES
from test_headless_motion import ROLL, WAVE
pytestmark = pytest.mark.e2e
testing = pytest.importorskip("darwind.testing", reason="the pty harness (darwind.testing)")
FAST_START, daemon, sim_bus, wait_for = (testing.FAST_START, testing.daemon, testing.sim_bus,
                                         testing.wait_for)

FIRST_PRESS_S = 22.0
MODE_CODE = {name: k for k, name in enumerate(MODES)}
EVENT_CODE = {name: k for k, name in enumerate(EVENTS)}
GREEN, BLUE, RED = colour(0, 255, 0), colour(0, 0, 255), colour(255, 0, 0)
LED_LINE = re.compile(r"CM-730 LEDs at ([\d.]+) s: panel ([01]{3}), head (off|0x[0-9A-F]{4})"
                      r".*, eye (off|0x[0-9A-F]{4})")


def board_leds(log: str) -> list[tuple[float, int, int, int]]:
    """(sim time, panel, head, eye) of every LED write the simulated CM-730 logged."""
    out = []
    for m in LED_LINE.finditer(log):
        head, eye = (0 if v == "off" else int(v, 16) for v in (m.group(3), m.group(4)))
        out.append((float(m.group(1)), int(m.group(2), 2), head, eye))
    return out


def standing_in_time(launched: float) -> None:
    """Fail plainly if the daemon stood up too late for the scripted presses."""
    late = time.monotonic() - launched
    if late > FIRST_PRESS_S - 1.0:
        pytest.fail(f"the daemon stood only {late:.1f} s after sim-bus started, too late for "
                    f"presses from {FIRST_PRESS_S:g} s: the machine is overloaded")


@contextmanager
def standing_robot(tmp_path: Path, options: list[str],
                   config: dict[str, Any]) -> Iterator[tuple[Any, Any]]:
    """`darwind sim-bus OPTIONS` in real time and the daemon against it, once it stands:
    (the simulated robot, the running daemon)."""
    launched = time.monotonic()
    with sim_bus(*options, realtime=True) as robot, \
            daemon(tmp_path, port=robot.path, config=config) as running:
        standing_in_time(launched)
        yield robot, running


def pressing(presses: list[str]) -> list[str]:
    """sim-bus options for these scripted presses."""
    return [a for p in presses for a in ("--press", p)]


def seven_presses_and_idle(r: np.ndarray) -> bool:
    return bool(r["button_events"][-1] >= 7 and r["mode"][-1] == MODE_CODE["idle"])


def after(records: np.ndarray, k: int) -> np.ndarray:
    """The records from the one where the button event count first reached `k`."""
    return records[np.argmax(records["button_events"] >= k):]


def test_mode_cycles_start_walks_and_stops_a_long_start_is_safe_and_the_leds_follow(
        tmp_path: Path) -> None:
    t = FIRST_PRESS_S
    presses = [f"MODE@{t}", f"START@{t + 1}", f"START@{t + 4.5}", f"MODE@{t + 5.5}",
               f"MODE@{t + 6.5}", f"START@{t + 7.5}-{t + 10}", f"START@{t + 11.5}"]
    with standing_robot(tmp_path, pressing(presses), FAST_START) as (robot, running):
        records = running.wait_records(seven_presses_and_idle, t + 40.0,
                                       "the seven presses and the robot standing again")
        client = running.client()
        status = client.call("status")
        sub = client.call("telemetry.subscribe",
                          {"fields": ["button_event", "button_events", "buttons", "leds"],
                           "rate": 2})
        told = next(m["params"]["record"] for m in client.notifications()
                    if m.get("method") == "telemetry"
                    and m["params"]["subscription"] == sub["subscription"])
        board = board_leds(robot.log_text())
    # the events, in order, each taken once
    firsts = [int(np.argmax(records["button_events"] >= k)) for k in range(1, 8)]
    assert [EVENTS[records["button_event"][i]] for i in firsts] == \
        ["mode", "start", "start", "mode", "mode", "start_long", "start"]
    assert (np.diff(records["button_events"]) >= 0).all()
    # MODE selected walk (panel 0x01), nothing moved; START walked with blue eyes
    selected = after(records, 1)[:int(firsts[1] - firsts[0])]
    assert (selected["leds"][:, 0] == PANEL_PATTERNS[1]).all()
    assert not selected["walking"].any() and (selected["mode"] == MODE_CODE["idle"]).all()
    walked = after(records, 2)[:int(firsts[2] - firsts[1])]
    assert (walked["mode"] == MODE_CODE["walk"]).all() and walked["walking"][-100:].all()
    assert (walked["leds"][-100:, 2] == BLUE).all()
    # START again stopped it; MODE twice went to ball_follow (0x02), then idle (0x07)
    assert records["mode"][firsts[2] + 1] == MODE_CODE["idle"]
    assert records["leds"][firsts[3] + 1, 0] == PANEL_PATTERNS[2]
    assert records["leds"][firsts[4] + 1, 0] == PANEL_PATTERNS[0]
    # START held: the safe state 2 s after the press began, while it was still held
    held_from = firsts[4] + int(np.argmax(records["buttons"][firsts[4]:] & 2))
    safe_at = int(np.argmax(records["mode"] == MODE_CODE["safe"]))
    assert safe_at == firsts[5] and records["buttons"][safe_at] & 2
    assert records["t"][safe_at] - records["t"][held_from] == pytest.approx(2.0, abs=0.1)
    assert records["faults"][safe_at] & FAULT_BITS["estop"]
    assert (records["leds"][safe_at + 1:firsts[6], 2] == RED).all()
    # a short START stood it up: blinking while it did, then ready, estop cleared
    standing = records[firsts[6] + 1:]
    rising = standing[standing["mode"] == MODE_CODE["starting"]]
    assert set(rising["leds"][:, 2]) == {0, GREEN}
    assert standing["leds"][-1].tolist() == [PANEL_PATTERNS[0], 0, GREEN]
    assert not standing["faults"][-1] & FAULT_BITS["estop"]
    # the board's registers were set to what the daemon wrote, and status says so
    assert board and board[-1][1:] == tuple(standing["leds"][-1].tolist())
    assert {eye for _, _, _, eye in board} >= {GREEN, BLUE, RED, 0}
    assert status["leds"]["eyes"] == "ready" and status["leds"]["eye"] == GREEN
    assert status["buttons"]["events"] == 7 and status["buttons"]["last"] == "start"
    # a subscription at any rate sees the last event by name, and how many there were
    assert told == {"button_event": "start", "button_events": 7, "buttons": 0,
                    "leds": [PANEL_PATTERNS[0], 0, GREEN]}


@pytest.mark.slow
def test_the_battery_cutoff_stops_crouches_switches_torque_off_and_refuses_to_walk(
        tmp_path: Path) -> None:
    t = FIRST_PRESS_S
    options = ["--press", f"MODE@{t}", "--press", f"START@{t + 1}",        # walk by button
               "--voltage-ramp", f"9.6@{t + 3}-{t + 4}",                    # the battery spent
               "--press", f"START@{t + 20}",                                # refused: cut off
               "--voltage-ramp", f"12.3@{t + 24}",                          # the supply plugged
               "--press", f"START@{t + 27}"]                                # stands up again
    with standing_robot(tmp_path, options, FAST_START) as (robot, running):
        client = running.client()
        running.wait_records(lambda r: (r["faults"] & FAULT_BITS["battery_cutoff"]).any(),
                             t + 20.0, "the battery cut-off")
        status = wait_for(lambda: (s := client.call("status"))["torque"] is False and s,
                          20.0, "torque off after the cut-off")
        with pytest.raises(RpcError, match="cut-off") as refused:
            client.call("walk.start")
        records = running.wait_records(
            lambda r: r["button_events"][-1] >= 4 and r["mode"][-1] == MODE_CODE["idle"],
            30.0, "the robot standing again on the plugged-in supply")
        log = running.log_text()
        board = board_leds(robot.log_text())
    cut = int(np.argmax(records["faults"] & FAULT_BITS["battery_cutoff"]))
    ramp_end = int(np.argmax(records["voltage"] <= 9.6 + 0.05))
    # held 5 s (after the 0.5 s smoothing) before it tripped; walking until then
    assert records["t"][cut] - records["t"][ramp_end] == pytest.approx(5.0, abs=0.6)
    assert records["walking"][cut - 10:cut].all() and records["mode"][cut] == MODE_CODE["walk"]
    # the walk ramped down before the crouch, and only then did the torque go off
    safe = cut + int(np.argmax(records["mode"][cut:] == MODE_CODE["safe"]))
    assert not records["walking"][safe] and records["t"][safe] - records["t"][cut] > 3.0
    assert "battery cut-off: crouching, then torque off" in log
    assert "battery cut-off: torque off" in log
    assert "under the 10 V cut-off for 5 s" in status["faults"]["battery_cutoff"]
    assert status["battery"]["cutoff"] and status["mode"] == "safe"
    assert "charge the battery or plug in the supply" in str(refused.value)
    # the START pressed under the cut-off was refused and said why
    assert re.search(r"button start: the battery cut-off holds", log)
    # the eyes blinked red, on the board too
    cutoff = records[(records["faults"] & FAULT_BITS["battery_cutoff"]) != 0]
    assert set(cutoff["leds"][-150:, 2]) == {0, RED}
    assert any(eye == RED for _, _, _, eye in board) and any(
        eye == 0 and panel == 0 for _, panel, _, eye in board)
    # plugged in: cleared, and START stood it up
    assert "the cut-off is over" in log
    assert records["mode"][-1] == MODE_CODE["idle"] and not records["faults"][-1] & \
        FAULT_BITS["battery_cutoff"]




@pytest.mark.slow
def test_start_plays_a_motion_from_the_menu_and_start_again_or_mode_stops_it(
        tmp_path: Path) -> None:
    (tmp_path / "wave.yaml").write_text(WAVE)
    config = {**FAST_START, "motion": {"files": [str(tmp_path / "wave.yaml")]},
              "buttons": {"modes": ["idle", "walk", "motion:wave"]}}
    t = FIRST_PRESS_S
    # the stop 1.8 s into the wave (the arm past 30 deg), the replay's 4 s and the move back
    # done well before the third START, the MODE 1.5 s into that one
    presses = [f"MODE@{t}", f"MODE@{t + 1}", f"START@{t + 2}", f"START@{t + 4}",
               f"START@{t + 5.5}", f"START@{t + 14}", f"MODE@{t + 15.5}"]
    with standing_robot(tmp_path, pressing(presses), config) as (robot, running):
        records = running.wait_records(seven_presses_and_idle, t + 40.0,
                                       "the seven presses and the robot standing again")
        status = running.client().call("status")
        out, err = io.StringIO(), io.StringIO()
        assert ctl.main(["--socket", str(running.socket), "status"], out=out, err=err) == 0, \
            err.getvalue()
        log = running.log_text()
        board = board_leds(robot.log_text())
    # darwinctl status, for people, shows the menu and the LEDs
    shown = {key: value.strip() for key, _, value in
             (line.partition(" ") for line in out.getvalue().splitlines()[1:])}
    assert shown["buttons.selected"] == "idle" and shown["buttons.last"] == "mode"
    assert shown["leds.panel"] == str(PANEL_PATTERNS[0]) and shown["leds.eyes"] == "ready"
    assert shown["leds.eye"] == str(GREEN)
    firsts = [int(np.argmax(records["button_events"] >= k)) for k in range(1, 8)]
    assert [EVENTS[records["button_event"][i]] for i in firsts] == \
        ["mode", "mode", "start", "start", "start", "start", "mode"]
    # MODE twice: the motion entry selected, the panel's third pattern, nothing moved
    assert records["leds"][firsts[1] + 1, 0] == PANEL_PATTERNS[2]
    assert (records["mode"][firsts[0]:firsts[2]] == MODE_CODE["idle"]).all()
    # START played it, START again stopped it where it was: the arm held, mode idle
    played = records[firsts[2] + 1:firsts[3]]
    assert (played["mode"] == MODE_CODE["motion"]).all() and (played["motion"] != 0).all()
    stopped = records[firsts[3] + 1:firsts[4]]
    assert (stopped["mode"] == MODE_CODE["idle"]).all() and (stopped["motion"] == 0).all()
    roll = stopped["target"][:, ROLL]
    assert 30.0 < roll[0] < 70.0 and (roll == roll[0]).all()
    # START once more played it to its end, then the robot stood in its offset posture
    replay = records[firsts[4] + 1:firsts[5]]
    moving = replay["mode"] == MODE_CODE["motion"]
    assert moving[:250].all() and replay["target"][moving][:, ROLL].max() == \
        pytest.approx(70.0, abs=0.5)
    assert MODE_CODE["starting"] in replay["mode"]         # ended, not stopped: the stance
    assert replay["mode"][-1] == MODE_CODE["idle"] and replay["target"][-1, ROLL] < 30.0
    assert "button start: motion:wave" in log and "button start: stopping motion:wave" in log
    # and MODE while it played a third time stopped it, the first entry selected again
    third = records[firsts[5] + 1:firsts[6]]
    assert (third["mode"] == MODE_CODE["motion"]).all()
    after_mode = records[firsts[6] + 1:]
    assert (after_mode["mode"] == MODE_CODE["idle"]).all()
    assert (after_mode["leds"][:, 0] == PANEL_PATTERNS[0]).all()
    assert status["buttons"]["selected"] == "idle" and status["motion"]["playing"] is None
    assert "aborted: motion.stop" in status["motion"]["last"]
    assert board and board[-1][1] == PANEL_PATTERNS[0]
