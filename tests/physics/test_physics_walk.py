"""The daemon walking the physics body: does it stay up, does it go forward, how fast.

Every walk is the daemon as shipped (physics_helpers.walk: darwind.experiments.rig, its own
start-up and loop, in lockstep through the simulated bus), started once it has stood the robot
up from its crouch in the preset given and the robot has stood still 1 s. These are checks of
the model, not claims about the real robot.
What this model does at its defaults (12 N m/rad at P = 32, the datasheet's back-EMF damping,
Webots masses), measured in 20 s walks at the CPG's default alpha = 1 /s, phase regulation off
unless said (numbers: forward metres; through the daemon they are within 0.01 m of what the
CPG alone, without the loop, walked from a 1 s stand):

- Table 1 walks at A_compass 0 / 2 / 4 / 6 / 8: +0.33 / +0.37 / +0.42 / +0.62 / +0.91 m, and
  falls at 10 (4.4 s) and 12 (3.0 s); the paper's simulation walked up to 13.7. Note the
  0.33 m at A_compass 0: stepping in place creeps forward here. Before the forcing carried the
  amplitudes' own rate (darwind.cpg.core), the start ramp left the balancing sway 5.5 deg off
  its offset in the first cycle and Table 1 fell at 1.5-3 s at every A_compass.
- Backward (negative A_compass) falls over the heels: standing in Table 1's offsets the centre
  of mass is 26 mm behind the sole centre (27 mm in front of the heel edge), and stepping back
  carries it past the heels; A_compass -4 falls at 1.8 s, -8 at 1.3 s.
- Table 1 with the FSR loads fed back (phase regulation on): stays up, +0.28 m in 10 s.
- Table 2 with regulation off is marginal: at its A_compass 9 it falls backward at 2.0 s (also
  at amplitude_ramp 10, 20 and 25 deg/s, while 12 to 18 walk); at A_compass 4 / 6 / 7 / 8 it
  walked +0.35 / +0.47 / +0.51 / +0.55 m in 10 s without the daemon (through it, at 6: +0.44 m).
  Before the change to the forcing it walked at its defaults (about 0.6 m in 10 s) and fell at
  amplitude_ramp 15.
The outcomes are sensitive to the servo model, so the assertions below hold only what these runs
justify.
"""

from __future__ import annotations

import functools

import pytest

import darwind.sim.physics  # noqa: F401  (chooses MUJOCO_GL before mujoco is imported)

pytest.importorskip("mujoco")

from physics_helpers import WalkResult, walk  # noqa: E402

from darwind.cpg import load_preset  # noqa: E402

pytestmark = pytest.mark.physics

WALK_S = 20.0                  # the experiments' walks: 20 s of simulated time
SPEED_SWEEP = (2.0, 4.0, 6.0, 8.0)   # every even A_compass to 10 that walks (10 falls)
MIN_RISE_M = 0.3               # A_compass 8 goes at least this much further than 2 (measured 0.55)
TABLE2_COMPASS = 6.0           # a Table 2 stride that walks here and through the daemon
#                                (tests/physics_bus/test_daemon_walks_physics.py: 7 falls there)


def _report(label: str, result: WalkResult) -> None:
    fell = "no" if result.fell_at_s is None else f"at {result.fell_at_s:.2f} s"
    print(f"{label}: forward {result.forward_m:+.3f} m, sideways {result.sideways_m:+.3f} m, "
          f"yaw {result.yaw_deg:+.1f} deg, fell {fell}, min upright {result.min_upright:.2f}, "
          f"RTF {result.real_time_factor:.1f} (the daemon's loop, bus and physics)")


@functools.lru_cache(maxsize=None)
def _table1_walk(a_compass: float) -> WalkResult:
    """A 20 s walk from standing with Table 1 (the CPG's default alpha = 1), regulation off.
    Cached: several tests read the same walk."""
    assert load_preset("table1")["alpha"] == 1.0
    result = walk("table1", WALK_S, regulation=False, A_compass=a_compass)
    _report(f"Table 1, regulation off, A_compass {a_compass:g}", result)
    return result


def _walked(result: WalkResult) -> bool:
    return result.fell_at_s is None and result.min_upright > 0.8


def _table2_walk(**values: float) -> WalkResult:
    """A 10 s walk from standing with Table 2 and these values, regulation off."""
    result = walk("table2", 10.0, regulation=False, **values)
    _report(f"Table 2, regulation off {values or ''}", result)
    return result


def test_table1_with_fsr_feedback_stays_up_and_moves_forward():
    params = load_preset("table1")                  # A_compass 8, regulation on
    assert params["A_compass"] == 8 and params["regulation"] is True
    result = walk("table1", 10.0)
    _report("Table 1, A_compass 8, loads fed back", result)
    assert result.fell_at_s is None and result.min_upright > 0.8
    assert result.forward_m > 0.0


def test_table2_without_regulation_walks():
    result = _table2_walk(A_compass=TABLE2_COMPASS)
    assert _walked(result)
    assert result.forward_m > 0.3


def test_table2_at_its_own_stride_without_regulation_walks():
    result = _table2_walk()
    assert _walked(result)
    assert result.forward_m > 0.3


def test_table1_at_a_compass_8_walks_half_a_metre_in_20_s():
    result = _table1_walk(8.0)
    assert _walked(result)
    assert result.forward_m >= 0.5


@pytest.mark.slow
def test_table1_speed_rises_with_a_compass():
    # every walk of the sweep goes strictly further than the one with the smaller A_compass
    # before it, and the sweep as a whole rises by MIN_RISE_M
    results = [_table1_walk(a) for a in SPEED_SWEEP]
    assert all(_walked(r) for r in results)
    distances = [r.forward_m for r in results]
    print("A_compass", SPEED_SWEEP, "forward m", [round(d, 3) for d in distances])
    assert all(b > a for a, b in zip(distances, distances[1:]))
    assert distances[-1] - distances[0] >= MIN_RISE_M


def test_table1_at_a_compass_10_walks():
    assert _walked(_table1_walk(10.0))


@pytest.mark.xfail(strict=True, reason="does not reproduce: backward steps carry the centre of "
                   "mass (26 mm behind the sole centre standing) over the heels; A_compass -4 "
                   "falls at 1.8 s, -8 at 1.3 s")
@pytest.mark.parametrize("a_compass", [-4.0, -8.0])
def test_negative_a_compass_walks_backwards(a_compass: float):
    result = _table1_walk(a_compass)
    assert _walked(result)
    assert result.forward_m <= -0.1
