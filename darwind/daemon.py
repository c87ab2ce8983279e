"""`darwind run`: start the robot, run the loop, keep it safe, stop cleanly.

Start-up (darwind.robot.bringup) checks every device before anything moves; the loop
(darwind.loop) then moves slowly to the standing posture and only then tells systemd READY=1.
Around the loop: the command socket (darwind.control), the vision process (darwind.vision), the
telemetry recorder and the serial capture, each feeding or reading the loop through
darwind.mailbox and the telemetry ring, never blocking it.

Exit codes: 0 after SIGTERM/SIGINT (walk stopped, robot crouched); 2 bad configuration or
command line; 3 start-up found the robot wrong (missing or unexpected devices); 1 an unexpected
error (the robot was put in its safe state first, when the bus allowed it).
"""

from __future__ import annotations

import argparse
import ctypes
import ctypes.util
import logging
import os
import signal
import sys
import threading
import time
import urllib.parse
from contextlib import ExitStack
from typing import Any

from darwind import __version__
from darwind.bus import Bus, BusError, PortGone, open_port
from darwind.config import ConfigError, DaemonConfig, load_config
from darwind.control.server import ControlServer, ServerError, socket_path
from darwind.loop import Loop
from darwind.mailbox import Inbox, Latest
from darwind.robot.body import BodyIO
from darwind.robot.bringup import StartupError, bring_up
from darwind.robot.calibration import CalibrationError, load_calibration
from darwind.robot.joints import JOINTS
from darwind.systemd_notify import Notifier
from darwind.telemetry.ring import TelemetryRing
from darwind.vision.spec import parse_source_spec

log = logging.getLogger("darwind")

SIM_URL = "dxlsim://darwind"  # named, so reopening the port reaches the same simulated robot
REOPEN_INTERVAL_S = 1.0
THREAD_STACK_BYTES = 512 * 1024  # the socket server, recorder and reader threads need little
EXIT_OK, EXIT_FAILURE, EXIT_CONFIG, EXIT_STARTUP = 0, 1, 2, 3
STOP_SIGNALS = {signal.SIGTERM, signal.SIGINT}
# The loop shares the interpreter lock with the socket server's, the recorder's and vision's
# threads; one holding it is asked to let go only after the switch interval, 5 ms by default:
# most of a cycle. 0.5 ms bounds what a burst of socket work (a full batch of bad requests, a
# calibration reload) makes a cycle late by: measured p99 lateness 3-4 ms -> 0.7 ms under such
# bursts, 0.09 -> 0.13 ms without.
GIL_SWITCH_INTERVAL_S = 0.0005


def sim_url(options: str, with_physics: bool = False) -> str:
    """The port of `--sim`: the built-in robot under one name (a reopened port finds it again,
    servos where they were, fault windows still on its clock), `--sim-options` as its query.

    `--physics` gives it the MuJoCo body (the [sim] extra). It is not the default yet: in that
    model the paper's gait with phase regulation on does not walk (README, "The physics-backed
    robot"), and a first run should show a robot that walks, not one that falls. One log line
    says which robot it is.
    """
    from darwind.sim import config_from_options, physics
    query = options.lstrip("?")
    if with_physics:
        if not physics.available():
            raise ValueError(f"--physics needs MuJoCo: {physics.INSTALL_HINT}")
        query = "&".join(filter(None, ("physics=on", query)))
    try:
        with_body = config_from_options(urllib.parse.parse_qs(query)).physics
    except ValueError:      # a bad option: opening the port reports it
        with_body = False
    if with_body:
        log.info("simulated robot: MuJoCo physics body")
    else:
        log.info("simulated robot: kinematic (answers like the hardware, no body); "
                 "--physics for the MuJoCo one")
    return f"{SIM_URL}?{query}" if query else SIM_URL


def enable_realtime(priority: int) -> None:
    """SCHED_FIFO and locked memory when the process may have them; one log line either way."""
    notes = []
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        notes.append(f"SCHED_FIFO priority {priority}")
    except (PermissionError, OSError) as exc:
        notes.append(f"no SCHED_FIFO ({exc.strerror or exc}; grant LimitRTPRIO or run the "
                     "systemd unit)")
    libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
    # Locked memory is resident memory: keep what threads reserve small before locking it.
    # glibc gives each thread a malloc arena of up to 64 MB and each thread an 8 MB stack;
    # with MCL_FUTURE every page of those would be faulted in and pinned.
    m_arena_max = -8
    libc.mallopt(m_arena_max, 2)
    threading.stack_size(THREAD_STACK_BYTES)
    # MCL_ONFAULT (Linux >= 4.4): pin each page once it is touched instead of faulting in
    # every page of every mapped library up front (numpy's BLAS alone is tens of MB).
    mcl_current, mcl_future, mcl_onfault = 1, 2, 4
    if libc.mlockall(mcl_current | mcl_future | mcl_onfault) == 0:
        notes.append("memory locked as touched")
    elif libc.mlockall(mcl_current | mcl_future) == 0:
        notes.append("memory locked")
    else:
        notes.append(f"memory not locked ({os.strerror(ctypes.get_errno())}; raise "
                     "LimitMEMLOCK)")
    log.info("real time: %s", ", ".join(notes))


class Daemon:
    """One run of the daemon: the port, the bus, the loop and what feeds it."""

    def __init__(self, args: argparse.Namespace, config: DaemonConfig, calibration: Any) -> None:
        self.args = args
        self.config = config
        self.calibration = calibration
        self.port_name = (sim_url(args.sim_options or "", args.physics) if args.sim
                          else args.port)
        self.inbox = Inbox()
        self.vision: Latest = Latest()
        self.ring = TelemetryRing()
        self.notifier = Notifier()
        self.stop = threading.Event()
        self.loop: Loop | None = None
        self.port: Any = None

    # ---- the port -----------------------------------------------------------------------------

    def open(self) -> Bus:
        """Open the port (capturing its traffic if asked) and wrap it in a Bus."""
        port = open_port(self.port_name)
        if self.args.capture:
            from darwind.bus.capture import CaptureWriter, CapturingPort
            self._capture = getattr(self, "_capture", None) or CaptureWriter(self.args.capture)
            port = CapturingPort(port, self._capture)
        self.port = port
        return Bus(port, latency=self.config.bus_latency_s)

    def close_port(self) -> None:
        if self.port is not None:
            try:
                self.port.close()
            except Exception as exc:  # an unplugged port may fail to close; it is gone anyway
                log.debug("closing the port: %s", exc)
            self.port = None

    def reopen(self) -> Bus | None:
        """After the port vanished: retry opening it until it is back or a stop is asked. The
        systemd watchdog is fed meanwhile: the daemon is waiting for the robot on purpose, and
        a restart would only wait for the same port."""
        self.notifier.status("port lost; reopening")
        while not self.stop.is_set():
            self.notifier.watchdog()
            try:
                return self.open()
            except (OSError, BusError, ValueError) as exc:
                log.warning("port %s not back yet (%s); retrying in %.0f s", self.port_name, exc,
                            REOPEN_INTERVAL_S)
                time.sleep(REOPEN_INTERVAL_S)  # not stop.wait(): see _on_signal
        return None

    # ---- start-up -----------------------------------------------------------------------------

    def reconnect(self) -> bool:
        """After the port vanished: reopen it and start the robot again, until that works or a
        stop is asked (False). The robot comes back standing idle, never walking; one that was
        in its safe state (fallen, estop, torque off) stays in it."""
        self.close_port()
        while True:
            bus = self.reopen()
            if bus is None:
                return False
            try:
                loop = self.start_robot(bus)
            except (StartupError, BusError) as err:
                log.error("port is back but the robot is not: %s", err)
                self.close_port()
                time.sleep(REOPEN_INTERVAL_S)  # not stop.wait(): see _on_signal
                continue
            log.info("port back; %s", "the robot stands up again and waits in mode idle"
                     if loop.mode == "starting" else "the robot stays in its safe state")
            return True

    def start_robot(self, bus: Bus) -> Loop:
        """Bring the robot up and return a loop that will move it slowly to standing (after a
        reconnect from the safe state: a loop that takes the safe state again)."""
        body = BodyIO(self.calibration, JOINTS, feet=True)
        devices, measured = bring_up(bus, body, boot_wait_s=self.config.boot_wait_s,
                                     p_gain=self.config.p_gain)
        loop = self.loop
        stay_safe = False
        if loop is None:
            loop = Loop(bus, body, self.config.loop_config, inbox=self.inbox, vision=self.vision,
                        ring=self.ring, notifier=self.notifier, on_ready=self._ready)
            loop.stop_requested = self.stop
        else:  # after a reconnect: same loop state and subscribers, fresh body and bus
            stay_safe = loop.mode == "safe"
            loop.bus, loop.body = bus, body
            loop.cpg.stop()
            loop.cpg.reset()
        loop.devices = devices
        loop.begin(measured, stay_safe)
        if loop.torque:               # not limp in the safe state
            goals, _ = body.encode(loop.targets)
            bus.send(goals)           # goal = where each servo is, before torque comes on
            loop._torque(True)
        return loop

    def _ready(self) -> None:
        self.notifier.ready("standing in the offset posture")  # the loop's STATUS= has the mode

    # ---- stopping -----------------------------------------------------------------------------

    def request_stop(self, why: str) -> None:
        """Begin the shutdown: STOPPING=1 to systemd now, then the loop stops walking, crouches
        and returns. From the signal handler and the --duration timer; again is a no-op."""
        if self.stop.is_set():
            return
        self.notifier.stopping(f"stopping ({why}): walk ramping down, then crouch")
        self.stop.set()

    def _on_signal(self, signum: int, _frame: Any) -> None:
        """SIGTERM/SIGINT. Python runs a handler again inside itself when another signal comes
        while it runs, and Event.set takes a lock: a second SIGTERM during the first one's set()
        deadlocked the daemon. So both signals wait while one is handled, and the later one finds
        the stop requested. (Nothing else on this thread may hold that Event's lock: no wait().)"""
        held = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
        try:
            self.request_stop(signal.Signals(signum).name)
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, held)

    # ---- running ------------------------------------------------------------------------------

    def run(self) -> int:
        with ExitStack() as stack:
            for signum in STOP_SIGNALS:
                stack.callback(signal.signal, signum, signal.signal(signum, self._on_signal))
            if not self.args.no_socket:
                try:  # before anything moves: a second daemon must not touch the robot
                    ControlServer.prepare(socket_path(self.args.socket))
                except ServerError as exc:
                    log.error("%s", exc)
                    return EXIT_CONFIG
            bus = self.open()
            stack.callback(self.close_port)
            try:
                self.loop = self.start_robot(bus)
            except StartupError as exc:
                log.error("%s", exc)
                self.notifier.status(f"start-up failed: {exc.problems[0]}")
                return EXIT_STARTUP
            if self.config.realtime_priority:
                enable_realtime(self.config.realtime_priority)
            sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
            self._start_services(stack)
            if self.args.duration:
                timer = threading.Timer(self.args.duration, self.request_stop,
                                        (f"--duration {self.args.duration:g} s",))
                timer.daemon = True
                timer.start()
            log.info("darwind %s running on %s at %.0f Hz", __version__, self.port_name,
                     self.config.loop.rate_hz)
            while True:
                try:
                    self.loop.run()
                    break
                except PortGone as exc:
                    log.error("port lost: %s; stopping the loop and reopening", exc)
                    self.loop._fault("port_lost", str(exc))  # until it stands again
                    if not self.reconnect():
                        break
            self.notifier.status("stopped: robot crouched")
            t = self.loop.ticker
            if t is not None:
                log.info("stopped after %d cycles, %d overruns", t.cycle, t.overruns)
        return EXIT_OK

    def _start_services(self, stack: ExitStack) -> None:
        """The recorder, the command socket and the vision process, as asked."""
        if self.args.record:
            from darwind.telemetry.recorder import Recorder
            recorder = Recorder(self.ring, self.args.record)
            recorder.start()
            stack.callback(recorder.stop)
        if getattr(self, "_capture", None) is not None:
            stack.callback(self._capture.close)
        if not self.args.no_socket:
            from darwind.control.service import start_control
            stack.enter_context(start_control(self))
        if parse_source_spec(self.args.camera).kind != "none":
            from darwind.vision.calibration import BallThresholds, opencv_controls
            from darwind.vision.process import VisionProcess
            vision = VisionProcess(self.args.camera, self.vision,
                                   thresholds=BallThresholds.from_settings(self.calibration.ball),
                                   controls=opencv_controls(self.calibration.camera))
            vision.start()
            stack.callback(vision.stop)
            self.loop.attach_camera(vision.set_gaze)


def _run(args: argparse.Namespace) -> int:
    if not args.sim and not args.port:
        print("darwind run: give --port PATH_OR_URL (e.g. /dev/ttyUSB0, /dev/cm730) or --sim "
              "for the built-in simulated robot", file=sys.stderr)
        return EXIT_CONFIG
    try:
        config = load_config(args.config)
        calibration = load_calibration(args.calibration)
        parse_source_spec(args.camera)  # a bad --camera fails here, before the robot moves
        if args.physics and not args.sim:
            raise ValueError("--physics goes with --sim (a real robot has its own physics)")
        daemon = Daemon(args, config, calibration)
    except (ConfigError, CalibrationError, ValueError) as exc:
        print(f"darwind run: {exc}", file=sys.stderr)
        return EXIT_CONFIG
    try:
        return daemon.run()
    except (OSError, BusError) as exc:
        log.error("%s: %s", daemon.port_name, exc)
        return EXIT_FAILURE
    except ServerError as exc:  # the socket was taken between the check and the bind
        log.error("%s", exc)
        return EXIT_CONFIG
    except Exception:
        log.exception("unexpected error; the robot was put in its safe state")
        return EXIT_FAILURE


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="run the daemon: start the robot and walk on command",
                       description=__doc__.split("\n\n")[0])
    where = p.add_mutually_exclusive_group()
    where.add_argument("--port", help="serial port or URL of the CM-730 (/dev/cm730, "
                       "/dev/ttyUSB0, a `darwind sim-bus` pty, dxlsim://...)")
    where.add_argument("--sim", action="store_true", help="run against the built-in simulated "
                       "robot (no hardware needed)")
    p.add_argument("--physics", action="store_true", help="with --sim: the MuJoCo-backed robot "
                   "(pip install -e '.[sim]')")
    p.add_argument("--sim-options", default="", metavar="QUERY",
                   help="options for --sim as a URL query, e.g. '?seed=1&drop=7:0.1' "
                   "(see `darwind sim-bus --help`)")
    p.add_argument("--config", help="daemon configuration YAML (default: built-in defaults)")
    p.add_argument("--calibration", help="per-robot calibration YAML, merged over "
                   "calibration/default.yaml")
    p.add_argument("--record", metavar="FILE", help="write telemetry to FILE (.npy)")
    p.add_argument("--capture", metavar="FILE", help="record the serial traffic to FILE")
    p.add_argument("--socket", help="command socket path (default $RUNTIME_DIRECTORY/"
                   "control.sock)")
    p.add_argument("--no-socket", action="store_true", help="do not open the command socket")
    p.add_argument("--camera", default="none", help="none, /dev/videoN, a video/image file, "
                   "or synthetic[:k=v,...] (e.g. synthetic:x=250,vx=-20: a ball moving left); "
                   "a camera that fails is reopened every second, and ball following stops "
                   "while it is gone")
    p.add_argument("--duration", type=float, help="stop by itself after this many seconds")
    p.set_defaults(func=_run)
