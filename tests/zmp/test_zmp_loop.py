"""The shipped loop with either gait engine, on the kinematic simulated robot (the daemon as
`darwind run --sim` starts it, on a simulated clock: darwind.experiments.rig.Rig): daemon.yaml's
gait.engine, switching only while standing, walk.set's command words and each engine's own
names, telemetry and status naming the engine, joint limits on the wire, ball following and the
safety reactions with the ZMP walker."""

from __future__ import annotations

import logging
from typing import Iterator

import numpy as np
import pytest

from darwind.control.replies import reply
from darwind.cpg.params import ParamError
from darwind.experiments.rig import Rig
from darwind.gait import ENGINES
from darwind.loop import ENGINE_MOVE_S, CommandError, Loop
from darwind.robot.joints import CPG_TARGET_JOINTS, JOINTS
from darwind.telemetry.record import FAULT_BITS
from darwind.vision.observation import Detection, Observation, Status
from darwind.zmp.walker import COMPASS_M_S_PER_DEG

LEG_SLOTS = [j.id - 1 for j in CPG_TARGET_JOINTS]
LO = np.array([j.min_deg for j in JOINTS])
HI = np.array([j.max_deg for j in JOINTS])


@pytest.fixture
def rig(request: pytest.FixtureRequest) -> Iterator[Rig]:
    """The daemon standing idle on the kinematic robot, with the engine the test's param names
    in daemon.yaml (default: the ZMP walker)."""
    engine = getattr(request, "param", "zmp")
    r = Rig(engine=engine, physics=False)
    try:
        yield r.standing()
    finally:
        r.close()


def stance_of(loop: Loop, engine: str) -> list[float]:
    """The standing legs of `engine`, as the loop's 12 leg targets."""
    return list(loop.engines[engine].offset_posture())


def leg_targets(loop: Loop) -> list[float]:
    slot = {j.id: k for k, j in enumerate(loop.body.joints)}
    return [loop.targets[slot[j.id]] for j in CPG_TARGET_JOINTS]


@pytest.mark.parametrize("rig", ENGINES, indirect=True)
def test_daemon_yaml_chooses_the_engine_the_daemon_stands_and_walks_with(rig: Rig) -> None:
    loop = rig.loop
    name = loop.gait.name
    assert reply(loop.status())["engine"] == name
    assert leg_targets(loop) == pytest.approx(stance_of(loop, name), abs=1e-6)
    loop.walk_start()
    rig.run(3.0)
    record = rig.loop.ring.latest()
    assert ENGINES[record["engine"]] == name and record["walking"] == 1
    assert record["gait_us"] > 0.0          # the engine's step, timed in this cycle
    assert reply(loop.status())["walking"] and loop.gait.walking


def test_switching_engines_while_walking_is_refused_and_after_the_stop_moves_to_the_new_stance(
        rig: Rig) -> None:
    loop = rig.loop
    loop.walk_start()
    rig.run(2.0)
    with pytest.raises(CommandError, match="cannot switch gait engines while walking: the ZMP "
                                           "walker is walking; walk.stop"):
        loop.set_engine("cpg")
    loop.walk_stop()
    rig.run(0.1)
    with pytest.raises(CommandError, match="still coming to a stop"):
        loop.set_engine("cpg")
    assert loop.gait.name == "zmp"
    rig.run(10.0, until=lambda: loop.gait.stopped)
    assert loop.gait.stopped
    answer = reply(loop.set_engine("cpg"))
    assert answer == {"engine": "cpg", "command": loop.walk_params()}
    assert set(answer["command"]) == {"compass", "turn", "lateral", "omega"}
    start = leg_targets(loop)
    rig.run(0.2)
    moved = np.abs(np.subtract(leg_targets(loop), start)).max()
    assert 0.0 < moved < 15.0, "the move to the CPG's stance is slow, not a jump"
    rig.run(ENGINE_MOVE_S + 1.0)
    assert leg_targets(loop) == pytest.approx(stance_of(loop, "cpg"), abs=0.05)
    assert ENGINES[rig.loop.ring.latest()["engine"]] == "cpg"
    loop.walk_start()
    rig.run(1.0)
    with pytest.raises(CommandError, match="the CPG is walking"):
        loop.set_engine("zmp")
    with pytest.raises(CommandError, match="unknown gait engine 'ipm'; engines: cpg, zmp"):
        loop.set_engine("ipm")


def test_the_walk_command_maps_onto_the_zmp_walkers_speeds(rig: Rig) -> None:
    loop = rig.loop
    answer = reply(loop.walk_set({"compass": 6.0, "turn": 4.0, "lateral": 0.02}))
    assert answer["vx"] == pytest.approx(6.0 * COMPASS_M_S_PER_DEG)
    assert answer["vyaw"] == pytest.approx(4.0 * 1.5625) and answer["vy"] == 0.02
    assert (answer["compass"], answer["turn"], answer["lateral"]) == (6.0, 4.0, 0.02)
    answer = reply(loop.walk_set({"vx": 0.05, "step_height": 0.02}))
    assert answer["vx"] == 0.05 and answer["step_height"] == 0.02 and answer["vy"] == 0.02
    with pytest.raises(ParamError, match="compass and vx both set the ZMP engine's vx"):
        loop.walk_set({"compass": 3.0, "vx": 0.03})
    with pytest.raises(ParamError, match=r"compass 20\.0 \(the ZMP walker's vx = .* x compass\)"):
        loop.walk_set({"compass": 20.0})
    assert loop.gait.get("vx") == 0.05, "a refused command changes nothing"


def test_each_engines_names_are_refused_by_the_other_naming_the_engine(rig: Rig) -> None:
    loop = rig.loop
    with pytest.raises(ParamError, match=r"omega is a parameter of the CPG, not of the ZMP "
                                           r"walker in use \(switch with `darwinctl gait cpg`"):
        loop.walk_set({"omega": 5.0, "vx": 0.05})
    assert loop.gait.get("vx") == pytest.approx(0.089), "nothing set"
    with pytest.raises(CommandError, match="gait.preset table1 belongs to the CPG"):
        loop.gait_preset("table1", {})
    with pytest.raises(ParamError, match="vxx: unknown ZMP walker parameter; did you mean vx"):
        loop.walk_set({"vxx": 0.05})
    loop.set_engine("cpg")
    rig.run(ENGINE_MOVE_S + 0.5)
    with pytest.raises(ParamError, match="vy is a parameter of the ZMP walker, not of the CPG "
                                           "in use"):
        loop.walk_set({"vy": 0.02})
    with pytest.raises(ParamError, match="the CPG cannot step sideways.*use the ZMP engine"):
        loop.walk_set({"lateral": 0.02})
    assert reply(loop.walk_set({"compass": 7.0, "lateral": 0.0}))["compass"] == 7.0
    assert loop.cpg.get("A_compass") == 7.0


def test_the_zmp_walkers_posture_changes_only_standing_and_then_slowly(rig: Rig) -> None:
    loop = rig.loop
    loop.walk_start()
    rig.run(1.0)
    with pytest.raises(ParamError, match="body_height: the ZMP walker's posture and pendulum "
                                           "change only while it stands"):
        loop.walk_set({"body_height": 0.27})
    loop.walk_stop()
    rig.run(10.0, until=lambda: loop.gait.stopped)
    before = leg_targets(loop)
    loop.walk_set({"body_height": 0.27})
    rig.run(0.1)
    assert np.abs(np.subtract(leg_targets(loop), before)).max() < 5.0, "no jump to the new stance"
    rig.run(ENGINE_MOVE_S + 2.0)
    assert leg_targets(loop) == pytest.approx(stance_of(loop, "zmp"), abs=0.05)
    assert stance_of(loop, "zmp") != pytest.approx(before, abs=1.0)


def test_a_zmp_target_past_a_joint_limit_is_held_sent_at_the_limit_and_reported(
        rig: Rig, caplog: pytest.LogCaptureFixture) -> None:
    """6 cm steps at full speed fold the swing leg past its range: every goal on the wire stays
    inside the joint table's limits, and status and the log name the joints held."""
    loop = rig.loop
    loop.walk_set({"vx": 0.14, "step_height": 0.06})
    loop.walk_start()
    held: set[str] = set()
    worst = [0.0]

    def watch(r: Rig) -> None:
        record = r.loop.ring.latest()
        target = record["target"]
        worst[0] = max(worst[0], float(np.max(LO - target)), float(np.max(target - HI)))
        if record["cycle"] % 10 == 0:
            held.update(" ".join(reply(r.loop.status())["held"]).replace(",", " ").split())

    with caplog.at_level(logging.WARNING, logger="darwind.loop"):
        rig.run(6.0, each=watch)
    assert worst[0] <= 1e-4, f"a goal {worst[0]:.3f} deg past its limit went out"
    assert {"l_knee", "r_knee"} & held
    assert any("held at the joint limit" in m for m in caplog.messages)
    loop.walk_set({"step_height": 0.03, "vx": 0.05})
    rig.run(6.0)
    assert reply(loop.status())["held"] == []


def test_ball_following_steers_the_zmp_walker(rig: Rig) -> None:
    loop = rig.loop
    loop.attach_camera(lambda pan, tilt: None)
    loop.set_mode("ball_follow")
    left = Observation(0.0, Status.BALL, Detection((100.0, 120.0), 12.0, 10.0, 0.0, 450, 0.95))
    frames = [0]

    def camera(r: Rig) -> None:
        frames[0] += 1
        if frames[0] % 4 == 0:
            r.daemon.vision.put(left)

    rig.run(3.0, each=camera)
    compass, turn, lateral = loop.gait.walk_command()
    assert loop.gait.walking and loop.gait.name == "zmp"
    assert compass > 0.0 and turn > 0.0 and lateral == 0.0
    assert loop.gait.get("vyaw") > 0.0            # turning left, towards the ball
    loop.set_mode("walk")
    assert loop.gait.walk_command()[1] == 0.0     # leaving ball following drops its turn


def test_the_safety_reactions_stop_the_zmp_walker(rig: Rig) -> None:
    loop = rig.loop
    loop.walk_start()
    rig.run(2.0)
    assert reply(loop.estop()) == {"mode": "safe", "safe_state": "crouch"}
    assert not loop.gait.walking and loop.faults & FAULT_BITS["estop"]
    rig.run(1.0)
    assert reply(loop.status())["engine"] == "zmp" and reply(loop.status())["walking"] is False
    assert reply(loop.set_mode("idle")) == {"mode": "starting", "then": "idle"}
    rig.run(5.0, until=lambda: loop.mode == "idle")
    assert leg_targets(loop) == pytest.approx(stance_of(loop, "zmp"), abs=0.05)
