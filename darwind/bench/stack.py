"""The full stack in real time: the daemon over a pty against the physics robot in another
process, its head camera served to the daemon's vision, walking.

Starts ``darwind sim-bus --physics --physics-clock wall --camera-socket S`` (the MuJoCo body
moving with the wall clock, its camera rendered at 30 frames per simulated second) and
``darwind run --port <its pty> --camera sim:S --record FILE``; once the robot stands, starts
walking with the daemon's defaults (Table 2, phase regulation on) at ``--compass``, and after
the walk has settled measures for ``--seconds`` (20 by default):

- the real-time factor the physics kept: simulated time over wall time, from the frames a
  reader of the camera socket receives (each carries its simulated time and its capture time
  on the simulator's clock), >= 1 to keep up (with a wall clock the body cannot run ahead, so
  1.0 is the most it shows);
- camera frames per second delivered, against the camera's 30: to that reader in the window,
  and to the daemon's vision over its whole connection (the simulator logs what it sent it;
  this includes the start-up before the loop's first cycle, when the body waits and no frame
  is due); and the camera's latency, capture to receipt, p50 and p99;
- the loop's period lateness p99 and max, and overruns, from the telemetry record;
- the CPU of each process (simulator, daemon, vision), percent of one core.

``--lockstep-seconds`` adds two batch figures: the physics body in lockstep in this process,
advanced cycle by cycle as fast as the CPU allows, without a camera reader and with one, as
simulated time over wall time (with the reader frames are due faster than real time and the
camera renders what it can: rendered frames per simulated second are reported with it).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from typing import Callable, Iterator

import numpy as np

from darwind.bench.loop import steady_window, window
from darwind.config import load_config
from darwind.control.ctl import Client
from darwind.control.jsonrpc import RpcError
from darwind.sim.camera import CAMERA_RATE
from darwind.telemetry.record import MODES
from darwind.telemetry.recorder import load
from darwind.vision.simframes import FRAME_HEADER, FrameHeader, FrameStreamEnded, receive_frame

START_TIMEOUT_S = 60.0
SIM_PRIORITY = load_config().loop.realtime_priority - 10
BALL = "1.2,0.3"       # in view ahead, out of the way of a 20 s walk
_CLK_TCK = os.sysconf("SC_CLK_TCK")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of `darwind bench stack`."""
    parser.add_argument("--seconds", type=float, default=20.0, help="measured walking time (20)")
    parser.add_argument("--compass", type=float, default=8.0,
                        help="A_compass while walking (8)")
    parser.add_argument("--lockstep-seconds", type=float, default=10.0,
                        help="simulated seconds of the in-process lockstep batch run (10; 0 = "
                             "leave it out)")


def _cpu_s(pid: int) -> float:
    """User + system CPU seconds of a process so far."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rpartition(")")[2].split()
    return (int(fields[11]) + int(fields[12])) / _CLK_TCK


def _children(pid: int) -> list[int]:
    """Direct children of a process."""
    out: list[int] = []
    for tid in os.listdir(f"/proc/{pid}/task"):
        with open(f"/proc/{pid}/task/{tid}/children") as f:
            out += [int(c) for c in f.read().split()]
    return out


def _vision_pid(daemon_pid: int) -> int:
    """The daemon's vision child (multiprocessing spawn), not its resource tracker."""
    for child in _children(daemon_pid):
        with open(f"/proc/{child}/cmdline", "rb") as f:
            cmdline = f.read()
        if b"multiprocessing" in cmdline and b"resource_tracker" not in cmdline:
            return child
    raise RuntimeError(f"darwind bench stack: the daemon ({daemon_pid}) has no vision process")


@dataclass
class _Reader:
    """A camera-socket reader in a thread: (receive time, header) of every frame."""

    path: str
    frames: list[tuple[float, FrameHeader]] = field(default_factory=list)
    stop: threading.Event = field(default_factory=threading.Event)

    def start(self) -> None:
        self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self._sock.connect(self.path)
        self._sock.settimeout(1.0)
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        head = bytearray(FRAME_HEADER.size)
        pixels = bytearray()
        while not self.stop.is_set():
            try:
                header, pixels = receive_frame(self._sock, head, pixels,
                                               keep_waiting=lambda: not self.stop.is_set())
            except (socket.timeout, FrameStreamEnded):
                return
            self.frames.append((time.monotonic(), header))

    def close(self) -> None:
        self.stop.set()
        self._thread.join(5)
        self._sock.close()


def _wait(predicate: Callable[[], object], timeout: float, what: str) -> None:
    """Poll until predicate() is true; RuntimeError naming `what` at the deadline."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise RuntimeError(f"darwind bench stack: {what} did not happen within {timeout:.0f} s")
        time.sleep(0.05)


def _sim_priority() -> None:
    """In the sim-bus child before exec: SCHED_FIFO just below the daemon's loop, if this user
    may (the robot's devices answer on time, as real ones do, whatever else the machine runs;
    its camera thread drops back to normal time sharing). Otherwise an ordinary process."""
    with contextlib.suppress(OSError):
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(SIM_PRIORITY))


@contextlib.contextmanager
def _stack(work: str) -> Iterator[tuple[subprocess.Popen, subprocess.Popen, Client, str, str]]:
    """sim-bus --physics (wall clock, camera served) and the daemon on its pty, standing."""
    cli = [sys.executable, "-m", "darwind.cli"]
    camera = os.path.join(work, "camera.sock")
    control = os.path.join(work, "control.sock")
    record = os.path.join(work, "telemetry.npy")
    sim_log = open(os.path.join(work, "sim-bus.log"), "w")
    daemon_log = open(os.path.join(work, "daemon.log"), "w")
    sim = subprocess.Popen(cli + ["sim-bus", "--power", "on", "--physics", "--physics-clock",
                                  "wall", "--ball", BALL, "--camera-socket", camera],
                           stdout=subprocess.PIPE, stderr=sim_log, text=True,
                           preexec_fn=_sim_priority)
    daemon = None
    try:
        pty = sim.stdout.readline().strip() if sim.stdout is not None else ""
        if not pty:
            raise RuntimeError("darwind bench stack: darwind sim-bus printed no pty path; "
                               f"its log:\n{open(sim_log.name).read()[-2000:]}")
        daemon = subprocess.Popen(cli + ["run", "--port", pty, "--camera", f"sim:{camera}",
                                         "--socket", control, "--record", record],
                                  stderr=daemon_log)
        try:
            _wait(lambda: os.path.exists(control) or daemon.poll() is not None, START_TIMEOUT_S,
                  "the command socket")
            if daemon.poll() is not None:
                raise RuntimeError("darwind bench stack: the daemon exited early")
        except RuntimeError as exc:
            raise RuntimeError(f"{exc}; its log:\n{open(daemon_log.name).read()[-2000:]}") from None
        client = Client(control)
        client.connect()
        _wait(lambda: client.call("status", {}).get("ready"), START_TIMEOUT_S, "standing up")
        yield sim, daemon, client, camera, record
        client.close()
        daemon.send_signal(signal.SIGTERM)
        daemon.wait(timeout=30)
    finally:
        for proc in (daemon, sim):
            if proc is not None and proc.poll() is None:
                proc.terminate()
                proc.wait(timeout=10)
        sim_log.close()
        daemon_log.close()


def _vision_delivery(sim_log: str) -> tuple[int, int, float]:
    """Frames the simulator sent the daemon's vision (its first reader), the frames it missed
    while behind, and over how long, s."""
    text = open(sim_log).read()
    stamp = r"(\d{4}-\d\d-\d\d \d\d:\d\d:\d\d,\d{3})"
    joined = re.search(stamp + r" INFO darwind\.sim\.camera: simulated camera: a reader connected",
                       text)
    left = re.search(stamp + r" INFO darwind\.sim\.camera: simulated camera: a reader left \S+ "
                     r"after (\d+) frames, (\d+) missed", text)
    if joined is None or left is None:
        return 0, 0, 0.0
    return (int(left.group(2)), int(left.group(3)),
            _log_time(left.group(1)) - _log_time(joined.group(1)))


def _log_time(text: str) -> float:
    """Seconds of a logging timestamp (date ignored: the runs are minutes long)."""
    hms, _, ms = text.split(" ")[1].partition(",")
    h, m, s = (int(x) for x in hms.split(":"))
    return h * 3600 + m * 60 + s + int(ms) / 1000.0


def run(args: argparse.Namespace) -> Iterator[dict]:
    """Run the stack, walk, and yield the figures."""
    if args.seconds <= 0 or args.lockstep_seconds < 0:
        raise SystemExit("darwind bench stack: --seconds must be > 0 and --lockstep-seconds >= 0")
    with tempfile.TemporaryDirectory(prefix="darwind-bench-stack-") as work:
        with _stack(work) as (sim, daemon, client, camera, record):
            pids = {"sim": sim.pid, "daemon": daemon.pid, "vision": _vision_pid(daemon.pid)}
            client.call("walk.set", {"compass": args.compass})
            try:
                client.call("walk.start", {})
            except RpcError as exc:
                raise SystemExit(f"darwind bench stack: the daemon would not walk ({exc}); the "
                                 "physics robot runs in real time here, and a host too busy "
                                 "for it makes its replies late: run it on a quieter "
                                 "machine") from exc
            reader = _Reader(camera)
            reader.start()
            cpu0 = {name: _cpu_s(pid) for name, pid in pids.items()}
            wall0 = time.monotonic()
            before, after = steady_window(client, args.seconds)
            wall = time.monotonic() - wall0
            cpu = {name: _cpu_s(pid) - cpu0[name] for name, pid in pids.items()}
            t_end = time.monotonic()
            reader.close()
        vision_frames, vision_missed, vision_s = _vision_delivery(os.path.join(work, "sim-bus.log"))
        records = window(load(record), before, after)
    frames = [(t, h) for t, h in reader.frames if t >= t_end - args.seconds]
    common = {"seconds": args.seconds, "cycles": int(after["cycles"] - before["cycles"]),
              "walking": bool(records["walking"].all()),
              "mode_at_end": MODES[int(records["mode"][-1])] if len(records) else None}
    if len(frames) < 2:
        raise RuntimeError("darwind bench stack: the camera socket delivered no frames while the "
                           f"robot walked; the simulator's log is in {work}/sim-bus.log")
    (r0, h0), (r1, h1) = frames[0], frames[-1]
    latency_ms = np.array([(r - h.stamp) * 1e3 for r, h in frames])
    yield {"figure": "stack_physics_rtf", "value": round((h1.sim_time - h0.sim_time)
                                                         / (h1.stamp - h0.stamp), 3),
           "unit": "x", "target": ">= 1 (wall clock: at most 1)", **common}
    yield {"figure": "stack_camera_fps_delivered", "value": round((len(frames) - 1) / (r1 - r0), 2),
           "unit": "frames/s", "target": CAMERA_RATE, "reader": "bench, in the window", **common}
    yield {"figure": "stack_camera_latency_ms_p50", "value": round(float(np.median(latency_ms)), 2),
           "unit": "ms", "from": "capture (body moved) to received by a reader", **common}
    yield {"figure": "stack_camera_latency_ms_p99",
           "value": round(float(np.percentile(latency_ms, 99)), 2), "unit": "ms", **common}
    yield {"figure": "stack_camera_fps_to_vision", "value":
           round(vision_frames / vision_s, 2) if vision_s > 0 else 0.0, "unit": "frames/s",
           "target": CAMERA_RATE, "frames": vision_frames, "missed": vision_missed,
           "over_s": round(vision_s, 1),
           "reader": "the daemon's vision, its whole run"}
    lateness = records["lateness_us"].astype(float) / 1000.0
    yield {"figure": "stack_loop_lateness_ms_p99",
           "value": round(float(np.percentile(lateness, 99)), 3),
           "unit": "ms", **common}
    yield {"figure": "stack_loop_lateness_ms_max", "value": round(float(lateness.max()), 3),
           "unit": "ms", **common}
    yield {"figure": "stack_loop_overruns", "value": int(after["overruns"] - before["overruns"]),
           "unit": "cycles", "target": 0, **common}
    for name in ("sim", "daemon", "vision"):
        yield {"figure": f"stack_cpu_pct_{name}", "value": round(100.0 * cpu[name] / wall, 1),
               "unit": "% of a core", "seconds": round(wall, 1)}
    if args.lockstep_seconds > 0:
        yield lockstep_batch(args.lockstep_seconds, camera=False)
        yield lockstep_batch(args.lockstep_seconds, camera=True)


def lockstep_batch(seconds: float, camera: bool) -> dict:
    """The physics body in lockstep, cycled as fast as the CPU allows for `seconds` of
    simulated time, with a camera reader connected or without: simulated time over wall time."""
    from darwind.sim import build_robot, config_from_options
    from darwind.ticker import CYCLE_S

    with tempfile.TemporaryDirectory(prefix="darwind-bench-lockstep-") as work:
        path = os.path.join(work, "camera.sock")
        robot = build_robot(config_from_options(
            {"power": ["on"], "ball": [BALL], "camera_socket": [path]}), start=0.0)
        reader = _Reader(path) if camera else None
        body, camera_server = robot.body, robot.camera
        if body is None or camera_server is None:
            raise RuntimeError("darwind bench stack: the simulated robot has no physics body or "
                               "no camera; is MuJoCo installed (the [sim] extra)?")
        try:
            for servo_id, servo in robot.servos.items():   # hold the pose it was put in
                servo.set("goal_position", body.servo_state(servo_id).position)
                servo.set("torque_enable", 1)
            if reader is not None:
                reader.start()
                _wait(lambda: camera_server.clients > 0, 10, "the reader")
            robot.advance(0.0, cycle=True)
            if reader is not None:
                _wait(lambda: bool(reader.frames), 30, "the first frame")
            rendered0 = camera_server.frames_rendered
            superseded0 = camera_server.frames_superseded
            steps = int(round(seconds / CYCLE_S))
            t0 = time.perf_counter()
            for k in range(1, steps + 1):
                robot.advance(k * CYCLE_S, cycle=True)
            wall = time.perf_counter() - t0
            rendered = camera_server.frames_rendered - rendered0
            superseded = camera_server.frames_superseded - superseded0
        finally:
            if reader is not None:
                reader.close()
            robot.close()
    return {"figure": f"lockstep_physics_rtf_camera_{'on' if camera else 'off'}",
            "value": round(seconds / wall, 2), "unit": "x", "simulated_s": seconds,
            "wall_s": round(wall, 2), "camera_frames_per_simulated_s": round(rendered / seconds, 1),
            "camera_frames_superseded": superseded,
            "note": "the body stepped cycle by cycle, no bus; with the camera on, frames are due "
                    "30 times per simulated second and the camera thread renders what it can"}
