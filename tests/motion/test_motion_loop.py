"""Motions in the shipped loop: played in its cycle, refused while walking, aborted by an estop or
a fall within the cycle, the servos' gains as the motion asks and back, what status and
telemetry say, and the get-up after a fall as fall.recover chooses.

The daemon as shipped (darwind.experiments.rig.Rig) on the kinematic robot, on a simulated
clock; its simulated fall fault tips the IMU over (and leaves it down), which is all the loop's
decisions read.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import pytest

from darwind.config import load_config
from darwind.control.replies import reply
from darwind.experiments.rig import Rig
from darwind.loop import AUTO_GETUPS, CommandError
from darwind.loop.commands import (Estop, GetStatus, GetUp, PlayMotion, SetMode, SetPosture,
                                   StopMotion, WalkStart, WalkStop)
from darwind.motion.library import load_motions
from darwind.robot.joints import BY_NAME
from darwind.telemetry.record import MODES

WALK_READY = load_motions().get("walk_ready").poses[0].joints
ARM, LEG = BY_NAME["r_shoulder_pitch"], BY_NAME["r_knee"]


def command(rig: Rig, what: Any) -> Any:
    """Send a command as the socket does (through the loop's inbox), run the cycle that applies
    it and return the socket's reply (raising the loop's CommandError)."""
    pending = rig.loop.inbox.submit(what, reply)
    rig.run(rig.loop.dt)
    return pending.wait(0)


def recovering(recover: str) -> Any:
    config = load_config()
    return dataclasses.replace(config, fall=dataclasses.replace(config.fall, recover=recover))


@pytest.fixture
def rig():
    r = Rig(physics=False).standing()
    yield r
    r.close()


def p_gain(rig: Rig, joint: Any) -> int:
    return rig.robot.servos[joint.id].get("p_gain")


def test_a_motion_plays_in_the_cycle_then_the_robot_stands_in_its_offset_posture(rig):
    loop = rig.loop
    assert p_gain(rig, ARM) == 8 and p_gain(rig, LEG) == 32     # daemon.yaml's, arms soft
    answer = command(rig, PlayMotion("walk_ready"))
    assert answer == {"motion": "walk_ready", "mode": "motion", "hold": False}
    status = command(rig, GetStatus())
    assert status["mode"] == "motion"
    assert status["motion"] | {"recover": None} == {
        "playing": "walk_ready", "pose": 0, "getup": None, "lying": None, "last": "",
        "recover": None}
    record = loop.ring.latest()
    assert MODES[record["mode"]] == "motion"
    assert (record["motion"], record["motion_pose"]) == (sorted(loop.motions).index(
        "walk_ready") + 1, 1)
    assert p_gain(rig, ARM) == 32          # the motion plays at ROBOTIS's P 32 (no stiffness)
    slot = {j.name: k for k, j in enumerate(loop.body.joints)}
    reached: list[bool] = []
    rig.run(3.0, until=lambda: loop.mode != "motion",
            each=lambda r: reached.append(all(abs(r.loop.targets[slot[n]] - a) < 1e-6
                                              for n, a in WALK_READY.items())))
    assert reached[-1] and not reached[-2], "the motion reaches its pose in its last cycle"
    assert loop.mode == "starting" and loop.player.outcome == "walk_ready played"
    assert p_gain(rig, ARM) == 8           # the daemon's gains back with the motion's end
    rig.run(5.0, until=lambda: loop.mode == "idle")
    assert loop.mode == "idle"
    assert loop.targets == pytest.approx(loop.stance())
    record = loop.ring.latest()
    assert (record["motion"], record["motion_pose"]) == (0, 0)


def test_the_first_move_to_the_motion_is_rate_limited_like_the_start_up_ramp(rig):
    loop = rig.loop
    limit = loop.config.max_joint_speed_dps
    # far from the motion's first pose: the crouch (posture.set), then the motion
    command(rig, SetPosture("crouch"))
    rig.run(3.0)
    before = list(loop.targets)
    command(rig, PlayMotion("walk_ready"))
    speeds: list[float] = []

    def speed(r: Rig) -> None:
        speeds.append(max(abs(a - b) for a, b in zip(r.loop.targets, before)) / r.loop.dt)
        before[:] = r.loop.targets

    rig.run(10.0, until=lambda: loop.mode != "motion", each=speed)
    widest = max(abs(WALK_READY[n] - b) for n, b in zip((j.name for j in loop.body.joints),
                                                         loop.stance()) if n in WALK_READY)
    assert widest > 10.0
    assert max(speeds) <= limit * 1.001
    assert max(speeds) > 0.5 * limit        # and not slower than it must be


def test_motions_are_refused_while_walking_until_the_walk_has_ramped_down(rig):
    loop = rig.loop
    with pytest.raises(CommandError, match="no motion 'dance'; known: getup_back, getup_front, "
                       "walk_ready"):
        command(rig, PlayMotion("dance"))
    command(rig, WalkStart())
    rig.run(2.0)
    with pytest.raises(CommandError, match="while walking: walk.stop first"):
        command(rig, PlayMotion("walk_ready"))
    command(rig, WalkStop())
    with pytest.raises(CommandError, match="once the walk has ramped down"):
        command(rig, PlayMotion("walk_ready"))
    rig.run(10.0, until=lambda: loop.cpg.stopped)
    assert command(rig, PlayMotion("walk_ready"))["mode"] == "motion"
    with pytest.raises(CommandError, match="cannot walk in mode 'motion': motion.stop first"):
        command(rig, WalkStart())
    with pytest.raises(CommandError, match="motion.stop first"):
        command(rig, SetMode("idle"))


def test_an_estop_aborts_the_motion_in_the_cycle_it_arrives(rig):
    loop = rig.loop
    command(rig, PlayMotion("walk_ready"))
    rig.run(0.3)
    playing = list(loop.targets)
    command(rig, Estop())
    assert loop.mode == "safe" and not loop.player.busy
    assert loop.player.outcome == "walk_ready aborted: estop: emergency stop requested"
    assert p_gain(rig, ARM) == 8
    # that cycle's goals are the crouch move's first step, not the motion's next one
    crouch = loop.crouch()
    assert all(min(a, c) - 1e-9 <= t <= max(a, c) + 1e-9
               for t, a, c in zip(loop.targets, playing, crouch))
    assert loop.moving_to == crouch
    with pytest.raises(CommandError, match=r"no motion is playing \(last: walk_ready aborted"):
        command(rig, StopMotion())


def test_a_fall_aborts_the_motion_in_the_cycle_it_is_detected():
    rig = Rig(physics=False, fall="forward@4.2").standing()
    try:
        loop = rig.loop
        assert rig.time < 4.2
        command(rig, PlayMotion("walk_ready"))
        seen: list[tuple[bool, str]] = []
        rig.run(3.0, until=lambda: bool(loop.faults & 1),
                each=lambda r: seen.append((bool(r.loop.faults & 1), r.loop.mode)))
        assert seen[-1] == (True, "safe") and seen[-2] == (False, "motion")
        assert loop.player.outcome == "walk_ready aborted: fall (forward)"
        assert p_gain(rig, ARM) == 8
    finally:
        rig.close()


def test_brake_holds_where_the_joints_are_and_the_walk_then_starts_from_the_stance(rig):
    loop = rig.loop
    command(rig, PlayMotion("walk_ready"))
    rig.run(0.5)
    answer = command(rig, StopMotion(brake=True))
    assert answer == {"stopped": "walk_ready", "brake": True, "mode": "idle"}
    held = list(loop.targets)
    rig.run(1.0)
    assert loop.targets == held and loop.mode == "idle"
    command(rig, WalkStart())
    assert loop.moving_to == loop.stance()
    moving: list[float] = []
    walking: list[float] = []
    before = list(loop.targets)

    def step(r: Rig) -> None:
        (moving if r.loop.moving_to is not None else walking).append(
            max(abs(a - b) for a, b in zip(r.loop.targets, before)))
        before[:] = r.loop.targets

    rig.run(3.0, each=step)
    assert max(moving) <= loop.config.max_joint_speed_dps * loop.dt * 1.001
    # the CPG steps off from the stance, not from the held pose
    assert max(abs(a - b) for a, b in zip(held, loop.stance())) > 5.0
    assert walking[0] < 0.5 and loop.cpg.walking


def test_the_mode_button_stops_a_motion_where_it_is(rig):
    from protocol.tables.cm730 import BUTTON_MODE
    loop = rig.loop
    command(rig, PlayMotion("walk_ready"))
    rig.run(0.3)
    rig.robot.cm730.buttons = BUTTON_MODE       # pressed, then let go: the press is the release
    rig.run(0.2)
    rig.robot.cm730.buttons = 0
    rig.run(0.2)
    assert loop.mode == "idle" and not loop.player.busy
    assert loop.player.outcome == "walk_ready aborted: motion.stop"
    held = list(loop.targets)
    rig.run(0.5)
    assert loop.targets == held                  # where the motion was, held


def test_hold_keeps_the_motions_last_pose(rig):
    loop = rig.loop
    command(rig, PlayMotion("walk_ready", hold=True))
    rig.run(5.0, until=lambda: loop.mode != "motion")
    rig.run(1.0)
    assert loop.mode == "idle"
    slot = {j.name: k for k, j in enumerate(loop.body.joints)}
    assert all(loop.targets[slot[n]] == pytest.approx(a) for n, a in WALK_READY.items())


# ---- getting up --------------------------------------------------------------------------------

def fallen_rig(recover: str, direction: str = "forward") -> Rig:
    """The kinematic robot standing, tipping over `direction` 0.5 s later, with `recover`."""
    rig = Rig(physics=False, config=recovering(recover), fall=f"{direction}@4.5")
    rig.standing()
    assert rig.time < 4.5
    rig.run(3.0, until=lambda: rig.loop.mode != "idle")
    return rig


def test_getup_on_command_waits_for_stillness_then_plays_the_motion_the_imu_asks_for():
    rig = fallen_rig("command")
    try:
        loop = rig.loop
        assert loop.mode == "safe" and loop.fault_text["fall"] == "fallen forward"
        rig.run(1.0)
        assert loop.mode == "safe"                     # command: stays down until asked
        assert command(rig, GetUp()) == {"mode": "motion", "getup": "settling"}
        with pytest.raises(CommandError, match="already getting up"):
            command(rig, GetUp())
        rig.run(3.0, until=lambda: loop.player.playing is not None)
        assert reply(loop.status())["motion"] | {"pose": 0} == {
            "playing": "getup_front", "pose": 0, "getup": "playing", "lying": "front",
            "last": "", "recover": "command"}
        assert loop.faults & 1                          # down until it is up
        rig.run(10.0, until=lambda: loop.mode != "motion")
        assert loop.mode == "starting" and not loop.faults & 1
        assert loop.player.outcome == "got up from the front with getup_front"
    finally:
        rig.close()


def test_getup_needs_a_fall_and_fall_recover_not_off(rig):
    with pytest.raises(CommandError, match=r"not down \(mode 'idle'\)"):
        command(rig, GetUp())
    off = Rig(physics=False, config=recovering("off")).standing()
    try:
        command(off, Estop())
        with pytest.raises(CommandError, match="fall.recover is off"):
            command(off, GetUp())
    finally:
        off.close()


def test_getup_after_an_estop_upright_stands_up_as_at_start_up(rig):
    loop = rig.loop
    command(rig, Estop())
    rig.run(1.0)
    command(rig, GetUp())
    assert "estop" not in loop.fault_text
    rig.run(10.0, until=lambda: loop.mode == "idle")
    assert loop.mode == "idle" and loop.player.lying == "upright"
    assert loop.targets == pytest.approx(loop.stance())


def test_auto_gets_up_by_itself_and_gives_up_after_repeated_falls():
    # the kinematic robot's IMU stays down: every get-up "falls" again once it stands
    rig = fallen_rig("auto")
    try:
        loop = rig.loop
        assert loop.mode == "motion" and loop.player.getting_up
        motions: list[str] = []
        last: list[str | None] = [None]

        def played(r: Rig) -> None:
            name = r.loop.player.playing
            if name is not None and last[0] is None:
                motions.append(name)
            last[0] = name

        rig.run(60.0, until=lambda: loop.mode == "safe" and not loop.player.busy
                and len(motions) == AUTO_GETUPS and loop.faults & 1, each=played)
        assert motions == ["getup_front"] * AUTO_GETUPS
        rig.run(5.0)
        assert loop.mode == "safe" and not loop.player.busy   # stays down
        command(rig, GetUp())                   # a command starts it again
        assert loop.player.getting_up
    finally:
        rig.close()


def test_lying_on_a_side_the_get_up_gives_up_and_says_why():
    rig = fallen_rig("command", "sideways")
    try:
        loop = rig.loop
        command(rig, GetUp())
        rig.run(5.0, until=lambda: not loop.player.busy)
        assert loop.mode == "safe" and loop.faults & 1
        assert loop.player.outcome.startswith("lying on its side: no get-up motion for that")
    finally:
        rig.close()

