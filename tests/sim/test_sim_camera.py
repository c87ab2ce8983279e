"""The physics robot's head camera served on a Unix socket (darwind.sim.camera), read by the
vision source `sim:PATH` (darwind.vision.sources.SimCameraSource).

Frames are due every 1/30 s of the body's simulated time: in lockstep that is the time the
host's cycle requests bring the body to, with a wall-clock body the wall clock. What reaches the
reader is what the real camera would give the vision code after the source's flip: the ball on
the robot's left is on the left of the frame. A robot that closes (a simulator that stops)
loses the camera as a camera that vanishes is lost.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Callable

import pytest

import darwind.sim.physics  # noqa: F401  (chooses MUJOCO_GL before mujoco is imported)

pytest.importorskip("mujoco")

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from darwind.robot.calibration import load_calibration  # noqa: E402
from darwind.sim import SimulatedRobot, build_robot, config_from_options  # noqa: E402
from darwind.testing import wait_for  # noqa: E402
from darwind.vision.calibration import BallThresholds  # noqa: E402
from darwind.vision.detect import detect_ball  # noqa: E402
from darwind.vision.sources import CameraLost, Frame, SimCameraSource  # noqa: E402
from protocol.packet import BROADCAST_ID, Instruction, encode_packet  # noqa: E402
from protocol.tables.mx28 import MX28  # noqa: E402

pytestmark = pytest.mark.physics

BUS_T0 = 5000.0      # the bus clock of these robots: any monotonic clock will do
CYCLE_S = 0.008
EVENT_S = 30.0       # how long a broken run may take to fail (a first render on a busy machine
                     # takes seconds: building the renderer, compiling its shaders)


def robot(tmp_path: Path, **options: str) -> SimulatedRobot:
    """A physics robot serving its camera at tmp_path/camera.sock."""
    query = {"power": ["on"], "camera_socket": [str(tmp_path / "camera.sock")],
             **{k: [v] for k, v in options.items()}}
    return build_robot(config_from_options(query), start=BUS_T0)


def collect(source: SimCameraSource, frames: list[Frame], stop: threading.Event) -> None:
    """Read frames until the simulator goes or `stop` is set."""
    while not stop.is_set():
        try:
            frames.append(source.read())
        except CameraLost:
            return


def run_cycles(sim: SimulatedRobot, seconds_wall: float, bus_per_wall: float,
               move: Callable[[SimulatedRobot, float], None]) -> float:
    """Drive the robot at the host's cycle for seconds_wall of real time, its bus clock running
    bus_per_wall times the wall clock; returns the last bus time."""
    t = BUS_T0
    end = time.monotonic() + seconds_wall
    while time.monotonic() < end:
        t += CYCLE_S * bus_per_wall
        move(sim, t)
        time.sleep(CYCLE_S)
    return t


def cycle(sim: SimulatedRobot, t: float) -> None:
    """One cycle request (SYNC_WRITE or BULK_READ) at bus time t."""
    sim.advance(t, cycle=True)


def _until_quiet(frames: list[Frame], quiet_s: float = 0.5) -> None:
    """Return once no frame has arrived for quiet_s (at most EVENT_S): a reader behind its
    camera misses frames rather than queueing them, so how many are still to come is unknown."""
    deadline = time.monotonic() + EVENT_S
    count = -1
    while count != len(frames) and time.monotonic() < deadline:
        count = len(frames)
        time.sleep(quiet_s)


def _lockstep(tmp_path: Path, bus_per_wall: float) -> tuple[np.ndarray, float, int]:
    """A lockstep robot cycled for 2 s of wall time, its bus clock at bus_per_wall times the
    wall clock, with a reader: the stamps of the frames it got, the last bus time, and how many
    frames the camera took (rendered, or superseded by a newer one before it was rendered)."""
    sim = robot(tmp_path)
    frames: list[Frame] = []
    stop = threading.Event()
    try:
        source = SimCameraSource(str(tmp_path / "camera.sock"), timeout_s=EVENT_S)
        reader = threading.Thread(target=collect, args=(source, frames, stop))
        reader.start()
        wait_for(lambda: sim.camera.clients > 0, EVENT_S, "the reader to connect")
        cycle(sim, BUS_T0)                  # the first frame builds the renderer: not timed
        wait_for(lambda: bool(frames), EVENT_S, "the first frame")
        last = run_cycles(sim, 2.0, bus_per_wall, cycle)
        taken = sim.camera.frames_rendered + sim.camera.frames_superseded
        wait_for(lambda: len(frames) >= 2, EVENT_S, "a frame after the first")
        _until_quiet(frames)                # the rest of what was rendered, if it comes
    finally:
        stop.set()
        sim.close()
    reader.join(5)
    source.close()
    return np.array([f.timestamp for f in frames]), last, taken


@pytest.mark.parametrize("bus_per_wall", [1.0, 0.5])
def test_lockstep_frames_are_taken_at_30_per_simulated_second_stamped_with_the_bus_clock(
        tmp_path: Path, bus_per_wall: float) -> None:
    stamps, last, taken = _lockstep(tmp_path, bus_per_wall)
    simulated = last - BUS_T0
    # due by simulated time, however fast the host cycles (a renderer slower than that, on a busy
    # machine, sends the newest of them: how many reach the reader is the perf test's)
    assert taken == pytest.approx(30.0 * simulated + 1, abs=2), (taken, simulated)
    assert len(stamps) >= 2, "no frame after the first"
    assert stamps[0] == BUS_T0 and stamps[-1] <= last        # capture times on the bus clock
    assert np.all(np.diff(stamps) > 1 / 30 - CYCLE_S), np.diff(stamps)   # never faster


@pytest.mark.perf
@pytest.mark.parametrize("bus_per_wall", [1.0, 0.5])
def test_lockstep_frames_all_reach_the_reader(tmp_path: Path, bus_per_wall: float) -> None:
    stamps, last, _ = _lockstep(tmp_path, bus_per_wall)
    simulated = last - BUS_T0
    assert len(stamps) == pytest.approx(30.0 * simulated + 1, abs=2), (len(stamps), simulated)
    gaps = np.diff(stamps)
    assert np.all(gaps < 1 / 30 + CYCLE_S), gaps


def _filmed_by_the_wall_clock(tmp_path: Path) -> list[Frame]:
    """A wall-clock robot ticked for 1.5 s after its first frame (one cycle request from the
    host, then only ticks), with a reader: the frames it got."""
    sim = robot(tmp_path, physics_clock="wall")
    try:
        with SimCameraSource(str(tmp_path / "camera.sock"), timeout_s=EVENT_S) as source:
            wait_for(lambda: sim.camera.clients > 0, EVENT_S, "the reader to connect")
            frames: list[Frame] = []
            stop = threading.Event()
            reader = threading.Thread(target=collect, args=(source, frames, stop))
            reader.start()
            assert sim.tick(time.monotonic()) == math.inf   # still until the host cycles
            cycle(sim, time.monotonic())            # the host's one cycle; then only ticks

            def ticked() -> bool:
                sim.tick(time.monotonic())
                return bool(frames)
            wait_for(ticked, EVENT_S, "the first frame", interval=0.004)
            first = time.monotonic()
            while time.monotonic() < first + 1.5:
                sim.tick(time.monotonic())
                time.sleep(0.004)
            stop.set()
            sim.tick(time.monotonic() + 0.1)        # one more frame wakes the reader
            reader.join(5)
    finally:
        sim.close()
    return frames


def test_a_wall_clock_body_is_filmed_with_the_wall_clock(tmp_path: Path) -> None:
    frames = _filmed_by_the_wall_clock(tmp_path)
    # frames without cycle requests: the wall clock drives them, at no more than 30 a second
    assert 3 <= len(frames) <= 50, len(frames)      # 1.5 s at 30 fps, plus the first ones
    stamps = np.array([f.timestamp for f in frames])
    assert np.all(np.diff(stamps) > 0) and np.all(np.abs(stamps - time.monotonic()) < 60.0)


@pytest.mark.perf
def test_a_wall_clock_body_is_filmed_at_30_frames_a_second(tmp_path: Path) -> None:
    frames = _filmed_by_the_wall_clock(tmp_path)
    assert 40 <= len(frames) <= 50, len(frames)     # 1.5 s at 30 fps, plus the first ones


@pytest.mark.parametrize("side, left_of_centre", [("0.15", True), ("-0.15", False)])
def test_the_reader_sees_what_the_body_camera_sees_upright(tmp_path: Path, side: str,
                                                           left_of_centre: bool) -> None:
    sim = robot(tmp_path, ball=f"0.6,{side}")
    try:
        with SimCameraSource(str(tmp_path / "camera.sock"), timeout_s=EVENT_S) as source:
            wait_for(lambda: sim.camera.clients > 0, EVENT_S, "the reader to connect")
            cycle(sim, BUS_T0)           # physics time 0: the robot as it was put, standing
            frame = source.read()
        body = sim.body.body
        own = body.render_head()
        body.close()                     # its renderer's GL context, made here for the test
        differ = np.abs(frame.image.astype(int) - cv2.flip(own, -1)) > 2
        assert differ.mean() < 1e-3      # the same picture, up to a few rasterised edge pixels
    finally:
        sim.close()
    ball = detect_ball(frame.image, BallThresholds.from_settings(load_calibration().ball))
    assert ball is not None
    assert (ball.centre_px[0] < 159.5) == left_of_centre, ball    # the robot's left: the left


def test_nothing_is_rendered_without_a_reader_and_a_closed_robot_loses_the_camera(
        tmp_path: Path) -> None:
    sim = robot(tmp_path)
    path = tmp_path / "camera.sock"
    for k in range(50):
        cycle(sim, BUS_T0 + k * CYCLE_S)
    assert sim.camera.frames_rendered == 0
    source = SimCameraSource(str(path), timeout_s=EVENT_S)
    wait_for(lambda: sim.camera.clients > 0, EVENT_S, "the reader to connect")
    cycle(sim, BUS_T0 + 1.0)
    source.read()
    sim.close()
    with pytest.raises(CameraLost, match="closed the connection"):
        source.read()
    source.close()
    assert not path.exists()
    with pytest.raises(CameraLost, match="cannot connect"):
        SimCameraSource(str(path))


def test_sim_bus_physics_serves_its_camera_next_to_its_link(tmp_path: Path) -> None:
    link = tmp_path / "ttyCM730"
    proc = subprocess.Popen(
        [sys.executable, "-m", "darwind.cli", "sim-bus", "--power", "on", "--physics",
         "--physics-clock", "wall", "--link", str(link)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        pty = proc.stdout.readline().strip()
        assert pty.startswith("/dev/pts/")
        path = Path(f"{link}-camera.sock")
        wait_for(path.exists, EVENT_S, f"the camera socket {path}")
        with SimCameraSource(str(path), timeout_s=EVENT_S) as source:
            # one cycle request from a host starts the wall clock; the frames follow it
            port = os.open(pty, os.O_RDWR | os.O_NOCTTY)
            os.write(port, encode_packet(BROADCAST_ID, Instruction.SYNC_WRITE, bytes(
                [MX28["goal_position"].address, 2, 1, 0x00, 0x08])))
            os.close(port)
            frames = [source.read() for _ in range(5)]
        assert frames[-1].image.shape == (240, 320, 3)
    finally:
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=20)
    assert proc.returncode == 0, err
    assert f"camera sim:{path}" in err                     # the start-up log says where
    assert not path.exists() and not os.path.lexists(link)
