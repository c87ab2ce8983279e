"""`darwind bench vision`'s loop figures: the daemon on a sim-bus pty, vision off, then on."""

from __future__ import annotations

import argparse

import pytest

from darwind.bench import vision as bench_vision

pytestmark = pytest.mark.e2e


def _figures() -> dict[str, dict]:
    parser = argparse.ArgumentParser()
    bench_vision.add_arguments(parser)
    args = parser.parse_args(["--frames", "20", "--seconds", "0.1", "--loop-seconds", "2"])
    return {f["figure"]: f for f in bench_vision.run(args)}


@pytest.mark.slow
def test_loop_lateness_with_vision_off_and_on() -> None:
    figures = _figures()
    off = figures["loop_lateness_ms_p99_vision_off"]
    on = figures["loop_lateness_ms_p99_vision_on"]
    delta = figures["loop_lateness_ms_p99_vision_delta"]
    assert (off["camera"], off["mode"], on["camera"], on["mode"]) == \
        ("none", "walk", "synthetic", "ball_follow")
    assert off["cycles"] > 200 and on["cycles"] > 200
    assert off["exit_code"] == on["exit_code"] == 0
    assert 0.0 < off["value"] and 0.0 < on["value"] and off["unit"] == "ms"
    assert delta["value"] == pytest.approx(on["value"] - off["value"], abs=0.0015)


@pytest.mark.perf
def test_the_loop_stays_within_its_period_with_vision_off_and_on() -> None:
    figures = _figures()
    off = figures["loop_lateness_ms_p99_vision_off"]
    on = figures["loop_lateness_ms_p99_vision_on"]
    # both walked the whole window; with vision on, only because the camera saw the ball (a
    # vision process starved by a busy host loses the camera, and ball following stops)
    assert off["walking"] and on["walking"] and on["camera_lost_cycles"] == 0
    assert off["value"] < 8.0 and on["value"] < 8.0, (off, on)
