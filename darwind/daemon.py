"""`darwind run`: start the robot, run the loop, keep it safe, stop cleanly.

Start-up (darwind.startup) checks every device before anything moves; the loop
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
import shutil
import signal
import sys
import tempfile
import threading
import time
import urllib.parse
from contextlib import ExitStack
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable

from darwind import __version__
from darwind.bus import Bus, BusError, PortGone, open_port
from darwind.bus.port import port_latency_timer
from darwind.config import ConfigError, DaemonConfig, check_menu, load_config
from darwind.control.server import ControlServer, ServerError, socket_path
from darwind.loop import Loop
from darwind.mailbox import Inbox, Latest
from darwind.motion.library import load_motions, shipped_paths
from darwind.robot.body import BodyIO
from darwind.startup import StartupError, bring_up
from darwind.robot.calibration import CalibrationError, load_calibration
from darwind.robot.joints import JOINTS
from darwind.systemd_notify import Notifier
from darwind.telemetry.ring import TelemetryRing
from darwind.vision.spec import parse_source_spec

if TYPE_CHECKING:
    from darwind.sim import SimulatedRobot

log = logging.getLogger("darwind")

SIM_URL = "dxlsim://"         # the in-process simulated robot: the daemon builds and owns it
DEFAULT_BALL = (0.6, 0.1)     # m: the physics robot's ball, ahead and a little to the left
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


@dataclass(frozen=True, slots=True)
class SimChoice:
    """Which built-in robot `--sim` runs: its port URL, whether it has the MuJoCo body, and the
    socket its head camera is served on ("" when none is)."""

    url: str
    physics: bool
    camera_socket: str = ""


def sim_robot(options: str, robot: str = "auto", camera_dir: str | None = None) -> SimChoice:
    """The port of `--sim`: the built-in robot, `--sim-options` as its URL's query (the daemon
    builds the robot from it at the first open: Daemon.open).

    `robot` is "physics" (`--physics`: the MuJoCo body, an error without the [sim] extra),
    "kinematic" (`--kinematic`: the register-level robot, no body) or "auto": the MuJoCo body when
    MuJoCo is installed, unless the options say physics=off, else the kinematic robot with one
    log line saying why and how to get the other. The MuJoCo body comes with a ball
    (DEFAULT_BALL, unless the options place one) and, given `camera_dir`, its head camera
    served on a socket there for the daemon's vision (`--camera sim:PATH`). One log line says
    which robot it is.
    """
    from darwind.sim import config_from_options, physics
    query = options.lstrip("?")
    try:
        parsed = urllib.parse.parse_qs(query)
        config = config_from_options(parsed)
    except ValueError:      # a bad option: opening the port reports it
        parsed, config = {}, None
    asks_physics = config is not None and config.physics   # physics=on, slope, ball, camera
    if robot == "kinematic":
        if asks_physics:
            raise ValueError("--kinematic: --sim-options ask for the physics body (physics=on, "
                             "slope, ball or camera_socket); drop them or --kinematic")
        with_physics = False
    elif robot == "physics" or asks_physics:
        if not physics.available():
            raise ValueError(f"the physics robot needs MuJoCo (the [sim] extra): "
                             f"{physics.INSTALL_HINT}")
        with_physics = True
    elif "physics" in parsed:   # physics=off
        with_physics = False
    else:
        with_physics = physics.available()
        if not with_physics:
            log.warning("simulated robot: kinematic, because MuJoCo (the [sim] extra) is not "
                        "installed; %s gives --sim the physics body with its head camera and a "
                        "ball (--kinematic chooses the kinematic robot without this warning)",
                        physics.INSTALL_HINT)
    camera = ""
    if with_physics:
        defaults = ["physics=on"]
        if config is None or config.ball is None:
            defaults.append("ball={},{}".format(*DEFAULT_BALL))
        if config is not None and config.camera_socket:
            camera = config.camera_socket
        elif camera_dir is not None:
            camera = os.path.join(camera_dir, "camera.sock")
            defaults.append(f"camera_socket={camera}")
        query = "&".join(filter(None, (*defaults, query)))
        log.info("simulated robot: MuJoCo physics body%s", f", head camera on {camera}"
                 if camera else "")
    elif robot == "kinematic" or "physics" in parsed:   # else the warning above said it
        log.info("simulated robot: kinematic (answers like the hardware, no body)")
    return SimChoice(f"{SIM_URL}?{query}" if query else SIM_URL, with_physics, camera)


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

    def __init__(self, args: argparse.Namespace, config: DaemonConfig, calibration: Any, *,
                 clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], None] = time.sleep) -> None:
        """`clock` and `sleep` drive the loop's ticker (a simulated pair runs it in lockstep with
        an in-process simulator: darwind.experiments.rig)."""
        self.args = args
        self.clock, self.sleep = clock, sleep
        self.config = config
        self.calibration = calibration   # start-up's; the loop keeps the one in force
        # every motion file checked now: a bad one stops the daemon before anything moves
        self.motions = load_motions([*shipped_paths(), *config.motion.files]).motions
        check_menu(config, self.motions, args.config)   # a motion:NAME the buttons would play
        self.sim: SimChoice | None = None
        self._sim_dir: str | None = None
        self._simulated: SimulatedRobot | None = None   # the robot behind a dxlsim:// port
        self.camera = args.camera or "none"
        if args.sim:
            robot = "physics" if args.physics else "kinematic" if args.kinematic else "auto"
            # the in-process robot serves its camera to vision unless --camera says otherwise
            if args.camera is None and robot != "kinematic":
                self._sim_dir = tempfile.mkdtemp(prefix="darwind-sim-")
            try:
                self.sim = sim_robot(args.sim_options or "", robot, self._sim_dir)
            except ValueError:
                self._remove_sim_dir()
                raise
            if self.sim.camera_socket and args.camera is None:
                self.camera = f"sim:{self.sim.camera_socket}"
            if not self.sim.camera_socket:
                self._remove_sim_dir()
        self.port_name = self.sim.url if self.sim is not None else args.port
        self.inbox = Inbox()
        self.vision: Latest = Latest()
        self.ring = TelemetryRing()
        self.notifier = Notifier()
        self.stop = threading.Event()
        self.loop: Loop | None = None
        self.port: Any = None
        self._told_timing = False

    def _remove_sim_dir(self) -> None:
        if self._sim_dir is not None:
            shutil.rmtree(self._sim_dir, ignore_errors=True)
            self._sim_dir = None

    def close_sim(self) -> None:
        """At exit: release the in-process simulated robot the daemon built (its camera socket)
        and its directory."""
        if self._simulated is not None:
            self._simulated.close()
            self._simulated = None
        self._remove_sim_dir()

    def _sim_robot(self) -> SimulatedRobot | None:
        """The robot behind a dxlsim:// port (`--sim`, or `--port dxlsim://...`; None for any
        other port): the one a caller in this process serves under the URL's name, else the
        daemon's own, built at the first open and handed to every reopened port, so that it
        finds the same robot (servos where they were, fault windows still on its clock)."""
        if not self.port_name.startswith(SIM_URL):
            return None
        from darwind.sim import robot_for_url, served
        robot = served(self.port_name)
        if robot is None:
            if self._simulated is None:
                self._simulated = robot_for_url(self.port_name, start=self.clock())
            robot = self._simulated
        return robot

    # ---- the port -----------------------------------------------------------------------------

    def open(self, **port_options: Any) -> Bus:
        """Open the port (capturing its traffic if asked) and wrap it in a Bus; `port_options`
        go to the port (a dxlsim:// port's clock= and robot=; without a robot given here, a
        dxlsim:// port gets the daemon's: _sim_robot)."""
        if "robot" not in port_options:
            robot = self._sim_robot()
            if robot is not None:
                port_options["robot"] = robot
        port = open_port(self.port_name, **port_options)
        if self.args.capture:
            from darwind.bus.capture import CaptureWriter, CapturingPort
            self._capture = getattr(self, "_capture", None) or CaptureWriter(self.args.capture)
            port = CapturingPort(port, self._capture)
        self.port = port
        timer = port_latency_timer(port, self.port_name)
        margin = self.config.reply_margin_s(timer)
        if not self._told_timing:        # once, not at every reopen
            self._told_timing = True
            log.info("bus: reply deadlines are the wire time + %.0f µs a reply + %.1f ms (FTDI "
                     "latency timer %s)", self.config.device_delay_s * 1e6, margin * 1e3,
                     "unknown, taken as 1 ms" if timer is None else f"{timer:g} ms")
        return Bus(port, latency=margin, return_delay=self.config.device_delay_s)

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
        loop = self.loop
        # after a reconnect, the calibration in force (a calibration.reload's, perhaps)
        calibration = self.calibration if loop is None else loop.calibration
        body = BodyIO(calibration, JOINTS, feet=self.config.feet != "off")
        devices, measured = bring_up(bus, body, boot_wait_s=self.config.boot_wait_s,
                                     servos=self.config.servo_setup, feet=self.config.feet)
        stay_safe = False
        if loop is None:
            loop = Loop(bus, body, self.config.loop_config, inbox=self.inbox, vision=self.vision,
                        ring=self.ring, notifier=self.notifier, on_ready=self._ready,
                        clock=self.clock, sleep=self.sleep, motions=self.motions)
            loop.stop_requested = self.stop
        else:  # after a reconnect: same loop state and subscribers, fresh body and bus
            stay_safe = loop.mode == "safe"
            loop.reattach(bus, body)
        loop.devices = devices        # their firmware's gain addresses, for a motion's gains
        loop.begin(measured, stay_safe)
        loop.engage()                 # goal = where each servo is, then torque on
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
            stack.callback(self.close_sim)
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
            self._start_services(stack, self.loop)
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
                    self.loop.port_lost(str(exc))  # until it stands again
                    if not self.reconnect():
                        break
            self.notifier.status("stopped: robot crouched")
            t = self.loop.ticker
            if t is not None:
                log.info("stopped after %d cycles, %d overruns", t.cycle, t.overruns)
        return EXIT_OK

    def _start_services(self, stack: ExitStack, loop: Loop) -> None:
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
        if parse_source_spec(self.camera).kind != "none":
            from darwind.vision.calibration import BallThresholds, opencv_controls
            from darwind.vision.process import VisionProcess
            log.info("vision: camera %s", self.camera)
            vision = VisionProcess(self.camera, self.vision,
                                   thresholds=BallThresholds.from_settings(self.calibration.ball),
                                   controls=opencv_controls(self.calibration.camera))
            vision.start()
            stack.callback(vision.stop)
            loop.attach_camera(vision.set_gaze)


def _run(args: argparse.Namespace) -> int:
    if not args.sim and not args.port:
        print("darwind run: give --port PATH_OR_URL (e.g. /dev/ttyUSB0, /dev/cm730) or --sim "
              "for the built-in simulated robot", file=sys.stderr)
        return EXIT_CONFIG
    try:
        config = load_config(args.config)
        config.loop_config   # the behaviours' own checks (ball following's ranges) fail here
        calibration = load_calibration(args.calibration)
        parse_source_spec(args.camera or "none")  # a bad --camera fails here, before anything moves
        if args.physics and not args.sim:
            raise ValueError("--physics goes with --sim (a real robot has its own physics)")
        if args.kinematic and not args.sim:
            raise ValueError("--kinematic goes with --sim (it chooses the simulated robot)")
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
                       "robot (no hardware needed): the MuJoCo physics body with its head camera "
                       "feeding vision and a ball in the scene when the [sim] extra is installed, "
                       "else (with a warning) the kinematic robot")
    body = p.add_mutually_exclusive_group()
    body.add_argument("--physics", action="store_true", help="with --sim: insist on the MuJoCo "
                      "body (an error without pip install -e '.[sim]')")
    body.add_argument("--kinematic", action="store_true", help="with --sim: the kinematic robot "
                      "(register-level devices, feet loaded by a model of the legs, no body, no "
                      "camera); what the fault and socket tests run")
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
    p.add_argument("--camera", help="none, /dev/videoN, a video/image file, "
                   "synthetic[:k=v,...] (e.g. synthetic:x=250,vx=-20: a ball moving left), or "
                   "sim:PATH (the head camera `darwind sim-bus --physics` serves on PATH); "
                   "default none, and with --sim on the physics body its own head camera; "
                   "a camera that fails is reopened every second, and ball following stops "
                   "while it is gone")
    p.add_argument("--duration", type=float, help="stop by itself after this many seconds")
    p.set_defaults(func=_run)
