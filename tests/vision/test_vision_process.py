"""The vision process: observations reach a Latest without blocking; failures are reported and
healed."""

from __future__ import annotations

import os
import signal
import time
from typing import Callable

import cv2
import pytest

from darwind.mailbox import Latest
from darwind.vision.calibration import BallThresholds
from darwind.vision.observation import Observation, Status
from darwind.vision.process import VisionProcess
from darwind.vision.spec import SyntheticBall, SyntheticScene
from vision_helpers import render

TIMEOUT_S = 15.0  # a spawned child imports numpy and OpenCV before its first frame


def wait_for(latest: Latest[Observation], accept: Callable[[Observation], bool],
             timeout: float = TIMEOUT_S) -> Observation:
    """Poll the mailbox like the loop would (never blocking on it) until an observation fits."""
    deadline = time.monotonic() + timeout
    seen: list[Observation] = []
    while time.monotonic() < deadline:
        observation = latest.take()
        if observation is not None:
            seen.append(observation)
            if accept(observation):
                return observation
        time.sleep(0.005)
    raise AssertionError(f"no matching observation in {timeout} s; last ones: {seen[-3:]}")


def _synthetic_ball_for_a_second() -> tuple[Observation, Observation, float, int]:
    """A vision process on a synthetic ball, watched for a second after its first sighting: the
    first and the newest observation, the rate they arrived at (per wall-clock second), and
    the process id."""
    latest: Latest[Observation] = Latest()
    with VisionProcess("synthetic:x=100,y=80,r=15,seed=3", latest) as vision:
        first = wait_for(latest, lambda o: o.status is Status.BALL)
        count0, t0 = vision.received, time.monotonic()
        time.sleep(1.0)     # what a second brings
        rate = (vision.received - count0) / (time.monotonic() - t0)
        newest = latest.peek()
        pid = vision.pid
    return first, newest, rate, pid


def test_synthetic_ball_reaches_the_mailbox_paced_by_the_source() -> None:
    first, newest, rate, pid = _synthetic_ball_for_a_second()
    assert first.detection.centre_px == pytest.approx((100.0, 80.0), abs=1.5)
    assert first.detection.angle_x_deg > 0 and first.detection.angle_y_deg > 0
    # one clock for both processes (another clock would be off by years, not seconds)
    assert abs(time.monotonic() - first.timestamp) < 10.0
    assert newest.frame_index > first.frame_index and newest.timestamp > first.timestamp
    assert rate < 40.0  # paced at the synthetic source's 30 fps, not as fast as it can draw
    assert not _alive(pid)


@pytest.mark.perf
def test_synthetic_ball_reaches_the_mailbox_at_the_frame_rate() -> None:
    _, _, rate, _ = _synthetic_ball_for_a_second()
    assert 20.0 < rate < 40.0  # the synthetic source's 30 fps


def test_gaze_reaches_the_synthetic_source() -> None:
    latest: Latest[Observation] = Latest()
    with VisionProcess("synthetic:r=12", latest) as vision:
        wait_for(latest, lambda o: o.status is Status.BALL and abs(o.detection.angle_x_deg) < 0.5)
        vision.set_gaze(15.0, 0.0)
        seen = wait_for(latest,
                        lambda o: o.status is Status.BALL and o.detection.angle_x_deg < -10.0)
        assert seen.detection.angle_x_deg == pytest.approx(-15.0, abs=0.5)


def test_missing_source_is_reported_lost_then_reopened(tmp_path) -> None:
    pattern = str(tmp_path / "cam*.png")
    latest: Latest[Observation] = Latest()
    with VisionProcess(pattern, latest, retry_s=0.2):
        lost = wait_for(latest, lambda o: o.status is Status.LOST)
        assert "no file matches" in lost.reason and str(tmp_path) in lost.reason
        frame = render(SyntheticScene(balls=(SyntheticBall(200.0, 60.0, 14.0),)))
        assert cv2.imwrite(str(tmp_path / "cam0.png"), frame.image)
        found = wait_for(latest, lambda o: o.status is Status.BALL)
        assert found.detection.centre_px == pytest.approx((200.0, 60.0), abs=1.0)
        ended = wait_for(latest, lambda o: o.status is Status.LOST)  # one image: the stream ends
        assert ended.reason == "end of stream"
        wait_for(latest, lambda o: o.status is Status.BALL)  # and is opened again


def test_no_ball_frames_are_reported() -> None:
    latest: Latest[Observation] = Latest()
    with VisionProcess("synthetic:hue=120", latest):
        observation = wait_for(latest, lambda o: o.status is not Status.LOST)
        assert observation.status is Status.NO_BALL and observation.detection is None
        assert observation.ball is None


def test_thresholds_reach_the_child() -> None:
    latest: Latest[Observation] = Latest()
    with VisionProcess("synthetic:hue=120", latest, thresholds=BallThresholds(hue_deg=120.0)):
        observation = wait_for(latest, lambda o: o.status is not Status.LOST)
        assert observation.status is Status.BALL  # with the default (red) window: NO_BALL


def test_child_leaves_the_daemons_real_time_policy() -> None:
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
    except PermissionError:
        pytest.skip("needs SCHED_FIFO (root, or LimitRTPRIO), as the daemon has on the robot")
    latest: Latest[Observation] = Latest()
    vision = VisionProcess("synthetic", latest)
    try:
        vision.start()  # spawned from a SCHED_FIFO thread, as darwind run does
    finally:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    try:
        wait_for(latest, lambda o: o.status is Status.BALL)
        assert os.sched_getscheduler(vision.pid) == os.SCHED_OTHER
    finally:
        vision.stop()


def test_dead_child_is_reported_and_replaced() -> None:
    latest: Latest[Observation] = Latest()
    with VisionProcess("synthetic", latest, retry_s=0.2) as vision:
        wait_for(latest, lambda o: o.status is Status.BALL)
        first_pid = vision.pid
        os.kill(first_pid, signal.SIGKILL)  # our own child, by its id
        lost = wait_for(latest, lambda o: o.status is Status.LOST)
        assert "vision process exited" in lost.reason
        wait_for(latest, lambda o: o.status is Status.BALL)
        assert vision.restarts == 1 and vision.pid != first_pid


def test_none_has_no_process_and_bad_specs_fail_before_starting() -> None:
    with pytest.raises(ValueError, match="none"):
        VisionProcess("none", Latest())
    with pytest.raises(ValueError, match="unknown option"):
        VisionProcess("synthetic:colour=red", Latest())


def _alive(pid: int) -> bool:
    """Whether a process with this id still exists (and is not a zombie)."""
    try:
        with open(f"/proc/{pid}/stat") as stat:
            return stat.read().split(")")[-1].split()[0] != "Z"
    except FileNotFoundError:
        return False
