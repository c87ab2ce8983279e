"""Phase regulation on the physics body: what the foot-load feedback buys, measured.

The paper (Fig. 18/19, 5.3) found that phase regulation lets the robot walk slopes it falls on
without it and tolerates A_compass past 8. With darwind's contact test (darwind.cpg.params:
a foot's share of both feet's load, loaded above 0.35 and unloaded below 0.15; the lift-off hold
only while it bears above 0.9 of the weight; an early touchdown only after the foot was lifted)
almost all of regulation's work is the early-touchdown advance (a_adv), which fires at every
step here, in the walk's steady state at phi ~ 0.04, the start of its window: the servos' sag
barely lets the swing foot leave the floor (test_physics_touchdown.py takes the chain apart).
Like the paper's, the regulated walk is slower (its steps are shorter).

The tests run the daemon as shipped (physics_helpers.walk: its start-up, loop and foot
decoders), 12 s once it has stood the robot up (darwind.experiments.rig), on the corrected body
(docs/physics-model.md); measured so: Table 2 flat +0.46 m with regulation (its phase at
6.7 rad/s against omega 5.2, 25 early touchdowns in 12 s); Table 1 +0.34 m with it; Table 1 up
4 deg falls at 3.0 s without regulation and walks +0.27 m with it (Fig. 19 in the paper's
simulation). What does not reproduce on this body is held by strict xfails: Table 2 up 4 deg
falls both ways at the CPG's own start, and at A_compass 14 regulation falls where the open-loop
gait walks (docs/experiments.md, robot and regulation-range). These are checks of this model,
not claims about the real robot, so the margins below are wide.
"""

from __future__ import annotations

import pytest

import darwind.sim.physics  # noqa: F401  (chooses MUJOCO_GL before mujoco is imported)

pytest.importorskip("mujoco")

from physics_helpers import walk  # noqa: E402

from darwind.cpg import load_preset  # noqa: E402

pytestmark = pytest.mark.physics

SECONDS = 12.0


def _walk(preset: str, slope_deg: float = 0.0, **values: float | bool):
    """A walk of SECONDS on a floor rising slope_deg towards the robot's forward."""
    result = walk(preset, SECONDS, slope_deg=slope_deg, **values)
    params = dict(load_preset(preset), **values)
    fell = "no" if result.fell_at_s is None else f"at {result.fell_at_s:.2f} s"
    print(f"slope {slope_deg:+g} deg, A_compass {params['A_compass']:g}, regulation "
          f"{'on' if params['regulation'] else 'off'}: forward {result.forward_m:+.3f} m, "
          f"fell {fell}, events {dict(result.events)}")
    return result


def test_table2_with_regulation_walks_and_the_lift_off_hold_no_longer_stalls_it():
    params = load_preset("table2")                      # regulation on, every mechanism
    result = _walk("table2")
    rate = result.phase_travel_rad / SECONDS
    events = result.events
    print(f"Table 2, regulation on: mean phase rate {rate:.2f} rad/s (omega {params['omega']:g})")
    assert result.fell_at_s is None and result.min_upright > 0.6   # has not fallen
    assert result.forward_m > 0.2                       # 0.46 m in 12 s
    assert events.get("b_del", 0) <= 2                  # it held nearly every lift-off before
    assert rate > params["omega"]                       # not held back (it was 3.6 rad/s)
    assert events.get("a_adv", 0) >= 10                 # early touchdowns are acted on


@pytest.mark.xfail(strict=True, reason="does not reproduce in this body: 4 deg uphill, regulation "
                   "off falls at 1.75 s and on at 2.2 s; 5 deg downhill both fall sideways at "
                   "1.3 s; 3 deg downhill both walk (0.71 m off, 0.53 m on, in 12 s)")
@pytest.mark.slow
def test_regulation_walks_up_the_slope_the_real_robot_did_and_the_open_loop_gait_falls_on():
    """Section 5.3: the real robot walked up about 4 deg with phase regulation, not without."""
    off = _walk("table2", 4.0, regulation=False)        # 4 deg uphill
    on = _walk("table2", 4.0)
    assert off.fell_at_s is not None
    assert on.fell_at_s is None and on.forward_m > 0.2


@pytest.mark.xfail(strict=True, reason="does not reproduce in this body: without regulation "
                   "Table 2 walks A_compass 12, 14 and 16 (1.01, 1.19, 1.37 m in 12 s); with it "
                   "it walks 12 (0.75 m) and falls forward at 14 (4.6 s) and 16 (4.3 s)")
@pytest.mark.slow
def test_regulation_tolerates_a_compass_amplitude_the_open_loop_gait_falls_at():
    off = _walk("table2", regulation=False, A_compass=14.0)
    on = _walk("table2", A_compass=14.0)
    assert off.fell_at_s is not None
    assert on.fell_at_s is None and on.forward_m > 0.3


def test_table1_walks_with_regulation():
    on = _walk("table1")                                # A_compass 8, regulation on
    assert on.fell_at_s is None and on.forward_m > 0.15  # 0.34 m in 12 s


@pytest.mark.parametrize("slope_deg", [4.0, -3.0])
@pytest.mark.slow
def test_table1_walks_the_papers_simulated_slopes_only_with_regulation(slope_deg: float):
    """Fig. 19: the paper's simulation walked 4.5 deg up and 3.4 deg down with phase regulation
    and fell without it. Table 1 here: +4 deg falls at 3.0 s without it, -3 deg at 2.1 s; with
    it both walk (+4 deg: 0.27 m in 12 s)."""
    off = _walk("table1", slope_deg, regulation=False)
    on = _walk("table1", slope_deg)
    assert off.fell_at_s is not None
    assert on.fell_at_s is None and on.forward_m > 0.15
