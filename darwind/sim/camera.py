"""The physics robot's head camera as a device: frames rendered at the camera rate, served on a
Unix socket to whoever reads it like a camera (darwind.vision.sources.SimCameraSource, the
``--camera sim:PATH`` source).

Wire format, on a SOCK_STREAM Unix socket the simulator owns (it binds, clients connect; any
number of clients, each gets every frame it can keep up with): one frame after another, each
``FRAME_HEADER`` (magic ``b"DXC1"``, frame index, width, height, simulated time, capture time)
then width x height x 3 bytes of BGR pixels, row-major (darwind.vision.simframes, which the
readers share). The pixels are what the real camera delivers: the DARwIn-OP's camera sits
upside down in the head, so the image is rotated 180 degrees
(darwind.sim.physics.body.PhysicsBody.render_head), and the reading source flips it as
CameraSource flips a V4L2 frame. Nothing but pixels and times crosses: no pose, no ground truth.
The capture time is the bus clock of the moment the frame was taken; the transports drive the
robot with time.monotonic() (the pty server, the ``dxlsim://`` port), which is CLOCK_MONOTONIC,
the same in every process of the machine, so the daemon compares it with its own clock.

Timing: a frame is due every 1 / ``rate`` seconds of the body's simulated time. The bus thread
calls ``CameraServer.advanced`` after each time the body moves; with a lockstep body that is at
the host's cycle requests (frames follow simulated time, however fast the host cycles), with a
wall-clock body also between them (frames follow the wall clock). When a frame is due and a
client is connected, the bus thread copies the body's joint positions (microseconds) and wakes
the camera thread, which renders them on a twin of the body (the same scene, its own MuJoCo data
and GL context) and sends the frame: the bus never waits for a render. With nobody connected
nothing is rendered. A client that falls a frame behind misses frames rather than queueing them.
"""

from __future__ import annotations

import errno
import logging
import math
import os
import selectors
import socket
import stat
import threading
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from darwind.vision.simframes import FrameHeader

if TYPE_CHECKING:
    from darwind.sim.physics.body import PhysicsBody

log = logging.getLogger(__name__)

CAMERA_RATE = 30.0         # frames per second of simulated time, the real camera's rate
_MAX_QUEUED = 2            # a client with this many frames not yet sent misses the next one
_SEND_CHUNK = 1 << 18


def default_socket_path(link: str | None = None) -> str:
    """Where `darwind sim-bus --physics` serves its camera unless told: next to its --link when
    there is one (``/tmp/ttyCM730`` -> ``/tmp/ttyCM730-camera.sock``), else a name of its own in
    the temporary directory."""
    if link:
        return f"{link}-camera.sock"
    runtime = os.environ.get("XDG_RUNTIME_DIR") or os.environ.get("TMPDIR") or "/tmp"
    return os.path.join(runtime, f"darwind-sim-{os.getpid()}-camera.sock")


@dataclass
class _Client:
    """One connected reader and the bytes still to send it."""

    sock: socket.socket
    queue: list[memoryview] = field(default_factory=list)
    frames: int = 0                # frames queued whole (sent or sending)
    missed: int = 0                # frames skipped because it was behind


class CameraServer:
    """Renders the body's head camera at `rate` Hz of simulated time for clients of a Unix socket.

    Bind happens in the constructor (the path exists once it returns; an existing socket that
    nobody serves is replaced, anything else at the path is an error); `close` stops the camera
    thread and removes the path. `advanced` is the bus thread's side and never blocks.
    """

    def __init__(self, path: str, body: PhysicsBody, *, rate: float = CAMERA_RATE) -> None:
        if not rate > 0:
            raise ValueError(f"camera rate must be positive, got {rate}")
        self.path = path
        self.body = body
        self.rate = rate
        self.frames_rendered = 0
        self.frames_superseded = 0   # taken, but replaced by a newer one before it was rendered
        self._listener = _listen(path)
        self._next_due = 0.0
        self._clients: dict[int, _Client] = {}
        self.clients = 0           # connected readers; the bus thread reads it without a lock
        self._lock = threading.Lock()
        self._pending: tuple[np.ndarray, float, float] | None = None   # qpos, sim time, stamp
        self._wake_r, self._wake_w = os.pipe()
        os.set_blocking(self._wake_w, False)
        self._closing = False
        self._thread = threading.Thread(target=self._serve, name="darwind-sim-camera", daemon=True)
        self._thread.start()

    # --- the bus thread --------------------------------------------------------------------

    def advanced(self, stamp: float) -> None:
        """The body has moved (bus time `stamp`): take a frame if one is due and anyone reads."""
        now = self.body.time
        if now + 1e-9 < self._next_due:
            return
        self._next_due = (math.floor(now * self.rate + 1e-6) + 1) / self.rate
        if not self.clients:
            return
        qpos = self.body.data.qpos.copy()
        with self._lock:
            if self._pending is not None:
                self.frames_superseded += 1
            self._pending = (qpos, now, stamp)
        self._wake()

    # --- lifetime --------------------------------------------------------------------------

    def close(self) -> None:
        """Stop serving: disconnect the clients, release the renderer, remove the socket path."""
        if self._closing:
            return
        self._closing = True
        self._wake()
        self._thread.join(5.0)

    def _wake(self) -> None:
        try:
            os.write(self._wake_w, b"x")
        except BlockingIOError:
            pass  # a wake-up is already pending

    # --- the camera thread -----------------------------------------------------------------

    def _serve(self) -> None:
        """Accept readers, render what the bus thread took, send it; until close."""
        # Rendering is best effort, like the vision process: a simulator serving its bus at a
        # real-time priority must not hand it to the camera (lowering needs no privilege).
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        selector = selectors.DefaultSelector()
        selector.register(self._listener, selectors.EVENT_READ)
        selector.register(self._wake_r, selectors.EVENT_READ)
        twin: PhysicsBody | None = None
        index = 0
        try:
            while not self._closing:
                for key, events in selector.select():
                    if key.fileobj is self._listener:
                        self._accept(selector)
                    elif key.fileobj == self._wake_r:
                        os.read(self._wake_r, 4096)
                    else:
                        client = self._clients.get(key.fd)
                        if client is not None:
                            self._service(selector, client, events)
                with self._lock:
                    pending, self._pending = self._pending, None
                if pending is None or not self._clients or self._closing:
                    continue
                if twin is None:
                    twin = _twin(self.body)
                image = _render(twin, pending[0])
                header = FrameHeader(index, image.shape[1], image.shape[0], pending[1], pending[2])
                index += 1
                self.frames_rendered += 1
                for client in list(self._clients.values()):
                    self._queue(selector, client, header.pack(), image)
        except Exception:
            log.exception("simulated camera: the camera thread failed; no more frames on %s",
                          self.path)
        finally:
            for client in list(self._clients.values()):
                self._drop(selector, client)
            selector.close()
            self._listener.close()
            try:
                os.unlink(self.path)
            except FileNotFoundError:
                pass
            if twin is not None:
                twin.close()   # in the thread whose GL context it is
            os.close(self._wake_r)
            os.close(self._wake_w)

    def _accept(self, selector: selectors.BaseSelector) -> None:
        try:
            sock, _ = self._listener.accept()
        except BlockingIOError:
            return
        sock.setblocking(False)
        self._clients[sock.fileno()] = _Client(sock)
        self.clients = len(self._clients)
        selector.register(sock, selectors.EVENT_READ)
        log.info("simulated camera: a reader connected on %s (%d now)", self.path, self.clients)

    def _service(self, selector: selectors.BaseSelector, client: _Client, events: int) -> None:
        """A client socket is readable (it closed; readers send nothing) or writable."""
        if events & selectors.EVENT_READ:
            try:
                data: bytes | None = client.sock.recv(4096)
            except BlockingIOError:
                data = None
            except OSError:
                data = b""
            if data == b"":
                self._drop(selector, client)
                return
        if events & selectors.EVENT_WRITE:
            self._flush(selector, client)

    def _queue(self, selector: selectors.BaseSelector, client: _Client, header: bytes,
               image: np.ndarray) -> None:
        if len(client.queue) >= 2 * _MAX_QUEUED:     # header + pixels per frame
            client.missed += 1
            return
        client.queue += [memoryview(header), image.data.cast("B")]
        client.frames += 1
        self._flush(selector, client)

    def _flush(self, selector: selectors.BaseSelector, client: _Client) -> None:
        """Send what the socket takes now; wait for room only while bytes wait."""
        queue = client.queue
        try:
            while queue:
                sent = client.sock.send(queue[0][:_SEND_CHUNK])
                if sent < len(queue[0]):
                    queue[0] = queue[0][sent:]
                else:
                    queue.pop(0)
        except BlockingIOError:
            pass
        except OSError:       # the reader went away mid-frame
            self._drop(selector, client)
            return
        events = selectors.EVENT_READ | (selectors.EVENT_WRITE if queue else 0)
        selector.modify(client.sock, events)

    def _drop(self, selector: selectors.BaseSelector, client: _Client) -> None:
        fd = client.sock.fileno()
        if self._clients.pop(fd, None) is None:
            return
        self.clients = len(self._clients)
        selector.unregister(client.sock)
        client.sock.close()
        log.info("simulated camera: a reader left %s after %d frames, %d missed while it was "
                 "behind (%d now)", self.path, client.frames, client.missed, self.clients)


def _listen(path: str) -> socket.socket:
    """A non-blocking listening Unix socket at path; a stale socket file there is replaced."""
    if os.path.exists(path) or os.path.islink(path):
        if not _is_stale_socket(path):
            raise OSError(errno.EADDRINUSE, f"simulated camera: {path} exists and is not a stale "
                          "socket (another simulator serving there?); choose another "
                          "--camera-socket or remove it")
        os.unlink(path)
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    try:
        sock.bind(path)
        sock.listen(8)
    except OSError as exc:
        sock.close()
        raise OSError(exc.errno,
                      f"simulated camera: cannot serve on {path}: {exc.strerror}") from None
    sock.setblocking(False)
    return sock


def _is_stale_socket(path: str) -> bool:
    """Whether path is a Unix socket that nobody accepts on (left by a simulator that died)."""
    try:
        if not stat.S_ISSOCK(os.lstat(path).st_mode):
            return False
    except FileNotFoundError:
        return True
    probe = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    try:
        probe.connect(path)
    except (ConnectionRefusedError, FileNotFoundError):
        return True
    except OSError:
        return False
    finally:
        probe.close()
    return False


def _twin(body: PhysicsBody) -> PhysicsBody:
    """A body of the same scene that only renders: its own MuJoCo data and GL context, so the
    camera thread never reads the data the bus thread is stepping."""
    from darwind.sim.physics.body import PhysicsBody
    return PhysicsBody(body.scene, body.servo, body.sensors, timestep=body.model.opt.timestep)


def _render(twin: PhysicsBody, qpos: np.ndarray) -> np.ndarray:
    """The head camera's frame with the robot and the ball where `qpos` puts them."""
    import mujoco
    twin.data.qpos[:] = qpos
    mujoco.mj_kinematics(twin.model, twin.data)
    mujoco.mj_camlight(twin.model, twin.data)
    return twin.render_head()
