"""Head tracking: centring a ball in closed loop, limits, hold then scan, camera loss."""

from __future__ import annotations

import dataclasses

import pytest

from darwind.behaviour.head import HeadMode, HeadTracker
from darwind.config import load_config
from darwind.vision.observation import Detection, Observation, Status

DT = 0.008  # the loop's cycle
FRAME_EVERY = 4  # a camera frame every 4 cycles: 31 Hz


def seen(angle_x: float, angle_y: float) -> Observation:
    """A BALL observation at these angles off the optical axis."""
    detection = Detection((0.0, 0.0), 10.0, angle_x, angle_y, 300, 0.9)
    return Observation(0.0, Status.BALL, detection)


HEAD = load_config().loop_config.head   # the daemon's: home (0, 10), pan +-70, tilt -20 .. 40
NO_BALL = Observation(0.0, Status.NO_BALL)
LOST = Observation(0.0, Status.LOST, reason="camera unplugged")


def track(head: HeadTracker, ball_pan: float, ball_tilt: float, seconds: float,
          latency_frames: int = 1) -> list[tuple[float, float]]:
    """Closed loop: each frame shows the ball relative to where the head was a frame earlier."""
    poses = [(head.pan, head.tilt)] * (latency_frames + 1)
    out = []
    for cycle in range(int(seconds / DT)):
        observation = None
        if cycle % FRAME_EVERY == 0:
            pan, tilt = poses[-1 - latency_frames]
            observation = seen(ball_pan - pan, ball_tilt - tilt)
        out.append(head.step(observation, DT))
        if cycle % FRAME_EVERY == 0:
            poses.append(out[-1])
    return out


def test_centres_a_ball_without_overshoot() -> None:
    head = HeadTracker(HEAD)
    assert (head.pan, head.tilt) == (0.0, 10.0)  # home
    trace = track(head, 30.0, -5.0, 1.5)
    pan, tilt = trace[-1]
    assert pan == pytest.approx(30.0, abs=0.5) and tilt == pytest.approx(-5.0, abs=0.5)
    assert max(p for p, _ in trace) < 30.0 + 1.5  # a frame of latency costs at most a little
    assert min(t for _, t in trace) > -5.0 - 1.5
    assert head.mode is HeadMode.TRACKING


def test_rate_is_limited() -> None:
    cfg = dataclasses.replace(HEAD, max_rate_deg_s=100.0)
    head = HeadTracker(cfg, pan_deg=0.0, tilt_deg=0.0)
    previous = head.pan
    for _ in range(20):
        pan, _ = head.step(seen(60.0, 0.0), DT)
        assert pan - previous <= 100.0 * DT + 1e-9
        previous = pan
    assert previous > 0.0


def test_between_frames_the_head_closes_the_last_error_but_never_passes_it() -> None:
    head = HeadTracker(dataclasses.replace(HEAD, gain_per_s=60.0), pan_deg=0.0, tilt_deg=0.0)
    head.step(seen(2.0, -1.0), DT)
    for _ in range(50):  # 0.4 s without a frame: less than max_silence_s
        pan, tilt = head.step(None, DT)
        assert pan <= 2.0 and tilt >= -1.0
    assert (pan, tilt) == pytest.approx((2.0, -1.0))


def test_deadband_keeps_a_still_ball_still() -> None:
    head = HeadTracker(HEAD, pan_deg=5.0, tilt_deg=5.0)
    for _ in range(50):
        assert head.step(seen(0.2, -0.25), DT) == (5.0, 5.0)


def test_limits_clamp_the_command() -> None:
    head = HeadTracker(HEAD)
    pan, tilt = track(head, 120.0, 80.0, 3.0)[-1]
    assert (pan, tilt) == (70.0, 40.0)
    head = HeadTracker(HEAD)
    pan, tilt = track(head, -120.0, -80.0, 3.0)[-1]
    assert (pan, tilt) == (-70.0, -20.0)


def test_holds_for_n_frames_then_scans() -> None:
    cfg = dataclasses.replace(HEAD, hold_frames=15)
    head = HeadTracker(cfg)
    track(head, 20.0, 0.0, 1.5)
    held = (head.pan, head.tilt)
    for frame in range(15):
        for cycle in range(FRAME_EVERY):
            assert head.step(NO_BALL if cycle == 0 else None, DT) == pytest.approx(held, abs=0.3)
        assert head.mode is HeadMode.HOLDING
    head.step(NO_BALL, DT)
    assert head.mode is HeadMode.SCANNING
    pans, tilts = [], []
    for cycle in range(int(6.0 / DT)):
        pan, tilt = head.step(NO_BALL if cycle % FRAME_EVERY == 0 else None, DT)
        pans.append(pan)
        tilts.append(tilt)
    assert max(pans) == pytest.approx(cfg.scan_pan_deg)
    assert min(pans) == pytest.approx(-cfg.scan_pan_deg)
    assert {round(t, 6) for t in tilts} >= set(cfg.scan_tilts_deg)  # both tilt levels visited
    steps = [abs(b - a) for a, b in zip(pans, pans[1:])]
    assert max(steps) <= cfg.scan_rate_deg_s * DT + 1e-9
    # found again: tracking resumes from wherever the scan was
    head.step(seen(0.0, 0.0), DT)
    assert head.mode is HeadMode.TRACKING


def test_camera_lost_goes_home_and_silence_counts_as_lost() -> None:
    head = HeadTracker(HEAD)
    track(head, 40.0, 20.0, 1.0)
    head.step(LOST, DT)
    assert head.mode is HeadMode.HOME
    for _ in range(int(2.0 / DT)):
        pose = head.step(None, DT)
    assert pose == (0.0, 10.0)

    head = HeadTracker(HEAD)
    track(head, 40.0, 20.0, 1.0)
    for _ in range(int(0.45 / DT)):
        head.step(None, DT)
    assert head.mode is HeadMode.TRACKING  # a short gap is not a lost camera
    for _ in range(int(0.1 / DT)):
        head.step(None, DT)
    assert head.mode is HeadMode.HOME


def test_frames_after_a_lost_camera_start_the_count_again() -> None:
    head = HeadTracker(dataclasses.replace(HEAD, hold_frames=3))
    head.step(LOST, DT)
    for _ in range(3):
        head.step(NO_BALL, DT)
        assert head.mode is HeadMode.HOLDING
    head.step(NO_BALL, DT)
    assert head.mode is HeadMode.SCANNING


def test_bad_config_names_the_key() -> None:
    with pytest.raises(ValueError, match="head.pan_limits_deg"):
        dataclasses.replace(HEAD, pan_limits_deg=(10.0, -10.0))
    with pytest.raises(ValueError, match="head.gain_per_s"):
        dataclasses.replace(HEAD, gain_per_s=0.0)
    with pytest.raises(ValueError, match="head.scan_tilts_deg"):
        dataclasses.replace(HEAD, scan_tilts_deg=())
