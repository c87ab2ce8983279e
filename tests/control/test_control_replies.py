"""The socket's replies to the loop's outcomes: the shapes the method table documents."""

from __future__ import annotations

import pytest

from darwind.control.methods import CLIENT_TABLES, method_table
from darwind.control.replies import reply
from darwind.loop.commands import (EngineSet, GettingUp, ModeSet, MotionStopped, MotionStopping,
                                   RegulationSet, SafeNow, Snapshot, TorqueSet, Walking,
                                   WalkSettings)
from darwind.loop.modes import Mode

EXAMPLES = {m.name: m.example.result for m in method_table(CLIENT_TABLES) if m.example}
COMMAND = {"compass": 8.0, "turn": 0.0, "lateral": 0.0, "omega": 5.236}


def snapshot() -> Snapshot:
    return Snapshot(
        mode=Mode.WALK, ready=True, walking=True, stopped=False, engine="cpg", preset="table2",
        torque=True, phases=(1.571, -1.571), command=COMMAND, held=[], head=(0.0, 10.0),
        feet_n=(14.2049, 13.9), feet_read=True, regulation=True, feet_note="",
        faults={}, motion={"playing": None, "pose": None, "getup": None, "lying": None,
                           "last": ""}, recover="command", battery_volts=11.6249,
        battery_low=False, battery_cutoff=False, buttons_enabled=True, selected="walk",
        menu=("idle", "walk", "ball_follow"), buttons_held=0, button_last=2, button_events=2,
        leds_enabled=True, leds={"panel": 1, "head": 0, "eye": 31744, "eyes": "walking",
                                 "ball": False},
        cycles=12000, overruns=0, skipped=0, lateness_s=0.0000502, vision_frames=2880,
        bus={"tx_bytes": 1944000, "rx_bytes": 2628000, "port_errors": 0, "demotions": 0,
             "timeouts": 0, "corrupt": 0})


def test_status_is_the_documented_reply_in_its_order_with_its_rounding() -> None:
    answer = reply(snapshot())
    assert answer == EXAMPLES["status"]
    assert list(answer) == list(EXAMPLES["status"]), "the keys in the documented order"
    assert type(answer["mode"]) is str


@pytest.mark.parametrize("outcome, method", [
    (Walking(True, Mode.WALK), "walk.start"),
    (Walking(False), "walk.stop"),
    (ModeSet(Mode.BALL_FOLLOW), "mode.set"),
    (TorqueSet(True, Mode.IDLE), "torque.set"),
    (SafeNow("crouch"), "estop"),
    (MotionStopped("walk_ready", Mode.IDLE), "motion.stop"),
    (GettingUp("settling"), "getup"),
    (WalkSettings(COMMAND, {}), "walk.set"),
])
def test_each_outcome_answers_as_its_method_is_documented(outcome: object, method: str) -> None:
    assert reply(outcome) == EXAMPLES[method]


def test_the_other_replies_and_a_record_without_one() -> None:
    assert reply(ModeSet(Mode.STARTING, Mode.IDLE)) == {"mode": "starting", "then": "idle"}
    assert reply(MotionStopping("walk_ready")) == {"stopping": "walk_ready", "brake": False}
    assert reply(EngineSet("zmp", {"vx": 0.0})) == {"engine": "zmp", "command": {"vx": 0.0}}
    assert reply(RegulationSet({"advance": True}, {"tau_adv": 0.5})) == {
        "advance": True, "tau_adv": 0.5}
    with pytest.raises(TypeError, match="no reply for the loop's dict"):
        reply({"mode": "idle"})
