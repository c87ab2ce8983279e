"""Ball following end to end without hardware: `darwind run --sim --camera ...` as a user runs it.

The daemon runs in its own process on the simulated robot, with the vision process it starts;
the test talks to it over its command socket (darwind.control.ctl.Client) and reads what it did from
its telemetry record (numpy.load after a clean SIGTERM exit): the head goals (pan, tilt), the walk
command (A_compass, A_turn), walking, and the fault bits. The robot is the kinematic one
(``--kinematic``): these tests are about what vision makes the daemon command; whether a MuJoCo body
keeps its balance under that walk is for the physics tests (a fall would end ball following for
reasons that are not vision's).

Two stories. A synthetic ball drifts from the right of the view to the left: the head must
follow it (pan from negative to positive, + = left), the walk must turn the way the head looks
(sign of A_turn = sign of pan) and go forwards (A_compass > 0). And a camera that disappears
(the frames it reads vanish) and comes back: camera_lost goes up, ball following stops walking,
the daemon keeps obeying other commands, and when the frames are back the fault clears and
following resumes.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

from daemon_helpers import DT, between, running
from darwind.control.ctl import Client
from darwind.telemetry.record import FAULT_BITS, MODES
from darwind.testing import Daemon, wait_for
from darwind.vision.spec import SyntheticBall, SyntheticScene
from darwind.vision.synthetic import SyntheticSource

pytestmark = pytest.mark.e2e

CAMERA_LOST = FAULT_BITS["camera_lost"]
BALL_FOLLOW = MODES.index("ball_follow")
WALK = MODES.index("walk")
# The ball: radius 15 px, starting right of centre (x = 260 of 320) and moving left at 15 px/s
# (≈ 2.7°/s); it reaches the left edge 16 s after vision's first frame, after the test is done.
MOVING_BALL = "synthetic:x=260,vx=-15,r=15,seed=5"
FOLLOW_S = 9.0
EVENT_S = 30.0   # how long to wait for what should happen within a few seconds


def cycles_on(client: Client, daemon: Daemon, seconds: float) -> dict[str, Any]:
    """`status`, once the record holds `seconds` more of the loop's cycles than at the call."""
    until = client.call("status")["cycles"] + round(seconds / DT)
    daemon.records_through(until, timeout=seconds + EVENT_S)
    return client.call("status")


def _looking_left_of_centre(records: np.ndarray, begin: int) -> bool:
    """Whether, FOLLOW_S or more after cycle `begin`, the head has looked more than 6 deg left
    for the last second (the ball, drifting left, has crossed the centre) and the walk turns
    left with it."""
    window = records[records["cycle"] > begin]
    if not len(window) or window["t"][-1] - window["t"][0] < FOLLOW_S:
        return False
    last = window[window["t"] > window["t"][-1] - 1.0]
    return bool((last["head"][:, 0] > 6.0).all() and (last["turn"] > 0.5).all())


def test_head_follows_a_moving_ball_and_the_walk_turns_towards_it(tmp_path: Path) -> None:
    with running(tmp_path, "--camera", MOVING_BALL) as daemon:
        client = daemon.client()
        start = client.call("mode.set", {"mode": "ball_follow"})
        assert start == {"mode": "ball_follow"}
        begin = client.call("status")["cycles"]
        # the ball moves with the synthetic camera's frames (30 a second, fewer on a busy
        # machine): it has crossed the centre some 7 s of frames in; wait for the head to show it
        daemon.wait_records(lambda r: _looking_left_of_centre(r, begin), 60.0 + 3 * FOLLOW_S,
                            "the head to follow the ball left of the centre")
        end = client.call("status")
        assert end["mode"] == "ball_follow" and end["walking"], daemon.tail()
    records = daemon.final_records()
    window = records[(records["cycle"] > begin) & (records["cycle"] <= end["cycles"])]
    # a record of (nearly) every cycle: only deadlines the ticker dropped have none
    assert len(window) > 0.9 * (end["cycles"] - begin) and (window["mode"] == BALL_FOLLOW).all()
    t = window["t"] - window["t"][0]
    pan, turn, compass = window["head"][:, 0], window["turn"], window["compass"]
    settled = t > 1.5  # the head has found the ball, the walk has ramped up

    # the head follows: the ball starts right of centre (pan < 0) and drifts left (pan grows)
    assert pan[t < 2.0].min() < -4.0
    slope = np.polyfit(t[settled], pan[settled], 1)[0]
    assert 0.5 < slope < 4.5  # deg/s: the ball's ≈ 2.7°/s across the view at 30 frames a second
    # the walk turns where the head looks (+ = left) and goes forwards
    looking = settled & (np.abs(pan) > 3.0)
    assert np.mean(np.sign(turn[looking]) == np.sign(pan[looking])) > 0.98
    assert turn[t < 2.0].min() < -0.3
    assert (compass[settled] > 0.0).all() and (window["walking"][settled] == 1).all()
    assert not (window["faults"] & CAMERA_LOST).any()
    print(f"\npan {pan[settled].min():+.1f}° .. {pan[settled].max():+.1f}° (slope {slope:.2f}°/s), "
          f"turn {turn[settled].min():+.2f} .. {turn[settled].max():+.2f}, "
          f"compass {compass[settled].min():.2f} .. {compass[settled].max():.2f}, "
          f"{t[-1]:.1f} s")


def write_frames(directory: Path, count: int) -> None:
    """count PNG frames of a centred ball (one file, hard-linked count times: fast to make)."""
    directory.mkdir()
    scene = SyntheticScene(balls=(SyntheticBall(159.5, 119.5, 15.0),), seed=9)
    frame = SyntheticSource(scene).read()
    assert frame is not None
    first = directory / "f0000.png"
    assert cv2.imwrite(str(first), frame.image)
    for k in range(1, count):
        os.link(first, directory / f"f{k:04d}.png")


def _camera_loss(directory: Path) -> tuple[np.ndarray, dict[str, dict[str, Any]],
                                            dict[str, float]]:
    """Follow the ball, take the camera's frames away, walk without them, bring them back: the
    record, the statuses at each step, and how long each step took (s)."""
    frames, gone = directory / "frames", directory / "frames.gone"
    write_frames(frames, 1800)  # 60 s at 30 fps: the stream does not end during the test
    seen: dict[str, dict[str, Any]] = {}
    took: dict[str, float] = {}
    with running(directory, "--camera", str(frames / "f*.png")) as daemon:
        client = daemon.client()
        client.call("mode.set", {"mode": "ball_follow"})
        # half a second of following: walking towards the ball, no fault
        daemon.wait_records(lambda r: len(r) > 60 and (r["walking"][-60:] == 1).all()
                            and (r["compass"][-60:] > 0.0).all()
                            and (r["mode"][-60:] == BALL_FOLLOW).all(), EVENT_S,
                            "ball following to walk")
        seen["following"] = following = client.call("status")
        assert following["walking"] and not following["faults"]

        frames.rename(gone)  # the camera disappears
        gone_at = time.monotonic()
        seen["lost"] = wait_for(lambda: (s := client.call("status"))["faults"].get("camera_lost")
                                and s, EVENT_S, "camera_lost")
        took["lost"] = time.monotonic() - gone_at
        seen["stopped"] = stopped = wait_for(lambda: (s := client.call("status"))["stopped"] and s,
                                             EVENT_S, "the walk to ramp down and stop")
        took["stopped"] = time.monotonic() - gone_at
        assert stopped["mode"] == "ball_follow" and "camera_lost" in stopped["faults"]

        # the daemon keeps doing what it is told: walking in mode walk works without a camera
        client.call("mode.set", {"mode": "walk"})
        assert client.call("walk.start")["walking"] is True
        seen["walking"] = walking = cycles_on(client, daemon, 1.0)
        assert walking["walking"] and walking["mode"] == "walk"
        assert "camera_lost" in walking["faults"]
        client.call("mode.set", {"mode": "ball_follow"})
        wait_for(lambda: client.call("status")["walking"] is False, EVENT_S,
                 "ball following to stop the walk")

        gone.rename(frames)  # the camera is back: the vision process reopens it
        back_at = time.monotonic()
        seen["back"] = back = wait_for(lambda: (s := client.call("status"))["walking"] and s,
                                       EVENT_S, "following to resume")
        assert "camera_lost" not in back["faults"] and back["mode"] == "ball_follow"
        took["back"] = time.monotonic() - back_at
        seen["end"] = cycles_on(client, daemon, 0.5)
    print(f"\ncamera_lost {took['lost']:.2f} s after the frames vanished, walk stopped "
          f"{took['stopped']:.2f} s after, following again {took['back']:.2f} s after they came "
          "back")
    return daemon.final_records(), seen, took


def test_camera_loss_stops_following_keeps_the_daemon_and_frames_bring_it_back(
        tmp_path: Path) -> None:
    records, seen, _ = _camera_loss(tmp_path)

    def at(status: dict[str, Any]) -> np.ndarray:
        return records[records["cycle"] == status["cycles"]]

    following, lost, stopped, walking = (seen[k] for k in ("following", "lost", "stopped",
                                                           "walking"))
    before = between(records, following["cycles"] - 59, following["cycles"])
    assert not (before["faults"] & CAMERA_LOST).any() and (before["walking"] == 1).all()
    assert (before["compass"] > 0.0).all() and (before["mode"] == BALL_FOLLOW).all()
    out = between(records, lost["cycles"], stopped["cycles"])
    assert (out["faults"] & CAMERA_LOST).all() and (out["mode"] == BALL_FOLLOW).all()
    # the walk stopped by the CPG's own stop: the follower leaves A_compass where it was
    assert at(stopped)["walking"][0] == 0
    assert at(stopped)["turn"][0] == 0.0
    assert (at(walking)["faults"] & CAMERA_LOST)[0] and at(walking)["walking"][0] == 1
    assert (at(walking)["mode"] == WALK).all()
    resumed = between(records, seen["back"]["cycles"], seen["end"]["cycles"])
    assert not (resumed["faults"] & CAMERA_LOST).any() and (resumed["walking"] == 1).all()


@pytest.mark.perf
def test_the_loop_keeps_its_time_through_a_camera_loss(tmp_path: Path) -> None:
    records, seen, _ = _camera_loss(tmp_path)
    lateness_ms = records["lateness_us"][records["cycle"] > seen["following"]["cycles"]] / 1000.0
    assert np.percentile(lateness_ms, 99) < 2.0
