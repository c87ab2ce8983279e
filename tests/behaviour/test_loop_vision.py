"""The loop's side of vision, cycle by cycle on the simulated robot: the gaze it hands to the
camera, the camera_lost fault, and ball following stopping and resuming with the camera.

The loop runs in this thread on the in-process simulated bus (``dxlsim://``), one
``Loop.cycle()`` at a time and without its ticker, so that "a second" is 125 cycles whatever the
machine's speed; observations are put into its vision mailbox as the vision reader would.
"""

from __future__ import annotations

import dataclasses
from typing import Iterator

import pytest

import darwind.sim  # noqa: F401  (registers dxlsim://, the simulated robot the loop runs on)
from darwind.bus import Bus, open_port
from darwind.config import load_config
from darwind.loop import VISION_START_S, Loop
from darwind.mailbox import Latest
from darwind.robot.body import BodyIO
from darwind.startup import bring_up
from darwind.robot.calibration import load_calibration
from darwind.robot.joints import JOINTS
from darwind.sim import ManualClock
from darwind.telemetry.record import FAULT_BITS
from darwind.vision.observation import Detection, Observation, Status

CAMERA_LOST = FAULT_BITS["camera_lost"]
FRAME_CYCLES = 4  # a 30 fps camera against the 125 Hz loop: about one frame every 4 cycles


class GazeSink:
    """Stands in for VisionProcess.set_gaze: keeps every call."""

    def __init__(self) -> None:
        self.calls: list[tuple[float, float]] = []

    def __call__(self, pan: float, tilt: float) -> None:
        self.calls.append((pan, tilt))


@pytest.fixture
def clock() -> ManualClock:
    """The loop's clock (what its shutdown deadline is counted on): moved on by the tests that
    need it, one cycle per cycle, so that a second is 125 cycles there too."""
    return ManualClock()


@pytest.fixture
def loop(clock: ManualClock) -> Iterator[Loop]:
    """A loop on the simulated robot, standing in mode idle."""
    config = load_config(None)
    port = open_port("dxlsim://")
    bus = Bus(port, latency=config.bus_latency_s)
    body = BodyIO(load_calibration(), JOINTS, feet=True)
    devices, measured = bring_up(bus, body, boot_wait_s=config.boot_wait_s, p_gain=config.p_gain)
    lp = Loop(bus, body, dataclasses.replace(config.loop_config, startup_move_s=2.0),
              vision=Latest(), clock=clock)
    lp.devices = devices
    lp.begin(measured)
    for _ in range(400):
        lp.cycle()
        if lp.ready:
            break
    assert lp.ready and lp.mode == "idle"
    yield lp
    port.close()


def ball(angle_x: float = 10.0, angle_y: float = 0.0) -> Observation:
    """A frame with the ball angle_x degrees left of the optical axis."""
    return Observation(0.0, Status.BALL,
                       Detection((100.0, 120.0), 12.0, angle_x, angle_y, 450, 0.95))


def run(loop: Loop, cycles: int, every: Observation | None = None) -> None:
    """Run cycles, putting `every` into the vision mailbox once per camera frame (None: none)."""
    for k in range(cycles):
        if every is not None and k % FRAME_CYCLES == 0:
            loop.vision.put(every)
        loop.cycle()


def test_gaze_follows_the_head_goals_and_is_sent_only_on_change(loop: Loop) -> None:
    gaze = GazeSink()
    loop.attach_camera(gaze)
    loop.set_mode("head_manual")
    loop.set_head(20.0, -5.0)
    run(loop, 3)
    assert gaze.calls[-1] == (20.0, -5.0)
    sent = len(gaze.calls)
    run(loop, 50)
    assert len(gaze.calls) == sent  # a still head is not sent again
    loop.set_head(-30.0, None)
    run(loop, 3)
    assert gaze.calls[-1] == (-30.0, -5.0) and len(gaze.calls) == sent + 1


def test_ball_following_turns_the_head_and_walk_towards_the_ball(loop: Loop) -> None:
    gaze = GazeSink()
    loop.attach_camera(gaze)
    loop.set_mode("ball_follow")
    run(loop, 250, every=ball(angle_x=10.0))  # the ball stays 10° left: the head keeps turning
    pan, tilt = gaze.calls[-1]
    assert pan > 20.0 and loop.head_target[0] > 20.0
    assert loop.cpg.walking and loop.cpg.get("A_turn") > 0.0 and loop.cpg.get("A_compass") > 0.0
    assert not loop.faults & CAMERA_LOST


def test_camera_lost_stops_following_raises_the_fault_and_frames_bring_it_back(loop: Loop) -> None:
    loop.attach_camera(GazeSink())
    loop.set_mode("ball_follow")
    run(loop, 200, every=ball())
    assert loop.cpg.walking and not loop.faults & CAMERA_LOST
    gone = "camera '/dev/video0' stopped delivering frames"
    loop.vision.put(Observation(0.0, Status.LOST, reason=gone))
    loop.cycle()
    assert loop.faults & CAMERA_LOST and loop.fault_text["camera_lost"] == gone
    lost = Observation(0.0, Status.LOST, reason="cannot open camera '/dev/video0' (V4L2)")
    for _ in range(3):  # the vision process retries once a second, reporting LOST each time
        run(loop, 124)
        loop.vision.put(lost)
        loop.cycle()
        assert loop.faults & CAMERA_LOST
    run(loop, 124)  # silent between two reports, longer than the silence limit: the reason stays
    assert not loop.cpg.walking and loop.cpg.amplitudes["A_compass"] == 0.0   # ramped down
    assert loop.mode == "ball_follow" and loop.status().faults["camera_lost"] == lost.reason
    run(loop, 1, every=ball())  # frames again
    assert not loop.faults & CAMERA_LOST and "camera_lost" not in loop.fault_text
    run(loop, 100, every=ball())
    assert loop.cpg.walking


def test_a_silent_vision_is_a_lost_camera_after_the_heads_silence_limit(loop: Loop) -> None:
    loop.attach_camera(GazeSink())
    run(loop, int(VISION_START_S / 4 / loop.dt))  # before the first message: a start-up grace
    assert not loop.faults & CAMERA_LOST
    run(loop, 41, every=ball())  # the last of these cycles brings a frame
    limit_cycles = round(loop.config.head.max_silence_s / loop.dt)
    run(loop, limit_cycles - 2)
    assert not loop.faults & CAMERA_LOST
    run(loop, 4)
    assert loop.faults & CAMERA_LOST and "no message from vision" in loop.fault_text["camera_lost"]
    run(loop, 1, every=ball())
    assert not loop.faults & CAMERA_LOST


def test_without_a_camera_there_is_no_camera_fault_and_ball_following_waits(loop: Loop) -> None:
    loop.set_mode("ball_follow")
    run(loop, 200)
    assert not loop.faults & CAMERA_LOST and not loop.cpg.walking
    assert loop.mode == "ball_follow"


def test_a_stop_request_ends_ball_following_although_the_ball_is_in_view(
        loop: Loop, clock: ManualClock) -> None:
    loop.attach_camera(GazeSink())
    loop.set_mode("ball_follow")
    run(loop, 200, every=ball())
    assert loop.cpg.walking
    loop.stop_requested.set()  # SIGTERM
    for k in range(2000):  # what Loop.run does after each cycle once a stop is requested
        if k % FRAME_CYCLES == 0:
            loop.vision.put(ball())
        clock.advance(loop.dt)
        loop.cycle()
        if loop.shutdown_step():
            break
    assert loop.mode == "safe" and not loop.cpg.walking and loop.cpg.stopped
