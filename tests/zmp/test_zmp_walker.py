"""The ZMP walker's behaviour through its public step: support, limits, commands, stop."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from zmp_helpers import margin, support_polygon

from darwind.cpg.params import ParamError
from darwind.robot.joints import CPG_TARGET_JOINTS
from darwind.robot.facts import MX28_NO_LOAD_RAD_S
from darwind.zmp import PARAMS, ZmpWalker
from darwind.zmp.walker import COMPASS_M_S_PER_DEG, TURN_DEG_S_PER_DEG

DT = 0.008
LO = np.array([j.min_deg for j in CPG_TARGET_JOINTS])
HI = np.array([j.max_deg for j in CPG_TARGET_JOINTS])
JOINT_NAMES = [j.name for j in CPG_TARGET_JOINTS]
COMMANDS = [{}, {"vx": 0.14}, {"vx": -0.08}, {"vx": 0.0, "vy": 0.08}, {"vx": 0.0, "vy": -0.08},
            {"vx": 0.0, "vyaw": 40.0}, {"vx": 0.0, "vyaw": -40.0},
            {"vx": 0.14, "vy": 0.08, "vyaw": -40.0}]
REF_MARGIN_M = 0.020        # the planned ZMP: at least 20 mm inside the support polygon
PENDULUM_MARGIN_M = 0.015   # the pendulum's ZMP (what the planned motion produces): 15 mm


def _run(walker: ZmpWalker, seconds: float, stop_at: float | None = None):
    for k in range(round(seconds / DT)):
        if stop_at is not None and k == round(stop_at / DT):
            walker.stop()
        yield walker.step(DT, math.nan, math.nan)


@pytest.mark.parametrize("command", COMMANDS)
def test_the_planned_zmp_stays_inside_the_support_polygon(command: dict) -> None:
    """From standing through the start, every step and the stop: the reference ZMP keeps 20 mm
    and the pendulum's ZMP 15 mm from the edge of the soles that carry the robot."""
    walker = ZmpWalker(command)
    walker.start()
    worst_ref = worst_zmp = math.inf
    for out in _run(walker, 12.0, stop_at=9.0):
        polygon = support_polygon(out)
        worst_ref = min(worst_ref, margin((out.zmp_ref[0], out.zmp_ref[1]), polygon))
        worst_zmp = min(worst_zmp, margin((out.zmp[0], out.zmp[1]), polygon))
    assert walker.stopped
    assert worst_ref >= REF_MARGIN_M, worst_ref
    assert worst_zmp >= PENDULUM_MARGIN_M, worst_zmp


@settings(max_examples=25, deadline=None)
@given(vx=st.floats(PARAMS["vx"].min, PARAMS["vx"].max),
       vy=st.floats(PARAMS["vy"].min, PARAMS["vy"].max),
       vyaw=st.floats(PARAMS["vyaw"].min, PARAMS["vyaw"].max))
def test_any_command_in_range_keeps_every_target_inside_its_limits(vx, vy, vyaw) -> None:
    """Any command the ranges allow, with the default footstep bounds: nothing is clamped or
    out of reach, and no target moves faster than an MX-28 can (55 rpm, 2.6 deg per 8 ms)."""
    walker = ZmpWalker({"vx": vx, "vy": vy, "vyaw": vyaw})
    walker.start()
    fastest = math.degrees(MX28_NO_LOAD_RAD_S) * DT
    previous = np.array(walker.offset_posture())
    for out in _run(walker, 6.0, stop_at=4.5):
        targets = np.array(out.targets)
        assert out.clamped == () and not out.unreachable
        assert np.all(targets >= LO) and np.all(targets <= HI)
        assert np.max(np.abs(targets - previous)) <= fastest + 1e-9
        previous = targets


def test_a_target_past_a_limit_is_held_at_it_and_named() -> None:
    """6 cm steps up from the 86 deg crouch fold the swing leg's pitch joints past their range:
    the target sent is the limit itself, and the joint is named in that step's output."""
    walker = ZmpWalker({"vx": 0.14, "step_height": 0.06})
    walker.start()
    seen: set[str] = set()
    for out in _run(walker, 6.0):
        targets = np.array(out.targets)
        assert np.all(targets >= LO) and np.all(targets <= HI)
        for name in out.clamped:
            i = JOINT_NAMES.index(name)
            assert targets[i] in (LO[i], HI[i])
        seen.update(out.clamped)
    assert seen and all(name.endswith(("hip_pitch", "ankle_pitch", "knee")) for name in seen)


def test_a_foot_out_of_reach_straightens_its_leg_towards_it_and_says_so() -> None:
    """Long steps from a tall stance put the trailing foot out of the leg's reach: that leg
    straightens towards it (its knee reaching 0 while the output reports it, as fast as a servo
    turns), every target finite and within limits."""
    walker = ZmpWalker({"body_height": 0.335, "vx": 0.14, "max_step_x": 0.1})
    walker.start()
    straightest = []
    knees = [JOINT_NAMES.index("l_knee"), JOINT_NAMES.index("r_knee")]
    for out in _run(walker, 6.0):
        targets = np.array(out.targets)
        assert np.all(np.isfinite(targets)) and np.all(targets >= LO) and np.all(targets <= HI)
        if out.unreachable:
            straightest.append(min(abs(targets[i]) for i in knees))
    assert straightest and min(straightest) < 3.0


def test_commands_out_of_range_are_refused_and_change_nothing() -> None:
    walker = ZmpWalker()
    with pytest.raises(ParamError, match=r"vx: 0.5 is outside the allowed range -0.08 \.\.\. 0.14"):
        walker.set("vx", 0.5)
    with pytest.raises(ParamError, match="unknown ZMP parameter; did you mean vx"):
        walker.set("vxx", 0.1)
    before = walker.walk_command()
    with pytest.raises(ParamError, match="vyaw"):
        walker.set_walk(8.0, 40.0, 0.0)        # turn 40 deg -> 62.5 deg/s, past 40
    assert walker.walk_command() == before


def test_the_walk_command_maps_compass_and_turn_onto_speeds() -> None:
    walker = ZmpWalker()
    walker.set_walk(11.0, 4.0, 0.02)
    assert walker.get("vx") == pytest.approx(0.085)          # the paper's Table 3 speed
    assert walker.get("vyaw") == pytest.approx(4.0 * TURN_DEG_S_PER_DEG)
    assert walker.get("vy") == 0.02
    assert walker.walk_command() == pytest.approx((11.0, 4.0, 0.02))
    assert COMPASS_M_S_PER_DEG * 16 <= PARAMS["vx"].max


def test_posture_changes_wait_for_standing() -> None:
    walker = ZmpWalker()
    walker.start()
    for _ in _run(walker, 2.0):
        pass
    with pytest.raises(ParamError, match="body_height: can change only while the ZMP walker "
                                         "stands"):
        walker.set("body_height", 0.28)
    walker.stop()
    for _ in _run(walker, 4.0):
        pass
    assert walker.stopped
    crouched = walker.offset_posture()
    walker.set("body_height", 0.28)
    assert walker.offset_posture()[3] > crouched[3] + 5.0      # the knees bend more


def test_a_posture_the_legs_cannot_take_is_refused_and_the_walker_stays_as_it_was() -> None:
    walker = ZmpWalker()
    standing = walker.offset_posture()
    with pytest.raises(ParamError, match="knee past its limit"):
        walker.set("body_height", 0.22)
    assert walker.get("body_height") == PARAMS["body_height"].default
    assert walker.offset_posture() == standing


def test_a_stopped_walk_ends_standing_in_the_offset_posture() -> None:
    """Walking forward and turning, then stop: the closing step puts the feet side by side,
    the centre of mass settles between them, and the joints are the standing posture again."""
    walker = ZmpWalker({"vyaw": 10.0})
    walker.start()
    stopped_at = None
    for out in _run(walker, 12.0, stop_at=6.0):
        if stopped_at is None and walker.stopped:
            stopped_at = out.time
    assert stopped_at is not None and stopped_at < 6.0 + 4.0
    (lx, ly, _, lyaw), (rx, ry, _, ryaw) = out.feet
    assert lyaw == pytest.approx(ryaw)
    assert math.hypot(lx - rx, ly - ry) == pytest.approx(PARAMS["foot_spacing"].default)
    assert out.targets == pytest.approx(walker.offset_posture(), abs=1e-6)


def _landings(walker: ZmpWalker, seconds: float) -> list[tuple[str, list[float]]]:
    """(leg, foothold) of each landing: the swing foot where it is when single support ends."""
    landings, last = [], "both"
    for out in _run(walker, seconds):
        if last in ("L", "R") and out.support == "both":
            leg = 1 if last == "L" else 0
            landings.append(("LR"[leg], list(out.feet[leg])))
        last = out.support
    return landings


def test_forward_steps_land_vx_times_the_step_time_apart() -> None:
    walker = ZmpWalker({"vx": 0.08})
    walker.start()
    landings = _landings(walker, 8.0)
    xs = [f[0] for _, f in landings]
    step = 0.08 * PARAMS["cycle_period"].default / 2
    assert np.diff(xs)[1:] == pytest.approx(step, abs=1e-9)
    assert [leg for leg, _ in landings][:2] == ["L", "R"]


def test_sideways_the_leading_foot_steps_out_and_the_other_closes() -> None:
    walker = ZmpWalker({"vx": 0.0, "vy": -0.03})
    walker.start()
    landings = _landings(walker, 8.0)
    assert landings[0][0] == "R"                      # moving right: the right foot leads
    spacing = PARAMS["foot_spacing"].default
    step = 2 * 0.03 * PARAMS["cycle_period"].default / 2
    for (leg, foot), (_, other) in zip(landings[1:], landings):
        gap = abs(foot[1] - other[1])
        assert gap == pytest.approx(spacing + step if leg == "R" else spacing, abs=1e-9)


def test_a_step_beyond_its_bound_is_held_and_reported() -> None:
    """vx 0.14 m/s asks for 0.0896 m steps; max_step_x is 0.08: the steps are 0.08 and the
    output says the command was held back."""
    walker = ZmpWalker({"vx": 0.14})
    walker.start()
    held = any(out.step_held for out in _run(walker, 3.0))
    assert held
    walker = ZmpWalker({"vx": 0.14})
    walker.start()
    xs = [f[0] for _, f in _landings(walker, 8.0)]
    assert max(np.diff(xs)) == pytest.approx(0.08, abs=1e-9)


def test_phases_follow_the_cpg_convention() -> None:
    """A leg's phase is in [-pi/2, pi/2] exactly while it swings, and crosses 0 at mid-swing."""
    walker = ZmpWalker()
    walker.start()
    for out in _run(walker, 8.0):
        for leg, side in enumerate("LR"):
            swinging = out.support == "LR"[1 - leg]
            in_swing = -math.pi / 2 <= out.phases[leg] <= math.pi / 2
            assert swinging == in_swing or abs(abs(out.phases[leg]) - math.pi / 2) < 0.03, (
                out.time, side, out.support, out.phases)


def test_the_walker_is_deterministic_and_needs_its_own_dt() -> None:
    a, b = ZmpWalker({"vyaw": 5.0}), ZmpWalker({"vyaw": 5.0})
    a.start()
    b.start()
    for _ in range(500):
        assert a.step(DT).targets == b.step(DT).targets
    with pytest.raises(ValueError, match="built for 0.008 s cycles"):
        a.step(0.01)
