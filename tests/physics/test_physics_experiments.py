"""`darwind experiment NAME`: each experiment on a reduced grid writes the CSV and PNG it should;
`darwind bench physics` reports its figures.

The grids here are a few short walks each (the --quick and full plans are the same code with
more points): what is checked is the files' shape, not the gait, which belongs to the model and
the regulation and is reported in docs/experiments.md. The walks are behind the slow marker
(`pytest -m slow`, a CI command of its own); the default run renders one strip through the
robot in the loop and checks the plans and the registry.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import os

import pytest

import darwind.sim.physics  # noqa: F401  (chooses MUJOCO_GL before mujoco is imported)

pytest.importorskip("mujoco")

from darwind.bench import physics as bench_physics  # noqa: E402
from darwind.cli import main  # noqa: E402
from darwind.experiments import (EXPERIMENTS, ball, compass, push,  # noqa: E402
                                     regulation_range, render, slope, swing_measure, touchdown,
                                     turn)
from darwind.experiments.harness import Options  # noqa: E402
from darwind.sim.camera import CAMERA_RATE  # noqa: E402

pytestmark = pytest.mark.physics

WALK = ["a_compass", "a_turn", "regulation", "seconds", "forward_m", "sideways_m", "speed_m_s",
        "step_period_s", "step_length_m", "yaw_rate_deg_s", "fell_at_s", "safe_at_s"]


def _csv(path: str) -> tuple[list[str], list[dict[str, str]]]:
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        return list(reader.fieldnames or []), list(reader)


def _check(tmp_path, name: str, columns: list[str]) -> list[dict[str, str]]:
    """The experiment's PNG exists and its CSV has exactly `columns`; its rows."""
    assert os.path.getsize(tmp_path / f"experiment-{name}.png") > 1000
    header, rows = _csv(str(tmp_path / f"experiment-{name}.csv"))
    assert header == columns
    return rows


def test_every_experiment_is_registered():
    assert list(EXPERIMENTS) == ["compass", "turn", "slope", "regulation-range", "ball", "push",
                                 "render", "robot", "sensitivity", "getup", "compare-zmp",
                                 "touchdown"]


@pytest.mark.slow
def test_touchdown_writes_each_condition_and_the_clearance_budget(tmp_path):
    lines = touchdown.run(touchdown.Plan(("table1",), 6.0, 4.5, 10.0),
                          Options("table1", str(tmp_path)))
    rows = _check(tmp_path, "touchdown",
                  [f.name for f in dataclasses.fields(touchdown.Landing)])
    assert [(r["servos"], r["regulation"]) for r in rows] == [
        (servos, reg) for servos in ("P 32", "10x stiffer") for reg in ("off", "on", "on at 4.5 s")]
    header, budget = _csv(str(tmp_path / "experiment-touchdown-budget.csv"))
    assert header == ["preset", "servos", "window", "group", "mm"]
    assert len(budget) == 2 * 2 * (len(swing_measure.GROUPS) + 3)   # 2 bodies x 2 windows
    assert lines[-1].startswith("wrote ")


@pytest.mark.slow
def test_compass_walks_each_amplitude_with_regulation_off_and_on(tmp_path):
    lines = compass.run(compass.Plan((0.0, 8.0), 2.0), Options("table2", str(tmp_path)))
    rows = _check(tmp_path, "compass", WALK)
    assert [(r["a_compass"], r["regulation"]) for r in rows] == [
        ("0.0", "False"), ("8.0", "False"), ("0.0", "True"), ("8.0", "True")]
    assert len(lines) == 5


@pytest.mark.slow
def test_turn_walks_each_turn_amplitude(tmp_path):
    turn.run(turn.Plan((0.0, 4.0), 2.0), Options("table2", str(tmp_path)))
    rows = _check(tmp_path, "turn", WALK)
    assert [r["a_turn"] for r in rows] == ["0.0", "4.0"]
    assert all(r["a_compass"] == "8.0" and r["regulation"] == "False" for r in rows)


@pytest.mark.slow
def test_slope_walks_each_angle_with_regulation_off_and_on(tmp_path):
    lines = slope.run(slope.Plan((-2.0, 2.0), 2.0), Options("table2", str(tmp_path)))
    rows = _check(tmp_path, "slope", ["slope_deg"] + WALK)
    assert [(r["slope_deg"], r["regulation"]) for r in rows] == [
        ("-2.0", "False"), ("2.0", "False"), ("-2.0", "True"), ("2.0", "True")]
    assert lines[-2].startswith("regulation turns a fall into a walk at:")


def test_slope_full_plan_spans_four_down_to_five_up():
    assert slope.FULL.angles_deg[0] == -4.0 and slope.FULL.angles_deg[-1] == 5.0
    assert slope.FULL.seconds == 20.0 and 0.0 in slope.QUICK.angles_deg


@pytest.mark.slow
def test_regulation_range_scans_then_bisects(tmp_path):
    plan = regulation_range.Plan(top=4.0, step=4.0, bisections=1, seconds=2.0)
    lines = regulation_range.run(plan, Options("table2", str(tmp_path)))
    rows = _check(tmp_path, "regulation-range", WALK)
    for reg in ("False", "True"):
        tried = [float(r["a_compass"]) for r in rows if r["regulation"] == reg]
        assert tried[:2] == [0.0, 4.0] and len(tried) in (2, 3)   # a bisection only if 4 fell
    assert lines[0].startswith("phase regulation off:")


@pytest.mark.slow
def test_push_tries_impulses_until_the_first_fall(tmp_path):
    plan = push.Plan((0.0, 0.5), push_at_s=0.5, seconds=1.0)   # the search, not the pushes
    push.run(plan, Options("table2", str(tmp_path)))
    rows = _check(tmp_path, "push", ["direction", "impulse_ns", "force_n"] + WALK)
    for reg in ("False", "True"):
        for direction in push.DIRECTIONS:
            tried = [r for r in rows if r["regulation"] == reg and r["direction"] == direction]
            assert tried[0]["impulse_ns"] == "0.0"
            assert len(tried) == (1 if tried[0]["fell_at_s"] else 2)


def test_push_hook_pushes_the_trunk_across_its_heading():
    from darwind.experiments.rig import Rig
    rig = Rig("table2")
    try:
        hook = push.Push(at_s=0.0, impulse_ns=1.0, bearing_deg=90.0)   # 10 N for 0.1 s, left
        assert hook(rig, 0.0) is False and hook.done
        rig.run(rig.loop.dt)
        torso = rig.truth.model.body("torso").id
        fx, fy, fz = rig.truth.data.xfrc_applied[torso, :3]
        assert fy == pytest.approx(10.0, abs=0.2) and abs(fx) < 0.2 and fz == 0.0
    finally:
        rig.close()


@pytest.mark.slow
def test_ball_following_records_a_run_per_position(tmp_path):
    lines = ball.run(ball.Plan(("ahead",), 3.0), Options("table2", str(tmp_path), False))
    rows = _check(tmp_path, "ball", ["position", "ball_x", "ball_y", "reached", "reached_at_s",
                                     "closest_m", "arrived_at_s", "rest_m", "sigterm_at_s",
                                     "frames", "frames_with_ball"] + WALK)
    assert [r["position"] for r in rows] == ["ahead"]
    frames, seen = int(rows[0]["frames"]), int(rows[0]["frames_with_ball"])
    assert abs(frames - 3.0 * CAMERA_RATE) <= 1            # 30 Hz of simulated time
    assert seen > frames / 2                            # the ball 0.6 m ahead is in view
    assert "ball       ahead" in lines[0]


@pytest.mark.slow
def test_ball_following_reaches_the_ball_stops_there_and_sigterm_crouches_it_upright(tmp_path):
    """From 0.6 m ahead and 25 deg to the left: the daemon turns to the ball, walks to within
    0.2 m, decides it has arrived and stops the walk there; a SIGTERM then settles and crouches
    the robot without a fall (it used to walk in place 0.22 m short of the ball for good)."""
    lines = ball.run(ball.Plan(("ahead-left",), 90.0), Options("table2", str(tmp_path)))
    print("\n".join(lines))
    _, (row,) = _csv(str(tmp_path / "experiment-ball.csv"))
    assert row["reached"] == "True" and float(row["closest_m"]) < ball.REACH_M
    assert row["arrived_at_s"] and float(row["rest_m"]) < ball.REACH_M
    assert row["sigterm_at_s"] and not row["fell_at_s"] and not row["safe_at_s"]
    assert float(row["seconds"]) > float(row["sigterm_at_s"]) + 1.0   # the crouch ran its course


def test_render_writes_one_strip(tmp_path):
    import cv2
    render.run(render.Plan(1.0, 2, width=160, height=120, views=(0.5,)),
               Options("table2", str(tmp_path)))
    strip = cv2.imread(str(tmp_path / render.FILENAME))
    assert strip.shape == (120, 2 * 160, 3)
    views = cv2.imread(str(tmp_path / render.VIEW_FILENAME))      # three views, the head camera
    width, height = render.VIEW_SIZE
    assert views.shape == (height, 2 * width, 3)


@pytest.mark.slow
def test_experiment_command_writes_into_the_output_directory(tmp_path, capsys):
    assert main(["experiment", "render", "--quick", "--preset", "table2", "--regulation", "off",
                 "-o", str(tmp_path)]) == 0
    assert (tmp_path / render.FILENAME).exists()
    assert "render --quick:" in capsys.readouterr().out


def test_experiment_all_runs_each_as_published(tmp_path, monkeypatch):
    import darwind.experiments as experiments
    seen = []
    monkeypatch.setattr(experiments, "_run_plans", lambda plans, quick: seen.extend(
        (e.name, o.preset, o.regulation, o.output, quick) for e, o in plans))
    assert main(["experiment", "all", "--quick", "-o", str(tmp_path)]) == 0
    out = str(tmp_path)
    assert seen == [("compass", "table1", None, out, True), ("turn", "table1", True, out, True),
                    ("slope", "table1", None, out, True),
                    ("regulation-range", "table1", None, out, True),
                    ("ball", "table2", None, out, True), ("push", "table1", None, out, True),
                    ("render", "table2", None, out, True), ("robot", "table2", None, out, True),
                    ("sensitivity", "table1", None, out, True),
                    ("getup", "table2", None, out, True),
                    ("compare-zmp", "table3", False, out, True),
                    ("touchdown", "table1", None, out, True)]
    assert main(["experiment", "all", "--preset", "table2"]) == 2     # all takes its own


def _bench_physics() -> dict[str, dict]:
    args = argparse.Namespace(seconds=0.5, preset="table2", regulation=None)
    return {f["figure"]: f for f in bench_physics.run(args)}


@pytest.mark.slow
def test_bench_physics_reports_real_time_factors():
    figures = _bench_physics()
    assert set(figures) == {"physics_rtf_daemon_in_loop",
                            "physics_rtf_daemon_in_loop_head_camera_30hz",
                            "physics_head_render_ms_median", "physics_rtf_robot_alone"}
    assert all(f["value"] > 0.0 for f in figures.values()), figures
    # 30 Hz of simulated time while standing up (3 s) and walking (0.5 s)
    assert figures["physics_head_render_ms_median"]["frames"] >= 100


@pytest.mark.perf
def test_the_physics_keeps_up_with_the_daemon_in_the_loop():
    figures = _bench_physics()
    assert figures["physics_rtf_daemon_in_loop"]["value"] > 0.5
    assert figures["physics_rtf_robot_alone"]["value"] > figures["physics_rtf_daemon_in_loop"][
        "value"]


@pytest.mark.slow
def test_regulation_turns_a_fall_into_a_walk_on_a_slope(tmp_path):
    """The paper's Fig. 19 in kind: a slope exists on which the robot falls with
    phase regulation off and walks (20 s, no fall, forward) with it on. Table 2, the slopes of
    the --quick grid but the flat."""
    plan = slope.Plan((-4.0, -3.0, -2.0, -1.0, 1.0, 2.0, 3.0), 20.0)
    lines = slope.run(plan, Options("table2", str(tmp_path)))
    print("\n".join(lines))
    _, rows = _csv(str(tmp_path / "experiment-slope.csv"))
    walks_on = {r["slope_deg"] for r in rows if r["regulation"] == "True"
                and not r["fell_at_s"] and float(r["forward_m"]) > 0.1}
    falls_off = {r["slope_deg"] for r in rows if r["regulation"] == "False" and r["fell_at_s"]}
    assert walks_on & falls_off, "no slope on which regulation turns a fall into a walk"
