"""Vision in its own process: capture and detect there, newest observation into a Latest here.

``VisionProcess(spec, latest)`` starts (``start()``) a child process (multiprocessing "spawn":
no inherited locks, threads or serial ports from the daemon) that opens the source, runs the
detector on every frame and sends one ``Observation`` per frame through a one-way Pipe. A reader
thread in the daemon drains the pipe and ``put``s the newest observation into the given
``darwind.mailbox.Latest``; the loop ``take()``s from it each cycle and never waits for vision.

Failures: a source that cannot be opened, fails (CameraLost) or ends (a file) is reported as one
LOST observation with the reason, closed, and reopened every ``retry_s`` until it works. If the
child itself dies, the reader reports LOST and starts a new child after ``retry_s``. The behaviour
laws (darwind.behaviour.head.BallPresence) also treat a silent vision as lost, so a child stuck in
a driver call cannot keep the robot following a stale ball.

The child paces sources that are not live (files, synthetic) at their fps. It uses one OpenCV
thread: at 320×240 threads cost more than they give, and the loop must keep a core. It runs
under normal time sharing, not the daemon's real-time policy. The parent side imports no
OpenCV; ``set_gaze`` feeds the head angles to a synthetic source (a real camera needs no
telling): two floats in shared memory, written without a lock, so the loop can call it every
cycle.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import signal
import threading
import time
from multiprocessing.connection import Connection
from typing import Any

from darwind.mailbox import Latest
from darwind.vision.calibration import BallThresholds, CameraControls
from darwind.vision.observation import Observation, Status
from darwind.vision.spec import FRAME_RATE, FRAME_SIZE, SourceSpec, parse_source_spec

log = logging.getLogger(__name__)

RETRY_S = 1.0
_DRAIN_MAX = 64  # messages taken per wake-up, so a flood cannot pin the reader thread
_STOP_POLL_S = 0.05


class VisionProcess:
    """Owns the vision child process and the thread that feeds its observations to a Latest.

    ``thresholds`` and ``controls`` come from the calibration (darwind.vision.calibration:
    ``BallThresholds.from_settings(cal.ball)``, ``opencv_controls(cal.camera)``); both are
    pickled to the child, which applies the controls each time it opens a camera.
    """

    def __init__(self, spec: str | SourceSpec, latest: Latest[Observation], *,
                 thresholds: BallThresholds = BallThresholds(),
                 controls: CameraControls = (), width: int = FRAME_SIZE[0],
                 height: int = FRAME_SIZE[1], fps: float = FRAME_RATE,
                 retry_s: float = RETRY_S) -> None:
        self.spec = parse_source_spec(spec) if isinstance(spec, str) else spec
        if self.spec.kind == "none":
            raise ValueError("camera: none has no vision process to start")
        self.latest = latest
        self.retry_s = retry_s
        self._child_args = (self.spec, thresholds, tuple(controls), (width, height), fps, retry_s)
        self._ctx = multiprocessing.get_context("spawn")
        self._gaze = self._ctx.RawArray("d", 2)
        self._stopping = threading.Event()
        self._process: Any = None
        self._stop_child: Any = None
        self._conn: Connection | None = None
        self._thread: threading.Thread | None = None
        self.received = 0  # observations read from the child
        self.restarts = 0  # children started after the first

    @property
    def pid(self) -> int | None:
        """The current child's process id (None before start)."""
        return None if self._process is None else self._process.pid

    def start(self) -> None:
        """Start the child and the reader thread; returns at once."""
        if self._thread is not None:
            raise RuntimeError("vision process already started")
        self._stopping.clear()
        self._spawn()
        self._thread = threading.Thread(target=self._read_loop, name="darwind-vision-reader",
                                        daemon=True)
        self._thread.start()

    def set_gaze(self, pan_deg: float, tilt_deg: float) -> None:
        """Tell a synthetic source where the head points (two shared floats; never blocks)."""
        self._gaze[0] = pan_deg
        self._gaze[1] = tilt_deg

    def stop(self, timeout: float = 3.0) -> None:
        """Stop the reader and the child (terminated if it does not exit within timeout)."""
        self._stopping.set()
        if self._thread is not None:
            self._thread.join(timeout)
            self._thread = None
        self._reap(timeout)

    def __enter__(self) -> "VisionProcess":
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _spawn(self) -> None:
        """Start one child with a fresh pipe and stop event."""
        recv, send = self._ctx.Pipe(duplex=False)
        # a lock-free shared flag, not an Event: a child killed while waiting on an Event leaves
        # its condition variable broken, and set() would then hang the daemon
        self._stop_child = self._ctx.RawValue("b", 0)
        self._process = self._ctx.Process(
            target=_child_main, args=(*self._child_args, send, self._stop_child, self._gaze),
            name="darwind-vision", daemon=True)
        self._process.start()
        send.close()  # the child holds the only write end: its death reads as EOF here
        self._conn = recv

    def _reap(self, timeout: float) -> None:
        """Stop the current child and close its pipe."""
        if self._stop_child is not None:
            self._stop_child.value = 1
        if self._process is not None:
            self._process.join(timeout)
            if self._process.is_alive():
                log.warning("vision process %s did not stop in %.1f s; killing it",
                            self._process.pid, timeout)
                self._process.kill()      # it ignores SIGTERM (see _child_main)
                self._process.join(timeout)
        if self._conn is not None:
            self._conn.close()
            self._conn = None

    def _read_loop(self) -> None:
        """Reader thread: newest observation into latest; restart a child that died."""
        while not self._stopping.is_set():
            conn = self._conn
            assert conn is not None
            try:
                if not conn.poll(0.1):
                    continue
                newest = conn.recv()
                count = 1
                while count < _DRAIN_MAX and conn.poll():
                    newest = conn.recv()
                    count += 1
            except (EOFError, OSError):
                if self._stopping.is_set():
                    return
                self._process.join(self.retry_s)
                code = self._process.exitcode
                log.warning("vision process exited (code %s); restarting in %.1f s", code,
                            self.retry_s)
                self.latest.put(Observation(time.monotonic(), Status.LOST,
                                            reason=f"vision process exited (code {code})"))
                self._reap(self.retry_s)
                if self._stopping.wait(self.retry_s):
                    return
                self._spawn()
                self.restarts += 1
                continue
            self.received += count
            self.latest.put(newest)


def _sleep(stop: Any, seconds: float) -> None:
    """Sleep for seconds, waking every 50 ms to see whether the daemon asked us to stop."""
    end = time.monotonic() + seconds
    while not stop.value:
        left = end - time.monotonic()
        if left <= 0:
            return
        time.sleep(min(left, _STOP_POLL_S))


def _child_main(spec: SourceSpec, thresholds: BallThresholds, controls: CameraControls,
                size: tuple[int, int], fps: float, retry_s: float, conn: Connection,
                stop: Any, gaze: Any) -> None:
    """The vision process: open, read, detect, send; reopen after a failure; exit on stop."""
    # Ctrl-C, and a SIGTERM sent to the whole process group (`timeout`, a supervisor killing the
    # group), are the daemon's to handle: it stops us through `stop` when its shutdown is done,
    # rather than seeing its camera die under it and restarting vision in the middle of it.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    # A child inherits the daemon's SCHED_FIFO (darwind.daemon.enable_realtime runs before vision
    # starts). Vision is best effort: at the loop's priority a slow frame could hold the loop's
    # core, so it goes back to normal time sharing (lowering a policy needs no privilege).
    os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    import cv2

    from darwind.vision.detect import detect_ball
    from darwind.vision.sources import SourceError, open_source

    cv2.setNumThreads(1)
    source = None
    due = 0.0
    try:
        while not stop.value:
            if source is None:
                try:
                    source = open_source(spec, width=size[0], height=size[1], fps=fps,
                                         controls=controls)
                except SourceError as exc:
                    conn.send(Observation(time.monotonic(), Status.LOST, reason=str(exc)))
                    _sleep(stop, retry_s)
                    continue
                if source is None:   # a spec that names no camera ("none"): nothing to watch
                    conn.send(Observation(time.monotonic(), Status.LOST,
                                          reason=f"{spec}: names no camera"))
                    return
                due = time.monotonic()
            source.set_gaze(gaze[0], gaze[1])
            try:
                frame = source.read()
                reason = "end of stream"
            except SourceError as exc:
                frame, reason = None, str(exc)
            if frame is None:
                conn.send(Observation(time.monotonic(), Status.LOST, reason=reason))
                source.close()
                source = None
                _sleep(stop, retry_s)
                continue
            detection = detect_ball(frame.image, thresholds)
            status = Status.NO_BALL if detection is None else Status.BALL
            conn.send(Observation(frame.timestamp, status, detection, frame.index))
            if not source.live:
                period = 1.0 / source.fps
                due += period
                lag = due - time.monotonic()
                if lag > 0:
                    _sleep(stop, lag)
                elif lag < -period:
                    due = time.monotonic()  # fell behind: drop the backlog rather than burst
    except (BrokenPipeError, EOFError, ConnectionResetError):
        pass  # the daemon is gone or closed our pipe: nothing left to report to
    finally:
        if source is not None:
            source.close()
        conn.close()
