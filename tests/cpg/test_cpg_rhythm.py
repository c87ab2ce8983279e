"""Rhythm layer: anti-phase locking (and not the paper's printed in-phase sign), step period."""

from __future__ import annotations

import math

import pytest
from cpg_helpers import DT, open_loop, run
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from darwind.cpg import Cpg
from darwind.cpg.conventions import wrap_phase

phases = st.floats(-math.pi, math.pi, exclude_max=True)


def walker(phase_left: float, phase_right: float, **overrides: float) -> Cpg:
    """An open-loop CPG walking from the given phases."""
    cpg = Cpg(open_loop(**overrides))
    cpg.reset(phase_left, phase_right)
    cpg.start()
    return cpg


def difference(cpg: Cpg) -> float:
    """phi_R - phi_L wrapped to [-pi, pi)."""
    left, right = cpg.phases
    return wrap_phase(right - left)


@settings(max_examples=40, deadline=None)
@given(phases, phases)
def test_legs_lock_in_anti_phase_from_random_phases_within_5_s(left: float, right: float) -> None:
    # dDelta/dt = 2k sin(Delta): from |Delta0| >= 0.02 rad the distance to pi after 5 s at k = 1
    # is at most 2 / (tan(0.01) e^10) = 0.009 rad.
    assume(abs(wrap_phase(right - left)) >= 0.02)
    cpg = walker(left, right, k=1.0)
    run(cpg, 5.0)
    assert abs(wrap_phase(difference(cpg) - math.pi)) < 0.02
    run(cpg, 1.0)
    assert abs(wrap_phase(difference(cpg) - math.pi)) < 0.005  # and stays there


@pytest.mark.parametrize("k", [0.5, 1.0, 2.0])
def test_phase_difference_follows_the_anti_phase_law(k: float) -> None:
    # With the coupling k sin(phi_o - phi_i + pi), tan(Delta/2) = tan(Delta0/2) e^{2kt}. The
    # paper's printed k sin(phi_i - phi_o + pi) gives e^{-2kt}: the legs would fall in phase.
    # Euler's error while locking stays below 0.01 rad; the printed sign, or k for 2k, misses
    # by more than 1 rad.
    delta0 = 0.5
    cpg = walker(0.0, delta0, k=k)
    run(cpg, 1.0)
    expected = 2.0 * math.atan(math.tan(delta0 / 2) * math.exp(2 * k * 1.0))
    assert difference(cpg) == pytest.approx(expected, abs=0.01)


def test_nearly_in_phase_legs_are_pushed_apart_not_together() -> None:
    # The printed sign makes in-phase stable: this is the test it would fail.
    cpg = walker(0.0, 0.1, k=1.0)
    cpg.step(DT, 0.0, 0.0)
    left, right = cpg.phases
    omega = cpg.get("omega")
    assert left < omega * DT < right  # the leading leg speeds up, the lagging leg slows down
    run(cpg, 5.0)
    assert abs(wrap_phase(difference(cpg) - math.pi)) < 0.05


def test_without_coupling_the_phase_difference_is_kept() -> None:
    cpg = walker(0.0, 1.0, k=0.0)
    run(cpg, 5.0)
    assert difference(cpg) == pytest.approx(1.0, abs=1e-9)


def upward_crossings(cpg: Cpg, seconds: float) -> list[float]:
    """Times at which phi_L passes 0 going up, interpolated within the step."""
    times = []
    previous = cpg.phases[0]
    for _ in range(round(seconds / DT)):
        out = cpg.step(DT, 0.0, 0.0)
        phase = out.phases[0]
        if previous < 0.0 <= phase:
            times.append(out.time - DT * phase / (phase - previous))
        previous = phase
    return times


@pytest.mark.parametrize("omega", [2.0, 4.9, 5.236, 9.0])
def test_step_period_is_two_pi_over_omega_without_feedback(omega: float) -> None:
    cpg = walker(-math.pi / 2, math.pi / 2, omega=omega)
    times = upward_crossings(cpg, 12.0)
    periods = [b - a for a, b in zip(times, times[1:])]
    assert len(periods) >= 2
    for period in periods:
        assert period == pytest.approx(2 * math.pi / omega, rel=1e-9)


def test_step_period_does_not_depend_on_the_pattern() -> None:
    # The rhythm layer drives the pattern layer, never the other way round.
    quiet = walker(-math.pi / 2, math.pi / 2, A_balancing=0, A_hip=0, A_knee=0, A_compass=0,
                   A_yield=0, A_rotation=0)
    busy = walker(-math.pi / 2, math.pi / 2, A_turn=15)
    assert upward_crossings(quiet, 6.0) == upward_crossings(busy, 6.0)


def test_a_change_of_omega_changes_the_period_from_then_on() -> None:
    cpg = walker(-math.pi / 2, math.pi / 2, omega=4.0)
    run(cpg, 2.0)
    cpg.set("omega", 8.0)
    times = upward_crossings(cpg, 6.0)
    assert times[2] - times[1] == pytest.approx(2 * math.pi / 8.0, rel=1e-9)
