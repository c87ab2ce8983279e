"""Where frames come from: the head camera, the simulator's head camera, a file; opening one by
name.

Each is a ``FrameSource`` (darwind.vision.frame); the synthetic scene with known truth is
darwind.vision.synthetic. ``open_source(spec)`` opens the source a daemon ``--camera`` value
names (darwind.vision.spec parses it: none, /dev/videoN, N, FILE, synthetic[:k=v,...],
sim:PATH, the physics simulator's head camera on a Unix socket).
"""

from __future__ import annotations

import glob as globbing
import logging
import math
import os
import socket
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from darwind.vision.calibration import CameraControls
from darwind.vision.frame import CameraLost, Frame, FrameSource, SourceError
from darwind.vision.simframes import FRAME_HEADER, FrameStreamEnded, receive_frame
from darwind.vision.spec import FRAME_RATE, FRAME_SIZE, SourceSpec, parse_source_spec
from darwind.vision.synthetic import SyntheticSource

log = logging.getLogger(__name__)

SIM_FRAME_TIMEOUT_S = 2.0  # a simulated camera silent this long is lost (its clock stopped)
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".ppm", ".pgm", ".tif", ".tiff", ".webp")


# --- images from a device or a file -------------------------------------------------------------


class ImageSource(FrameSource):
    """A source of captured or decoded images (a camera, the simulator's camera, files): each is
    sized to ``size`` and flipped in both axes if ``flip``, and numbered in the order read. A
    subclass sets those three in its constructor and hands each image to ``_frame``."""

    size: tuple[int, int]
    flip: bool
    _index: int

    def _frame(self, image: np.ndarray, stamp: float) -> Frame:
        """A captured or decoded image as the next Frame: sized, flipped if this source flips."""
        image = _fit(image, self.size)
        if self.flip:
            image = cv2.flip(image, -1)
        self._index += 1
        return Frame(image, stamp, self._index - 1)


def _fit(image: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """The image as BGR at size (width, height), converting grey and resizing only if needed."""
    if image.ndim == 2:
        image = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    elif image.shape[2] == 4:
        image = cv2.cvtColor(image, cv2.COLOR_BGRA2BGR)
    if (image.shape[1], image.shape[0]) != size:
        image = cv2.resize(image, size, interpolation=cv2.INTER_AREA)
    return image


# --- camera -------------------------------------------------------------------------------------


class CameraSource(ImageSource):
    """A V4L2 camera (cv2.CAP_V4L2), YUYV at width×height@fps, frames flipped in both axes.

    The DARwIn-OP's camera sits upside down in the head, so the ROBOTIS framework flips every
    frame horizontally and vertically; ``flip=True`` does the same. ``controls`` are the
    ``VideoCapture.set`` calls of the calibration's camera section, in order (automatics first:
    darwind.vision.calibration.opencv_controls); a control the driver refuses is logged, not
    fatal (cameras differ in what they offer).
    """

    live = True

    def __init__(self, device: int | str, *, width: int = FRAME_SIZE[0],
                 height: int = FRAME_SIZE[1], fps: float = FRAME_RATE,
                 controls: CameraControls = (), flip: bool = True) -> None:
        self.device = device
        self.size = (width, height)
        self.fps = fps
        self.flip = flip
        self._index = 0
        cap = cv2.VideoCapture(device, cv2.CAP_V4L2)
        if not cap.isOpened():
            cap.release()
            raise CameraLost(f"cannot open camera {device!r} (V4L2): is it plugged in, and may "
                             "this user read it (group 'video')?")
        cap.set(cv2.CAP_PROP_FOURCC, cv2.VideoWriter_fourcc(*"YUYV"))
        cap.set(cv2.CAP_PROP_FRAME_WIDTH, width)
        cap.set(cv2.CAP_PROP_FRAME_HEIGHT, height)
        cap.set(cv2.CAP_PROP_FPS, fps)
        cap.set(cv2.CAP_PROP_BUFFERSIZE, 2)  # fewer queued frames, less latency (ROBOTIS: 4)
        apply_controls(cap, controls, device)
        got = (int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)))
        if got != self.size:
            log.info("camera %s delivers %dx%d; frames are resized to %dx%d", device, *got,
                     *self.size)
        self._cap: cv2.VideoCapture | None = cap

    def read(self) -> Frame:
        """The next camera frame, flipped and sized; CameraLost when the device stops."""
        if self._cap is None:
            raise CameraLost(f"camera {self.device!r} is closed")
        ok, image = self._cap.read()
        stamp = time.monotonic()
        if not ok or image is None:
            raise CameraLost(f"camera {self.device!r} stopped delivering frames")
        return self._frame(image, stamp)

    def close(self) -> None:
        """Release the V4L2 device."""
        if self._cap is not None:
            self._cap.release()
            self._cap = None


def apply_controls(cap: Any, controls: CameraControls, device: int | str) -> None:
    """Set each (cv2 property name, value) on an open capture (a cv2.VideoCapture), in order.

    A refusal is logged and the rest are still set: a camera without, say, a white-balance
    temperature control still works with the others.
    """
    for name, value in controls:
        if not cap.set(getattr(cv2, name), value):
            log.warning("camera %s refused %s=%g", device, name, value)


# --- the simulator's camera ---------------------------------------------------------------------


class SimCameraSource(ImageSource):
    """The physics robot's head camera, read from the Unix socket the simulator serves it on.

    The simulator (darwind.sim.camera.CameraServer: `darwind sim-bus --physics`, or the robot of
    an in-process `darwind run --sim`) renders the head camera at 30 frames per second of
    simulated time and sends each frame as the real camera delivers it, upside down; like
    CameraSource this source flips it (``flip=True``) and sizes it, so the vision code sees the
    same pipeline. Each frame carries its capture time (the simulator's bus clock,
    CLOCK_MONOTONIC) as ``Frame.timestamp``. A simulator that is not there, closes the socket or
    sends nothing for ``timeout_s`` raises CameraLost, the recovery of a camera that vanishes.
    """

    live = True

    def __init__(self, path: str, *, width: int = FRAME_SIZE[0], height: int = FRAME_SIZE[1],
                 fps: float = FRAME_RATE, flip: bool = True, timeout_s: float = SIM_FRAME_TIMEOUT_S
                 ) -> None:
        self.path = path
        self.size = (width, height)
        self.fps = fps
        self.flip = flip
        self.timeout_s = timeout_s
        self._index = 0
        self._header = bytearray(FRAME_HEADER.size)
        self._pixels = bytearray()
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        sock.settimeout(timeout_s)
        try:
            sock.connect(path)
        except OSError as exc:
            sock.close()
            raise CameraLost(f"cannot connect to the simulated camera at {path} "
                             f"({exc.strerror or exc}): is `darwind sim-bus --physics` running? It "
                             "logs the socket it serves at start-up") from None
        self._sock: socket.socket | None = sock

    def read(self) -> Frame:
        """The next frame the simulator sends, flipped and sized; CameraLost when it stops."""
        if self._sock is None:
            raise CameraLost(f"simulated camera {self.path} is closed")
        try:
            header, self._pixels = receive_frame(self._sock, self._header, self._pixels)
        except socket.timeout:
            raise CameraLost(f"no frame from the simulated camera at {self.path} for "
                             f"{self.timeout_s:g} s: the simulator is paused or stalled") from None
        except FrameStreamEnded:
            raise CameraLost(f"the simulated camera at {self.path} closed the connection: "
                             "the simulator stopped") from None
        except OSError as exc:
            raise CameraLost(f"simulated camera {self.path}: {exc.strerror or exc}") from None
        except ValueError as exc:
            raise CameraLost(f"simulated camera {self.path}: {exc}") from None
        image = np.frombuffer(self._pixels, np.uint8).reshape(header.height, header.width, 3)
        return self._frame(image, header.stamp)

    def close(self) -> None:
        """Disconnect from the simulator."""
        if self._sock is not None:
            self._sock.close()
            self._sock = None

# --- files --------------------------------------------------------------------------------------


class FileSource(ImageSource):
    """A video file, one image, a directory of images or a glob, in name order; None at the end.

    Frames are resized to width×height when they differ, and flipped only if asked: saved frames
    normally come from darwind itself, already upright. ``fps`` is the video's own rate when it
    has one (the caller paces reads by it), else the given rate.
    """

    def __init__(self, path: str | os.PathLike[str], *, width: int = FRAME_SIZE[0],
                 height: int = FRAME_SIZE[1], fps: float = FRAME_RATE, flip: bool = False) -> None:
        self.path = str(path)
        self.size = (width, height)
        self.fps = fps
        self.flip = flip
        self._index = 0
        self._images: list[str] = []
        self._video: cv2.VideoCapture | None = None
        if any(ch in self.path for ch in "*?["):
            self._images = sorted(globbing.glob(self.path))
            if not self._images:
                raise SourceError(f"{self.path}: no file matches this pattern")
        elif os.path.isdir(self.path):
            self._images = sorted(str(p) for p in Path(self.path).iterdir()
                                  if p.suffix.lower() in IMAGE_SUFFIXES)
            if not self._images:
                raise SourceError(f"{self.path}: directory holds no images "
                                  f"({', '.join(IMAGE_SUFFIXES)})")
        elif not os.path.exists(self.path):
            raise SourceError(f"{self.path}: no such file or directory")
        elif Path(self.path).suffix.lower() in IMAGE_SUFFIXES:
            self._images = [self.path]
        else:
            video = cv2.VideoCapture(self.path)
            if not video.isOpened():
                video.release()
                raise SourceError(f"{self.path}: OpenCV cannot open this as a video or image")
            rate = video.get(cv2.CAP_PROP_FPS)
            if rate > 0 and math.isfinite(rate):
                self.fps = rate
            self._video = video

    def read(self) -> Frame | None:
        """The next frame of the file(s), or None when they are exhausted."""
        if self._video is not None:
            ok, image = self._video.read()
            if not ok or image is None:
                return None
        elif self._index < len(self._images):
            name = self._images[self._index]
            image = cv2.imread(name, cv2.IMREAD_COLOR)
            if image is None:
                raise SourceError(f"{name}: cannot read as an image "
                                  "(missing, truncated or not an image)")
        else:
            return None
        stamp = time.monotonic()
        return self._frame(image, stamp)

    def close(self) -> None:
        """Release the video, if one is open; further reads return None."""
        if self._video is not None:
            self._video.release()
            self._video = None
        self._images = []


# --- by name ------------------------------------------------------------------------------------


def open_source(spec: str | SourceSpec, *, width: int = FRAME_SIZE[0], height: int = FRAME_SIZE[1],
                fps: float = FRAME_RATE, controls: CameraControls = ()) -> FrameSource | None:
    """Open the source a ``--camera`` value names (None for "none"); SourceError if it cannot."""
    parsed = parse_source_spec(spec) if isinstance(spec, str) else spec
    if parsed.kind == "none":
        return None
    if parsed.kind == "camera":
        assert parsed.device is not None
        return CameraSource(parsed.device, width=width, height=height, fps=fps, controls=controls)
    if parsed.kind == "file":
        assert parsed.path is not None
        return FileSource(parsed.path, width=width, height=height, fps=fps)
    if parsed.kind == "sim":
        assert parsed.path is not None
        return SimCameraSource(parsed.path, width=width, height=height, fps=fps)
    assert parsed.scene is not None
    return SyntheticSource(parsed.scene)
