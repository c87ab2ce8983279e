"""`--camera sim:PATH`: frames from a simulator's camera socket, read like a camera (no MuJoCo).

The simulator's side here is a plain Unix socket server in the test speaking the wire format of
darwind.sim.camera (FrameHeader, then BGR pixels), sending what the real camera would: the view
upside down. The source must turn it upright as CameraSource does, stamp frames with the
capture time they carry, and raise CameraLost when the simulator is missing, stops sending or
goes away; the vision process must find the ball and recover when the simulator comes back.
"""

from __future__ import annotations

import os
import socket
import tempfile
import threading
import time
from pathlib import Path
from typing import Iterator

import numpy as np
import pytest

from darwind.mailbox import Latest
from darwind.sim.camera import FrameHeader
from darwind.vision.observation import Observation, Status
from darwind.vision.process import VisionProcess
from darwind.vision.sources import CameraLost, SimCameraSource, open_source
from darwind.vision.spec import SourceSpec, SyntheticBall, SyntheticScene, parse_source_spec
from test_vision_process import wait_for
from vision_helpers import render


class FakeSimCamera:
    """A simulator's camera socket: accepts one reader at a time and sends it `image` (as the
    real camera delivers it: upside down) every `period` s until stopped."""

    def __init__(self, path: str, image: np.ndarray, period: float = 1 / 30) -> None:
        self.path, self.image, self.period = path, image, period
        self.listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self.listener.bind(path)
        self.listener.listen(1)
        self.listener.settimeout(0.1)
        self.sent = 0
        self.paused = threading.Event()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        while not self._stop.is_set():
            try:
                conn, _ = self.listener.accept()
            except socket.timeout:
                continue
            with conn:
                while not self._stop.is_set():
                    if not self.paused.is_set():
                        h, w = self.image.shape[:2]
                        header = FrameHeader(self.sent, w, h, self.sent * self.period,
                                             time.monotonic())
                        try:
                            conn.sendall(header.pack() + self.image.tobytes())
                        except OSError:
                            break
                        self.sent += 1
                    time.sleep(self.period)

    def close(self) -> None:
        """The simulator goes away: connections and the socket path with it."""
        self._stop.set()
        self._thread.join(5)
        self.listener.close()
        os.unlink(self.path)


@pytest.fixture
def sock_path() -> Iterator[str]:
    with tempfile.TemporaryDirectory(prefix="darwind-test-simcam-") as directory:
        yield os.path.join(directory, "camera.sock")


def upside_down(image: np.ndarray) -> np.ndarray:
    """What the DARwIn-OP's camera delivers of an upright view: rotated 180 degrees."""
    return np.ascontiguousarray(image[::-1, ::-1])


def test_sim_spec_names_the_socket_and_an_empty_one_is_refused() -> None:
    assert parse_source_spec("sim:/run/x/camera.sock") == SourceSpec("sim",
                                                                     path="/run/x/camera.sock")
    with pytest.raises(ValueError, match="sim:PATH"):
        parse_source_spec("sim:")


def test_frames_arrive_upright_with_the_capture_time_they_carry(sock_path: str) -> None:
    upright = render(SyntheticScene(balls=(SyntheticBall(60.0, 50.0, 15.0),),
                                    noise_sigma=0.0)).image
    server = FakeSimCamera(sock_path, upside_down(upright))
    try:
        source = open_source(f"sim:{sock_path}")
        assert isinstance(source, SimCameraSource) and source.live
        with source:
            frames = [source.read() for _ in range(3)]
        assert [f.index for f in frames] == [0, 1, 2]
        np.testing.assert_array_equal(frames[0].image, upright)
        # the clock they carry is this machine's monotonic clock (another would be years off)
        assert all(abs(time.monotonic() - f.timestamp) < 10.0 for f in frames)
        assert frames[1].timestamp > frames[0].timestamp
    finally:
        server.close()


def test_a_missing_a_silent_or_a_vanished_simulator_is_a_lost_camera(sock_path: str) -> None:
    with pytest.raises(CameraLost, match=f"{sock_path}.*sim-bus --physics"):
        SimCameraSource(sock_path)
    server = FakeSimCamera(sock_path, np.zeros((240, 320, 3), np.uint8))
    try:
        with SimCameraSource(sock_path, timeout_s=0.3) as source:
            source.read()
            server.paused.set()
            time.sleep(0.1)
            with pytest.raises(CameraLost, match="paused or stalled"):
                for _ in range(10):    # frames already in the socket come first
                    source.read()
    finally:
        server.close()
    assert not Path(sock_path).exists()


def test_the_vision_process_sees_the_ball_and_recovers_when_the_simulator_returns(
        sock_path: str) -> None:
    upright = render(SyntheticScene(balls=(SyntheticBall(240.0, 60.0, 18.0),),
                                    noise_sigma=0.0)).image
    frame = upside_down(upright)
    server = FakeSimCamera(sock_path, frame)
    latest: Latest[Observation] = Latest()
    with VisionProcess(f"sim:{sock_path}", latest, retry_s=0.2):
        seen = wait_for(latest, lambda o: o.status is Status.BALL)
        assert seen.detection.centre_px == pytest.approx((240.0, 60.0), abs=2.0)  # upright
        server.close()
        lost = wait_for(latest, lambda o: o.status is Status.LOST)
        assert "closed the connection" in lost.reason or "cannot connect" in lost.reason
        server = FakeSimCamera(sock_path, frame)
        wait_for(latest, lambda o: o.status is Status.BALL)
    server.close()
