"""Phase regulation (Eq. 25-37): the paper's Fig. 17 cases with scripted foot loads.

Each case walks Table 2 open loop to a chosen phase of the left leg, then turns regulation on
and feeds the loads of the situation. Windows: advances a_adv on [0, pi/2) and b_adv on
[-pi, -pi/2); delays a_del on |phi - pi/2| < w and b_del on |phi + pi/2| < w (w = 0.1 rad).
Contact: a foot is loaded (delta) above 35 % of both feet's load and unloaded below 15 %, and
bears the body (beta, what b_del holds on) above 90 % until below 85 %, over an absolute floor
(in the air below 5 N, a share counts only above 9 N). (LOADED, LOADED) is double support:
both loaded, neither bearing; (LOADED, AIR) puts the whole body on the left foot.
"""

from __future__ import annotations

import math

import pytest
from cpg_helpers import DT, run

from darwind.cpg import Cpg, CpgEvent, SyntheticLoads, load_preset, load_primitives
from darwind.cpg.conventions import HALF_PI, JOINTS

W = 0.1      # the default delay half-width
# s a held phase is watched: it creeps at omega/31 = 0.17 rad/s, and enters the window up to one
# step (0.042 rad) past its edge, so in 0.3 s it cannot cross the window's first half (0.1 rad)
HOLD = 0.3
LOADED, AIR = 20.0, 0.0
PRIMITIVES = load_primitives()


def walking_at(lo: float, hi: float, **overrides: float | bool) -> Cpg:
    """Table 2 walking open loop until lo <= phi_L < hi, then regulation as configured."""
    cpg = Cpg({**load_preset("table2"), **overrides})
    regulation = cpg.get("regulation")
    cpg.set("regulation", False)
    cpg.start()
    run(cpg, 8.0)
    while not lo <= cpg.phases[0] < hi:
        cpg.step(DT, 0.0, 0.0)
    cpg.set("regulation", regulation)
    return cpg


def profile(joint: str, phase: float) -> float:
    """Table 2's summed analytic profile of a left joint (degrees, without its offset)."""
    amplitudes = load_preset("table2")
    return sum(p.profile(phase, "L", amplitudes).get(joint, 0.0) for p in PRIMITIVES.enabled)


def steps_until(cpg: Cpg, done, loads: tuple[float, float], limit: int) -> tuple[int, list]:
    """Step with loads until done(step output), at most limit steps: (steps taken, events)."""
    events = []
    for n in range(1, limit + 1):
        out = cpg.step(DT, *loads)
        events.extend(out.events)
        if done(out):
            return n, events
    return limit + 1, events


def past(phase: float):
    """A steps_until condition: the left phase has reached phase."""
    return lambda out: out.phases[0] >= phase


def acting(mechanism: str):
    """A steps_until condition: mechanism acts on the left leg."""
    return lambda out: out.active[0] == mechanism


def hold(cpg: Cpg, loads: tuple[float, float], seconds: float) -> tuple[list[float], list]:
    """Step with loads for seconds: (the left phases seen, the events)."""
    phases, events = [], []
    for _ in range(round(seconds / DT)):
        out = cpg.step(DT, *loads)
        phases.append(out.phases[0])
        events.extend(out.events)
    return phases, events


def left(events: list[CpgEvent]) -> list[str]:
    """The mechanisms of the left leg's events, in order."""
    return [e.mechanism for e in events if e.leg == "L"]


def assert_joints_held(before: list[float], after: list[float]) -> None:
    """No left joint moved more than the rest of one normal step does (well under 1 deg)."""
    for joint, b, a in zip(JOINTS, before[:6], after[:6]):
        assert abs(a - b) < 1.0, joint


# ------------------------------------------------------------------ early touchdown (Fig. 17 A)

def test_early_touchdown_in_late_swing_advances_past_pi_2_within_two_steps_and_holds_z() -> None:
    cpg = walking_at(0.3, 0.4)
    start, t0, before = cpg.phases[0], cpg.time, cpg.targets
    n, events = steps_until(cpg, past(HALF_PI), (LOADED, LOADED), 2)
    assert n <= 2
    assert HALF_PI <= cpg.phases[0] < HALF_PI + cpg.get("omega") * DT  # no overshoot
    assert events[0] == CpgEvent("a_adv", "L", start, t0)
    assert left(events) == ["a_adv"]
    assert_joints_held(before, cpg.targets)
    # following the profile through the jump would have straightened the knee by > 10 deg
    assert profile("knee", start) - profile("knee", cpg.phases[0]) > 10.0


def test_a_foot_that_never_lifted_has_no_early_touchdown() -> None:
    # at start the first swing foot may stay on the ground: loaded, but not a touchdown
    cpg = Cpg(load_preset("table2"))
    cpg.start()
    n, events = steps_until(cpg, past(HALF_PI), (LOADED, LOADED), 200)
    assert n <= 200 and events == []
    assert HALF_PI <= cpg.phases[0] < HALF_PI + cpg.get("omega") * DT  # at the nominal rate
    # once the foot has been unloaded, loading it again in late swing is a touchdown
    twin = walking_at(0.3, 0.4)
    cpg.set("regulation", False)
    while not 0.3 <= cpg.phases[0] < 0.4:
        cpg.step(DT, LOADED, LOADED)
    cpg.set("regulation", True)
    n, events = steps_until(cpg, past(HALF_PI), (LOADED, LOADED), 2)
    assert n > 2 and events == []                  # still never lifted since the last stance
    n, events = steps_until(twin, past(HALF_PI), (LOADED, LOADED), 2)
    assert n <= 2 and left(events) == ["a_adv"]    # lifted (walking_at's 0 N), then landed


def test_touchdown_at_mid_swing_still_lands_within_two_steps() -> None:
    # the far end of the advance window: pi/2 of phase to cover
    cpg = walking_at(0.0, 0.05)
    n, events = steps_until(cpg, past(HALF_PI), (LOADED, LOADED), 2)
    assert n <= 2 and left(events) == ["a_adv"]


# -------------------------------------------------------------------------- late touchdown

def test_no_touchdown_at_pi_2_holds_the_phase_until_contact() -> None:
    cpg = walking_at(0.8, 0.9)
    n, events = steps_until(cpg, acting("a_del"), (AIR, LOADED), 200)
    assert n <= 200 and left(events) == ["a_del"]
    assert HALF_PI - W <= cpg.phases[0] < HALF_PI - W + cpg.get("omega") * DT
    phases, events = hold(cpg, (AIR, LOADED), HOLD)
    assert all(HALF_PI - W <= p < HALF_PI for p in phases)  # held before stance
    assert left(events) == []                                # one hold, one event
    n, events = steps_until(cpg, past(HALF_PI), (LOADED, LOADED), 2)
    assert n <= 2 and left(events) == ["a_adv"]              # contact releases it into stance


# ------------------------------------------------------------------- late unload (Fig. 17 C)

def test_load_persisting_at_minus_pi_2_holds_the_phase_until_unload() -> None:
    cpg = walking_at(-2.2, -2.1)
    n, events = steps_until(cpg, acting("b_del"), (LOADED, AIR), 200)
    assert n <= 200 and left(events) == ["b_del"]
    assert -HALF_PI - W <= cpg.phases[0] < -HALF_PI - W + cpg.get("omega") * DT
    phases, events = hold(cpg, (LOADED, AIR), HOLD)
    assert all(-HALF_PI - W <= p < -HALF_PI for p in phases)  # held before swing
    assert left(events) == []
    n, events = steps_until(cpg, past(-HALF_PI), (AIR, LOADED), 2)
    assert n <= 2 and left(events) == ["b_adv"]               # the unload releases it into swing


def test_the_lift_off_hold_lets_go_when_the_other_foot_takes_the_weight() -> None:
    # the physics finding behind beta: at -pi/2 the lifting foot still carries 70-80 % of the
    # weight; holding that would freeze the sway that unloads it
    cpg = walking_at(-2.2, -2.1)
    n, events = steps_until(cpg, acting("b_del"), (LOADED, AIR), 200)
    assert n <= 200
    phases, events = hold(cpg, (22.0, 6.0), HOLD)               # 79 %: the hold lets go
    assert left(events) == [] and cpg.phases[0] > -HALF_PI + W  # and the leg swings on
    assert max(b - a for a, b in zip(phases, phases[1:])) < 1.1 * cpg.get("omega") * DT


def test_a_normal_lift_off_share_does_not_hold() -> None:
    cpg = walking_at(-2.2, -2.1)
    for loads in ((LOADED, LOADED), (22.0, 6.0), (25.0, 3.0)):  # 50 %, 79 %, 89 % of the weight
        twin = walking_at(-2.2, -2.1)
        n, events = steps_until(twin, past(-HALF_PI + W), loads, 200)
        assert n <= 200 and "b_del" not in left(events), loads
    n, events = steps_until(cpg, past(-HALF_PI + W), (27.0, 1.0), 200)  # 96 %: held
    assert n > 100 and left(events) == ["b_del"]  # vs 16 steps unheld


# ------------------------------------------------------------------- early unload (Fig. 17 B)

def test_early_unload_in_late_stance_advances_into_swing_and_holds_z() -> None:
    cpg = walking_at(-2.6, -2.5)
    start, before = cpg.phases[0], cpg.targets
    n, events = steps_until(cpg, past(-HALF_PI), (AIR, LOADED), 2)
    assert n <= 2
    assert -HALF_PI <= cpg.phases[0] < -HALF_PI + cpg.get("omega") * DT
    assert left(events) == ["b_adv"]
    assert_joints_held(before, cpg.targets)
    assert abs(profile("hip_roll", start) - profile("hip_roll", cpg.phases[0])) > 3.0


# ------------------------------------------------------------------------- switches

CASES = {  # mechanism: (left phase window to start in, loads step by step)
    "a_adv": ((0.3, 0.4), [(LOADED, LOADED)] * 2),
    "a_del": ((1.35, 1.4), [(AIR, LOADED)] * 60),
    "b_adv": ((-2.6, -2.5), [(AIR, LOADED)] * 2),
    "b_del": ((-1.8, -1.75), [(LOADED, AIR)] * 60),
}


def play(cpg: Cpg, script: list[tuple[float, float]]) -> list[CpgEvent]:
    """Step through a load script; the events seen."""
    events = []
    for loads in script:
        events.extend(cpg.step(DT, *loads).events)
    return events


@pytest.mark.parametrize("mechanism", CASES)
def test_each_mechanism_has_its_own_switch(mechanism: str) -> None:
    window, script = CASES[mechanism]
    assert mechanism in left(play(walking_at(*window), script))
    switched_off = walking_at(*window, **{f"reg_{mechanism}": False})
    assert mechanism not in left(play(switched_off, script))


@pytest.mark.parametrize("mechanism", CASES)
def test_with_regulation_off_none_of_the_cases_happen(mechanism: str) -> None:
    window, script = CASES[mechanism]
    cpg, twin = walking_at(*window, regulation=False), walking_at(*window, regulation=False)
    assert play(cpg, script) == []
    play(twin, [(0.0, 0.0)] * len(script))  # the loads make no difference at all
    assert cpg.phases == twin.phases and cpg.targets == twin.targets


def synthetic_walk(**overrides: float | bool) -> list[CpgEvent]:
    """Table 2 on synthetic loads: 10 s with an early touchdown and an early unload (a_adv,
    b_adv), then 10 s of touchdown and unload on time (a_del, b_del: the landing foot takes
    the weight only from pi/2 on, so the lifting one bears it all at -pi/2)."""
    events = []
    for loads in (SyntheticLoads(touchdown=-0.3, liftoff=-0.05), SyntheticLoads()):
        cpg = Cpg({**load_preset("table2"), **overrides})
        cpg.start()
        for _ in range(round(10.0 / DT)):
            events.extend(cpg.step(DT, *loads(*cpg.phases)).events)
    return events


def test_one_switch_turns_all_four_mechanisms_off() -> None:
    events = synthetic_walk()
    assert {e.mechanism for e in events} == {"a_adv", "a_del", "b_adv", "b_del"}
    assert {e.leg for e in events} == {"L", "R"}
    assert synthetic_walk(regulation=False) == []
    each_off = {f"reg_{m}": False for m in CASES}
    assert synthetic_walk(**each_off) == []


WINDOWS = {"a_adv": (0.0, HALF_PI), "b_adv": (-math.pi, -HALF_PI),
           "a_del": (HALF_PI - W, HALF_PI + W), "b_del": (-HALF_PI - W, -HALF_PI + W)}


def test_events_carry_mechanism_leg_phase_and_time_of_their_trigger() -> None:
    events = synthetic_walk()
    assert len(events) > 20
    for event in events:
        assert event.leg in ("L", "R")
        lo, hi = WINDOWS[event.mechanism]
        assert lo <= event.phase < hi
        assert 0.0 <= event.time < 10.0 + 1e-9
        assert event.time / DT == pytest.approx(round(event.time / DT), abs=1e-6)  # a step start


# ------------------------------------------------------------------------- foot contact

def test_foot_contact_has_a_threshold_and_hysteresis_per_foot() -> None:
    # the absolute floor: 7 N, hysteresis 4 N: in the air below 5, may count as loaded above 9
    cpg = Cpg(load_preset("table2"))
    cpg.set("load_threshold_R", 12.0)  # right: in the air below 10, a share counts above 14
    sequence = [  # (load_L, load_R) -> (delta_L, delta_R), starting loaded (standing)
        ((6.0, 11.0), (True, True)),
        ((4.9, 9.9), (False, False)),
        ((8.9, 13.9), (False, False)),     # 39 % and 61 %, but neither above its floor
        ((9.1, 14.1), (True, True)),
        ((math.nan, math.nan), (True, True)),  # a missing reading keeps the last state
        ((5.1, 10.1), (True, True)),
        ((4.0, 9.0), (False, False)),
    ]
    for loads, expected in sequence:
        assert tuple(cpg.step(DT, *loads).loaded) == expected, loads


def test_foot_contact_is_a_share_of_the_weight_with_hysteresis() -> None:
    cpg = Cpg(load_preset("table2"))  # loaded above 35 %, unloaded below 15 %
    sequence = [  # (load_L, load_R) -> delta_L, bearing_L
        ((14.0, 14.0), (True, False)),    # double support: both loaded, neither bears the body
        ((11.0, 89.0), (False, False)),   # 11 %: above the floor (11 N), but below 15 %
        ((20.0, 80.0), (False, False)),   # 20 %: in the band, stays unloaded ...
        ((20.0, 80.0), (False, False)),
        ((36.0, 64.0), (True, False)),    # ... until above 35 %
        ((25.0, 75.0), (True, False)),    # 25 %: in the band, stays loaded
        ((91.0, 9.0), (True, True)),      # 91 %: bears the body
        ((87.0, 13.0), (True, True)),     # 87 %: in beta's band, still bears it
        ((84.0, 16.0), (True, False)),    # 84 %: no longer
        ((12.0, math.nan), (True, False)),  # 43 %: the right foot's last 16 N stand in, not 0
        ((28.0, 0.0), (True, True)),      # alone on the left foot
        ((28.0, 400.0), (False, False)),  # a share, not newtons: 7 % of a heavier robot
    ]
    for loads, expected in sequence:
        out = cpg.step(DT, *loads)
        assert (out.loaded[0], out.bearing[0]) == expected, loads


def test_the_share_thresholds_do_not_depend_on_the_robot_mass() -> None:
    light, heavy = Cpg(load_preset("table2")), Cpg(load_preset("table2"))
    for share in (0.5, 0.3, 0.1, 0.2, 0.4, 0.95, 0.87, 0.8):
        a = light.step(DT, 30.0 * share, 30.0 * (1 - share))
        b = heavy.step(DT, 300.0 * share, 300.0 * (1 - share))
        assert (a.loaded[0], a.bearing[0]) == (b.loaded[0], b.bearing[0]), share
