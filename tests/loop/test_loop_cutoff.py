"""The battery cut-off's sequence on its own: trip, wait for the walk, crouch, torque off."""

from __future__ import annotations

import pytest

from darwind.config import load_config
from darwind.loop.commands import CommandError
from darwind.loop.cutoff import CROUCH, CROUCHING, NONE, NOTHING, OFF, STOPPING, TORQUE_OFF, CutOff
from darwind.loop.faults import Faults
from darwind.loop.modes import IDLE, SAFE, WALK

DT = 0.008


def tripped(now: list[float]) -> tuple[CutOff, Faults]:
    faults = Faults()
    config = load_config().loop_config.battery
    cutoff = CutOff(config, faults, DT, timeout_s=2.0, clock=lambda: now[0])
    trips = [cutoff.read(config.cutoff_v - 0.5)
             for _ in range(round((config.cutoff_hold_s + 2.0) / DT))]
    assert trips.count(True) == 1 and cutoff.stage == STOPPING
    return cutoff, faults


@pytest.mark.parametrize("cycles", [1, 2, 3])
def test_the_hold_is_time_however_many_deadlines_the_loop_skipped(cycles: int) -> None:
    # a busy host that makes the loop skip deadlines gives fewer cycles, not a longer hold
    config = load_config().loop_config.battery
    cutoff = CutOff(config, Faults(), DT, timeout_s=2.0, clock=lambda: 0.0)
    reads = 1
    while not cutoff.read(9.0, cycles):
        reads += 1
        assert reads * cycles * DT < config.cutoff_hold_s + 2.0
    # (the first reading starts the smoothing at 9 V: the hold starts at once)
    assert reads * cycles * DT == pytest.approx(config.cutoff_hold_s, abs=cycles * DT + 1e-9)


def test_the_crouch_waits_for_the_walk_then_torque_goes_off_once_it_is_done() -> None:
    now = [100.0]
    cutoff, faults = tripped(now)
    assert "battery_cutoff" in faults.text and "low_voltage" in faults.text
    assert cutoff.next_step(WALK, stopped=False, moving=False, torque=True) == NOTHING
    assert cutoff.next_step(WALK, stopped=True, moving=False, torque=True) == CROUCH
    assert cutoff.stage == CROUCHING
    assert cutoff.next_step(SAFE, stopped=True, moving=True, torque=True) == NOTHING
    assert cutoff.next_step(SAFE, stopped=True, moving=False, torque=True) == TORQUE_OFF
    assert cutoff.stage == OFF
    with pytest.raises(CommandError, match="the battery cut-off holds"):
        cutoff.refuse_walk()


def test_a_walk_that_does_not_ramp_down_in_time_is_crouched_anyway() -> None:
    now = [100.0]
    cutoff, _ = tripped(now)
    assert cutoff.next_step(IDLE, stopped=False, moving=False, torque=True) == NOTHING
    now[0] += 2.1
    assert cutoff.next_step(IDLE, stopped=False, moving=False, torque=True) == CROUCH


def test_a_fall_meanwhile_is_taken_as_it_comes_and_the_cut_off_clears_at_resume() -> None:
    now = [100.0]
    cutoff, faults = tripped(now)
    # already safe (a fall): no crouch of its own, straight on to torque off once still
    assert cutoff.next_step(SAFE, stopped=True, moving=False, torque=True) == NOTHING
    assert cutoff.next_step(SAFE, stopped=True, moving=False, torque=False) == NOTHING
    assert cutoff.stage == OFF
    config = load_config().loop_config.battery
    for _ in range(round(10.0 / DT)):
        cutoff.read(config.resume_v + 0.3)
    assert not cutoff.battery.cutoff and cutoff.stage == NONE
    assert "battery_cutoff" not in faults.text
