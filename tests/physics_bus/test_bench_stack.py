"""`darwind bench stack`: the daemon on a `sim-bus --physics` pty with the camera served to its
vision, walking; every figure comes out, and the stack keeps up with the wall clock. Both are
perf tests: the physics robot answers in real time, so on a busy host its replies come late,
the daemon sees stale devices and will not walk."""

from __future__ import annotations

import argparse

import pytest

import darwind.sim.physics  # noqa: F401  (chooses MUJOCO_GL before mujoco is imported)

pytest.importorskip("mujoco")

from darwind.bench import stack  # noqa: E402

pytestmark = [pytest.mark.physics, pytest.mark.e2e]


def _stack_figures() -> dict[str, dict]:
    parser = argparse.ArgumentParser()
    stack.add_arguments(parser)
    args = parser.parse_args(["--seconds", "3", "--lockstep-seconds", "1"])
    return {f["figure"]: f for f in stack.run(args)}


@pytest.mark.perf
def test_the_full_stack_walks_with_the_camera_feeding_vision() -> None:
    figures = _stack_figures()
    assert set(figures) == {
        "stack_physics_rtf", "stack_camera_fps_delivered", "stack_camera_latency_ms_p50",
        "stack_camera_latency_ms_p99", "stack_camera_fps_to_vision", "stack_loop_lateness_ms_p99",
        "stack_loop_lateness_ms_max", "stack_loop_overruns", "stack_cpu_pct_sim",
        "stack_cpu_pct_daemon", "stack_cpu_pct_vision", "lockstep_physics_rtf_camera_off",
        "lockstep_physics_rtf_camera_on"}
    assert figures["stack_physics_rtf"]["cycles"] > 300
    assert figures["stack_camera_fps_to_vision"]["frames"] > 0          # vision got the frames
    for name in ("sim", "daemon", "vision"):
        assert 0.0 < figures[f"stack_cpu_pct_{name}"]["value"] < 100.0
    assert figures["lockstep_physics_rtf_camera_on"]["camera_frames_per_simulated_s"] > 0


@pytest.mark.perf
def test_the_full_stack_keeps_up_with_the_wall_clock() -> None:
    figures = _stack_figures()
    assert figures["stack_physics_rtf"]["value"] == pytest.approx(1.0, abs=0.05)
    assert 25.0 <= figures["stack_camera_fps_delivered"]["value"] <= 32.0
    to_vision = figures["stack_camera_fps_to_vision"]
    assert to_vision["frames"] > 60 and to_vision["value"] > 10.0
    assert figures["lockstep_physics_rtf_camera_off"]["value"] > 1.0
