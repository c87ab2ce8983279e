"""``dxlsim://`` — a simulated DARwIn-OP behind a pyserial port, in process.

URL: ``dxlsim://[NAME][?option=value&...]``. The options are those of darwind.sim.config
(``seed``, ``power``, ``firmware``, ``drop``, ``corrupt``, ``delay_us``, ``delay``, ``errors``,
``vanish``, ``unplug``, ``fall``, ...), e.g. ``dxlsim://?seed=1&drop=7:0.5&errors=7:OVERLOAD``,
plus ``timing=real|instant``.

Which robot the port reaches, in this order: the ``robot=`` keyword argument (a SimulatedRobot
the caller built); the robot a caller in this process serves under NAME (`serve`, for the time
its block lasts); else one the port builds from the options when it is first opened, its own,
kept across closing and reopening that port object. A robot given or served is its owner's to
close, and ignores the URL's options (they are still checked): the daemon builds its simulated
robot, hands it to every port it reopens (so a reopened port finds it, servos where they were,
fault windows on its clock) and closes it at exit.

Open it with ``serial.serial_for_url("dxlsim://", baudrate=1000000, timeout=...)`` once
darwind.sim is imported (importing it registers the handler). The bus runs at the port's baud
rate and the robot's devices at 1 Mbps, so at pyserial's default 9,600 nothing answers, as on
the robot. Two keyword arguments reach the simulator: ``clock=`` (a callable returning seconds,
e.g. darwind.sim.ManualClock, for deterministic tests) and ``robot=``.

Timing: ``real`` (the default with the monotonic clock) delivers reply bytes when they reach the
host on the modelled link: the wire (request bytes, each device's return delay and turnaround,
reply bytes at 10 bits per byte), then the FTDI chip's USB packets and latency timer
(darwind.sim.usb, option ``usb_latency_ms``); ``read`` blocks on a condition variable until
then or until its timeout, never spinning.
``instant`` (the default with an injected clock) delivers replies as soon as they are written;
reads that find too little still wait out their timeout. Input bytes still on the wire are not
discarded by reset_input_buffer (as on a real port). Inter-byte timeouts and modem lines are not
modelled. When the ``unplug`` fault starts, every read and write raises SerialException and the
port stays dead until it is closed; opening fails while the port is unplugged.
"""

from __future__ import annotations

import contextlib
import errno
import itertools
import math
import threading
import time
import urllib.parse
from collections import deque
from dataclasses import dataclass
from typing import Any, Callable, Iterator

from serial.serialutil import PortNotOpenError, SerialBase, SerialException, to_bytes

from darwind.sim.build import build_robot
from darwind.sim.config import SimConfig, config_from_options
from darwind.sim.robot import Reply, SimulatedRobot
from darwind.sim.usb import LatencyTimer

SCHEME = "dxlsim"
_TIMINGS = ("real", "instant")
_served: dict[str, SimulatedRobot] = {}   # only while a caller's `serve` block lasts
_names = itertools.count(1)


@dataclass(frozen=True, slots=True)
class SimURL:
    """What a ``dxlsim://`` URL says: the NAME, the robot its options describe, the timing."""

    name: str
    config: SimConfig
    timing: str | None     # "real", "instant", or None: the clock decides


def parse_url(url: str) -> SimURL:
    """Read a ``dxlsim://[NAME][?options]`` URL; SerialException names what is wrong with it."""
    parts = urllib.parse.urlsplit(url)
    if parts.scheme.lower() != SCHEME:
        raise SerialException(f"expected a URL of the form {SCHEME}://[NAME][?options], "
                              f"got {url!r}")
    try:
        options = urllib.parse.parse_qs(parts.query, keep_blank_values=True,
                                        strict_parsing=bool(parts.query))
    except ValueError as exc:
        raise SerialException(f"{url!r}: malformed query string ({exc})") from None
    timing = None
    if "timing" in options:
        timing = options.pop("timing")[-1]
        if timing not in _TIMINGS:
            raise SerialException(f"{url!r}: timing must be one of {', '.join(_TIMINGS)}, "
                                  f"got {timing!r}")
    try:
        config = config_from_options(options)
    except ValueError as exc:
        raise SerialException(f"{url!r}: {exc}") from None
    return SimURL(parts.netloc + parts.path.strip("/"), config, timing)


def robot_for_url(url: str, start: float) -> SimulatedRobot:
    """A new robot as the URL's options describe it, its bus clock reading `start` now (the
    caller owns it); SerialException for a bad URL, as opening the port would raise."""
    return build_robot(parse_url(url).config, start=start)


@contextlib.contextmanager
def serve(robot: SimulatedRobot, name: str | None = None) -> Iterator[str]:
    """For the block: ``dxlsim://NAME`` ports opened in this process reach `robot` (the
    caller's, who closes it). Yields that URL; `name` defaults to a fresh one."""
    name = name if name is not None else f"served-{next(_names)}"
    if not name or name in _served:
        raise ValueError(f"cannot serve a simulated robot as {name!r}: "
                         + ("a name is needed" if not name else "that name is taken"))
    _served[name] = robot
    try:
        yield f"{SCHEME}://{name}"
    finally:
        del _served[name]


def served(url: str) -> SimulatedRobot | None:
    """The robot a caller serves under the URL's NAME (None when none is)."""
    name = parse_url(url).name
    return _served.get(name) if name else None


class Serial(SerialBase):
    """A pyserial port whose other end is a SimulatedRobot."""

    is_open: bool   # SerialBase's; pyserial ships no type information

    def __init__(self, *args: Any, clock: Callable[[], float] | None = None,
                 robot: SimulatedRobot | None = None, **kwargs: Any) -> None:
        self._clock = clock if clock is not None else time.monotonic
        self._injected_clock = clock is not None
        self._given_robot = robot
        self._robot: SimulatedRobot | None = robot
        self._own: tuple[str, SimulatedRobot] | None = None   # (URL, robot) the port built
        self._instant = self._injected_clock
        self._cond = threading.Condition()
        self._rx = bytearray()
        self._wire: deque[Reply] = deque()
        self._dead = False
        self._cancelled = False
        super().__init__(*args, **kwargs)

    @property
    def robot(self) -> SimulatedRobot:
        """The simulated robot on the other end (for tests: inspect it, change its faults)."""
        if self._robot is None:
            raise PortNotOpenError()
        return self._robot

    @property
    def latency_timer_ms(self) -> float:
        """The FTDI latency timer this port models (the robot's ``usb_latency_ms``)."""
        return self.robot.config.usb_latency_ms

    # --- opening ---------------------------------------------------------------------------

    def open(self) -> None:
        """Open the port: find the robot (given, served, or its own; see the module) and
        connect to it."""
        if self.is_open:
            raise SerialException("Port is already open.")
        if self._port is None:
            raise SerialException("Port must be configured before it can be used.")
        url = parse_url(self._port)     # a bad URL is reported at open, whoever owns the robot
        if url.timing is not None:
            self._instant = url.timing == "instant"
        now = self._clock()
        robot = self._given_robot or (_served.get(url.name) if url.name else None)
        if robot is None:
            if self._own is None or self._own[0] != self._port:
                self._own = (self._port, build_robot(url.config, start=now))
            robot = self._own[1]
        self._robot = robot
        if not self.robot.port_present(now):
            raise SerialException(errno.ENOENT, f"could not open port {self._port}: the "
                                  "simulated USB port is unplugged (fault injection)")
        self._dead = False
        self._usb = LatencyTimer(self.robot.config.usb_latency_ms * 1e-3, now)
        self.is_open = True
        self._reconfigure_port()
        with self._cond:
            self._rx.clear()
            self._wire.clear()

    def _reconfigure_port(self) -> None:
        """Apply the baud rate to the bus (other settings do not matter to the simulator)."""
        if not isinstance(self._baudrate, int) or self._baudrate <= 0:
            raise ValueError(f"invalid baudrate: {self._baudrate!r}")
        if self._robot is not None:
            self._robot.baudrate = self._baudrate

    def close(self) -> None:
        """Close the port; the robot keeps running (it is not the port's to close)."""
        with self._cond:
            self.is_open = False
            self._cond.notify_all()

    # --- data ------------------------------------------------------------------------------

    def _check(self) -> None:
        """Raise if the port is closed, or unplugged (which kills it until it is closed)."""
        if not self.is_open:
            raise PortNotOpenError()
        if self._dead or not self.robot.port_present(self._clock()):
            self._dead = True
            raise SerialException(errno.EIO, "device reports readiness to read but returned no "
                                  "data (the simulated USB port was unplugged)")

    def _release(self) -> float | None:
        """Move replies that have arrived into the input buffer; return when the next arrives."""
        now = self._clock()
        wire = self._wire
        while wire and wire[0].at <= now:
            self._rx += wire.popleft().data
        return wire[0].at if wire else None

    def _next_edge(self) -> float:
        robot = self.robot
        return robot.start + robot.faults.next_unplug_edge(self._clock() - robot.start)

    def write(self, data: bytes) -> int:
        """Put the bytes on the simulated bus; the replies they cause are scheduled."""
        self._check()
        data = to_bytes(data)
        with self._cond:
            robot = self.robot
            replies = robot.handle(data, self._clock())
            if self._instant:
                for reply in replies:
                    self._rx += reply.data
            else:
                self._wire.extend(self._usb.deliver(replies, robot.byte_time))
            self._cond.notify_all()
        return len(data)

    def read(self, size: int = 1) -> bytes:
        """Up to `size` bytes, waiting no longer than the timeout (None: until they come)."""
        self._check()
        timeout = self._timeout
        deadline = None if timeout is None else time.monotonic() + timeout
        with self._cond:
            self._cancelled = False
            while True:
                arrival = self._release()
                if len(self._rx) >= size or self._cancelled or not self.is_open:
                    break
                waits = [self._next_edge() - self._clock()]
                if arrival is not None and not self._injected_clock:
                    waits.append(arrival - self._clock())
                if deadline is not None:
                    left = deadline - time.monotonic()
                    if left <= 0:
                        break
                    waits.append(left)
                wait = min(waits)
                self._cond.wait(None if wait == math.inf else max(0.0, wait))
                self._check()
            data = bytes(self._rx[:size])
            del self._rx[:size]
        return data

    @property
    def in_waiting(self) -> int:
        """Bytes that have arrived and wait to be read."""
        self._check()
        with self._cond:
            self._release()
            return len(self._rx)

    @property
    def out_waiting(self) -> int:
        """Always 0: writes go onto the simulated bus at once."""
        self._check()
        return 0

    def reset_input_buffer(self) -> None:
        """Discard what has arrived (replies still on the wire arrive later)."""
        self._check()
        with self._cond:
            self._release()
            self._rx.clear()

    def reset_output_buffer(self) -> None:
        """Nothing to discard: writes never wait in an output buffer."""
        self._check()

    def cancel_read(self) -> None:
        """Make a blocking read return what it has now."""
        with self._cond:
            self._cancelled = True
            self._cond.notify_all()

    # The simulated link has no modem lines or break: these settings are accepted and ignored.
    def _update_rts_state(self) -> None:
        """No RTS line on the simulated bus."""

    def _update_dtr_state(self) -> None:
        """No DTR line on the simulated bus."""

    def _update_break_state(self) -> None:
        """No break condition on the simulated bus."""

    @property
    def cts(self) -> bool:
        """Always clear to send."""
        return True

    @property
    def dsr(self) -> bool:
        """Always ready."""
        return True

    @property
    def ri(self) -> bool:
        """No ring indicator."""
        return False

    @property
    def cd(self) -> bool:
        """Carrier always detected."""
        return True
