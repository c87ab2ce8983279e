"""Getting up: which motion the accelerometer asks for, and the physics robot pushed over
forward and backward, got up by the daemon's loop (darwind.experiments.getup through the Rig)
with the shipped motions, standing in its offset posture and then walking."""

from __future__ import annotations

import pytest

import darwind.sim.physics  # noqa: F401  (chooses MUJOCO_GL before mujoco is imported)
from darwind.motion.getup import BACK, FRONT, HEAD, SIDE, UPRIGHT, getup_motion, lying_on
from darwind.motion.library import load_motions


@pytest.mark.parametrize("accel, lying, motion", [
    ((0.02, -0.98, 0.1), FRONT, "getup_front"),      # face down: Y reads -1 g
    ((-0.1, 0.95, -0.2), BACK, "getup_back"),
    ((0.9, -0.3, 0.2), SIDE, None),
    ((0.0, 0.1, 1.0), UPRIGHT, None),
    ((0.1, 0.2, -0.97), HEAD, None),
])
def test_the_lying_side_picks_the_motion(accel, lying, motion):
    assert lying_on(*accel) == lying
    assert getup_motion(*accel) == motion


def test_every_motion_the_choice_names_is_shipped():
    lib = load_motions()
    assert getup_motion(0.0, -1.0, 0.0) in lib and getup_motion(0.0, 1.0, 0.0) in lib


@pytest.mark.physics
@pytest.mark.slow
def test_experiment_getup_pushes_over_each_way_and_the_daemon_gets_the_robot_up(tmp_path):
    pytest.importorskip("mujoco")
    import csv
    from darwind.experiments import getup
    from darwind.experiments.harness import Options
    lines = getup.run(getup.Plan(1, strip_frames=3), Options("table2", str(tmp_path)))
    with open(tmp_path / "experiment-getup.csv") as f:
        rows = list(csv.DictReader(f))
    assert [(r["direction"], r["lying"], r["motion"]) for r in rows] == [
        ("forward", FRONT, "getup_front"), ("backward", BACK, "getup_back")]
    for row in rows:       # up within the budget, then a 5 s walk that went somewhere
        assert row["got_up"] == row["walked"] == "True", row["why"]
        assert float(row["up_after_s"]) <= getup.GETUP_BUDGET_S
        assert float(row["walked_s"]) == getup.WALK_S and float(row["walked_m"]) > 0.1
    assert (tmp_path / "experiment-getup.png").stat().st_size > 0
    import cv2
    strip = cv2.imread(str(tmp_path / "getup-strip.png"))
    assert strip.shape[:2] == (240, 3 * 320)
    assert [line.split(" (")[0] for line in lines[-3:-1]] == [
        "forward: 1/1 got up within 10 s", "backward: 1/1 got up within 10 s"]
    assert lines[-3].endswith("1/1 then walked 5 s")


@pytest.mark.physics
@pytest.mark.slow
@pytest.mark.parametrize("direction", ["forward", "backward"])
def test_ten_seeded_push_overs_get_up_and_walk_nine_times_at_least(direction):
    pytest.importorskip("mujoco")
    from darwind.experiments.getup import run_trials
    trials = run_trials(range(10), direction)
    assert sum(t.ok for t in trials) >= 9, [(t.seed, t.why) for t in trials if not t.ok]
