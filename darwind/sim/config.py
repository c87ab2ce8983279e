"""What the simulated robot is and which faults it injects: dataclasses, and one option grammar.

The same options configure the robot from Python (`SimConfig`, `Faults`), from a pyserial URL's
query string (``dxlsim://?seed=1&drop=7:0.5``) and from ``darwind sim-bus`` (``--drop 7:0.5``):
`OPTIONS` is the one table of names, syntax and help, and `apply_option` the one parser. A
bounded number in an option is a darwind.settings key, checked and worded as every other
setting's; the defaults the help states are SimConfig's own.

Per-device options name a device by its robot ID (servos 1-20, FSR 111/112, CM-730 200) or ``*``
for every device; the ID is the device's place on the robot, so a fault follows the physical
device even if its ID register is rewritten. Times in windows are seconds of simulated time since
the robot was created (``vanish=9@1.5-3`` = gone from 1.5 s to 3 s; ``vanish=9`` = gone for good).
Several values go in one option separated by commas, or by repeating the option.
``fall=forward@2.5`` tips the whole robot over from 2.5 s: the CM-730's accelerometer and gyro
read the trunk rotating onto its front (or back, or side) over FALL_S. ``press=START@3`` presses
a button of the CM-730 for a tap (PRESS_S) at 3 s, ``press=START@3-5.5`` holds it from 3 s to
5.5 s; ``voltage_ramp=9.8@10-20`` lets the supply sag from what it is at 10 s to 9.8 V at 20 s
(a battery running down), where it stays.

Why one file of ~600 lines: it is one grammar, the records it fills (about 130 lines) and its
~40 options, each a one-line parser named next to its help in `OPTIONS`; the records and their
options change together, an option at a time.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, field
from typing import Callable, Iterable, Mapping, TypeVar

from darwind.robot.joints import SERVO_IDS
from darwind.settings.keys import Key, Refused, suggest
from protocol.errors import StatusError
from protocol.tables.cm730 import BUTTONS, CM730
from protocol.tables.fsr import FSR
from protocol.tables.mx28 import MX28

ALL = -1  # per-device maps: the entry for every device ("*")
FALL_DIRECTIONS = ("forward", "backward", "sideways")
FALL_S = 0.3  # from upright to lying: a 30 cm robot tipping over its foot edge
PHYSICS_CLOCKS = ("lockstep", "wall")
PRESS_S = 0.2  # a press without an end: a tap, longer than any debounce, far from a long press
# A device's own time from the end of an instruction to the start of its status packet, with
# Return Delay Time 0: measured 18-24 µs on an AX-12 (docs/hardware.md, "Bus timing"); the
# MX-28's, the FSR board's and the CM-730's are not published, so the AX-12's READ figure.
DEFAULT_TURNAROUND_US = 22.0
DEFAULT_USB_LATENCY_MS = 1.0   # the FTDI latency timer with darwind's udev rule
DEFAULT_RX_IDLE_MS = 10.0      # silence after which an instruction still incomplete is dropped


@dataclass(slots=True)
class Rate:
    """How often a per-reply fault fires: with a probability per reply, or on every Nth reply."""

    probability: float = 0.0
    every: int = 0

    def fires(self, count: int, rng: random.Random) -> bool:
        """Whether the fault hits the `count`-th reply (1-based) of its device."""
        if self.every:
            return count % self.every == 0
        return rng.random() < self.probability


@dataclass(slots=True)
class Window:
    """A span of simulated time [start, end) in seconds since the robot was created."""

    start: float = 0.0
    end: float = math.inf

    def __contains__(self, t: float) -> bool:
        return self.start <= t < self.end


@dataclass(slots=True)
class Fall:
    """The trunk tipping over from `at` seconds: onto its front, its back or its right side.

    The angle from upright grows as (pi/2) * s^2 over FALL_S (s = elapsed / FALL_S): slow at
    first, fastest at impact, as a body tipping about its foot edge; then it lies still. It is
    a kinematic stand-in, not dynamics: no impact spike, no bounce.
    """

    direction: str
    at: float = 0.0

    def tilt(self, t: float) -> tuple[float, float]:
        """(angle from upright in rad, its rate in rad/s) at `t` seconds after the robot started."""
        s = (t - self.at) / FALL_S
        if s <= 0.0:
            return 0.0, 0.0
        if s >= 1.0:
            return math.pi / 2, 0.0
        return math.pi / 2 * s * s, math.pi * s / FALL_S


@dataclass(slots=True)
class Press:
    """A CM-730 button (its register bit) held down during `window`."""

    bit: int
    window: Window


@dataclass(slots=True)
class Ramp:
    """The supply moving linearly, from what it is at `start`, to `volts` at `end` (seconds
    since the robot was created); it stays there after."""

    volts: float
    start: float
    end: float


@dataclass(slots=True)
class Faults:
    """Fault injection, by device (robot ID or ALL), and the scripted world around the robot (a
    finger on a button, a battery running down); mutable while the robot runs."""

    drop: dict[int, Rate] = field(default_factory=dict)       # reply not sent
    corrupt: dict[int, Rate] = field(default_factory=dict)    # one reply byte flipped
    delay_us: float = 0.0                                     # before every reply
    delay: dict[int, float] = field(default_factory=dict)     # extra µs before this device's
    errors: dict[int, int] = field(default_factory=dict)      # status bits raised (StatusError)
    vanish: dict[int, list[Window]] = field(default_factory=dict)  # off the bus
    unplug: list[Window] = field(default_factory=list)        # the whole port gone (USB unplug)
    fall: Fall | None = None                                  # the robot tips over
    presses: list[Press] = field(default_factory=list)        # the CM-730's buttons
    voltage_ramps: list[Ramp] = field(default_factory=list)   # the supply sags (in start order)

    def buttons(self, t: float) -> int:
        """The CM-730's button register at `t` seconds after the robot started."""
        bits = 0
        for press in self.presses:
            if t in press.window:
                bits |= press.bit
        return bits

    def supply(self, volts: float, t: float) -> float:
        """The supply at `t` seconds after the robot started, `volts` before any ramp."""
        for ramp in self.voltage_ramps:
            if t <= ramp.start:
                break
            share = 1.0 if t >= ramp.end else (t - ramp.start) / (ramp.end - ramp.start)
            volts += (ramp.volts - volts) * share
        return volts

    def vanished(self, robot_id: int, t: float) -> bool:
        """Whether the device is off the bus at `t` seconds after the robot started."""
        return any(t in w for key in (robot_id, ALL) for w in self.vanish.get(key, ()))

    def unplugged(self, t: float) -> bool:
        """Whether the port is gone at `t` seconds after the robot started."""
        return any(t in w for w in self.unplug)

    def next_unplug_edge(self, t: float) -> float:
        """The first window start or end after `t` (inf if none), so a server can wake for it."""
        edges = [e for w in self.unplug for e in (w.start, w.end) if e > t]
        return min(edges, default=math.inf)

    def error_bits(self, robot_id: int) -> int:
        """Injected status bits for the device."""
        return self.errors.get(robot_id, 0) | self.errors.get(ALL, 0)

    def delay_s(self, robot_id: int) -> float:
        """Injected delay before the device's reply, in seconds."""
        return (self.delay_us + self.delay.get(robot_id, 0.0) + self.delay.get(ALL, 0.0)) * 1e-6


@dataclass(slots=True)
class SimConfig:
    """The simulated DARwIn-OP: its devices' settings, its noise, and its faults."""

    seed: int = 0
    power: bool = False          # start with CM-730 DXL power on and the servos booted
    firmware: dict[int, int] = field(default_factory=dict)  # servo ID -> MX-28 firmware (30)
    voltage: float = 12.0        # supply, V (the servos and boards all see it)
    imu_noise: float = 1.0       # standard deviation of gyro and accel readings, counts
    fsr_noise: float = 20.0      # standard deviation of each FSR cell, mN
    boot_s: float = 0.15         # from DXL power on until servos and FSRs answer
    faults: Faults = field(default_factory=Faults)
    physics: bool = False        # a MuJoCo body behind the devices (the [sim] extra)
    slope_deg: float = 0.0       # physics scene: the floor rises this much ahead of the robot
    ball: tuple[float, float] | None = None   # physics scene: a ball at (x, y) m
    physics_clock: str = "lockstep"           # or "wall": the body also moves between requests
    camera_socket: str = ""      # physics: serve the head camera on this Unix socket ("": no)
    usb_latency_ms: float = DEFAULT_USB_LATENCY_MS   # FTDI latency timer; 0: no USB delay
    rx_idle_ms: float = DEFAULT_RX_IDLE_MS   # an incomplete instruction is dropped after this
    feet: tuple[str, ...] = ("right", "left")   # the foot boards fitted
    fsr_id: dict[str, int] = field(default_factory=dict)    # side -> ID register (112 / 111)
    fsr_baud: dict[str, int] = field(default_factory=dict)  # side -> bit rate (1 Mbps)
    # registers a previous program left set: (robot ID or ALL, register name, raw value)
    leftover: list[tuple[int, str, int]] = field(default_factory=list)
    turnaround_us: dict[int, float] = field(default_factory=dict)  # ID (or ALL) -> µs

    def turnaround_s(self, robot_id: int) -> float:
        """A device's turnaround before its status packet, in seconds."""
        table = self.turnaround_us
        return table.get(robot_id, table.get(ALL, DEFAULT_TURNAROUND_US)) * 1e-6


# --- parsing -------------------------------------------------------------------------------

_DEFAULT = SimConfig()   # what an option left out leaves, as the help says it
N = TypeVar("N", int, float)

# The bounded numbers an option's value holds: each named as its messages name it.
PROBABILITY = Key("probability", float, 0.0, 1.0)
LATENCY_TIMER = Key("latency timer", float, 0.0, 255.0, "ms", doc="the FT232R's range")
RX_IDLE = Key("receive idle time", float, 0.1, 60_000.0, "ms")
TURNAROUND = Key("turnaround", float, 0.0, 10_000.0, "µs")
BOARD_ID = Key("ID", int, 0, 253)
BIT_RATE = Key("bit rate", int, 9600, 1_000_000)
FIRMWARE = Key("firmware", int, 0, 255, doc="the one-byte register")
SUPPLY = Key("voltage", float, 0.0, 25.0, "V")


def _bounded(key: Key, value: N) -> N:
    """`value` if `key` takes it, else a ValueError naming the key, the value and its range."""
    try:
        return key.check(value)
    except Refused:
        unit = f" {key.unit}" if key.unit else ""
        why = f" ({key.doc})" if key.doc else ""
        raise ValueError(f"{key.name} {_plain(value)}{unit} is outside "
                         f"{_plain(key.min)}..{_plain(key.max)}{why}") from None


def _plain(number: float | None) -> str:
    return f"{number:g}" if isinstance(number, float) else str(number)


def _device(text: str) -> int:
    text = text.strip()
    if text == "*":
        return ALL
    value = int(text, 0)
    if not 0 <= value <= 253:
        raise ValueError(f"device ID {value} is out of range 0..253 (or * for every device)")
    return value


def _split(text: str, what: str) -> tuple[str, str]:
    key, sep, value = text.partition(":")
    if not sep or not value:
        raise ValueError(f"expected ID:{what}, got {text!r}")
    return key, value


def _rate(text: str) -> Rate:
    if text.startswith("1/"):
        every = int(text[2:])
        if every < 1:
            raise ValueError(f"every-Nth rate needs N >= 1, got {text!r}")
        return Rate(every=every)
    return Rate(probability=_bounded(PROBABILITY, float(text)))


def _window(text: str) -> Window:
    start, sep, end = text.partition("-")
    window = Window(float(start) if start else 0.0, float(end) if sep and end else math.inf)
    if window.end <= window.start:
        raise ValueError(f"window {text!r} ends before it starts")
    return window


def _bits(text: str) -> int:
    bits = 0
    for word in text.replace("+", "|").replace(" ", "|").split("|"):
        if not word:
            continue
        if word[0].isdigit():
            bits |= int(word, 0)
            continue
        try:
            bits |= StatusError[word.upper()]
        except KeyError:
            raise ValueError(f"unknown status bit {word!r}; known: "
                             f"{', '.join(str(b.name) for b in StatusError)}") from None
    if not 0 < bits < 0x80:
        raise ValueError(f"status bits {text!r} must set some of bits 0..6")
    return bits


def _on_off(text: str) -> bool:
    word = text.strip().lower()
    if word in ("1", "on", "yes", "true"):
        return True
    if word in ("0", "off", "no", "false"):
        return False
    raise ValueError(f"expected on or off, got {text!r}")


def _set_drop(c: SimConfig, v: str) -> None:
    key, rate = _split(v, "RATE")
    c.faults.drop[_device(key)] = _rate(rate)


def _set_corrupt(c: SimConfig, v: str) -> None:
    key, rate = _split(v, "RATE")
    c.faults.corrupt[_device(key)] = _rate(rate)


def _set_delay(c: SimConfig, v: str) -> None:
    key, us = _split(v, "US")
    c.faults.delay[_device(key)] = float(us)


def _set_delay_us(c: SimConfig, v: str) -> None:
    c.faults.delay_us = float(v)


def _set_errors(c: SimConfig, v: str) -> None:
    key, bits = _split(v, "BITS")
    c.faults.errors[_device(key)] = _bits(bits)


def _set_vanish(c: SimConfig, v: str) -> None:
    key, _, span = v.partition("@")
    c.faults.vanish.setdefault(_device(key), []).append(_window(span))


def _set_unplug(c: SimConfig, v: str) -> None:
    c.faults.unplug.append(_window(v))


def _set_fall(c: SimConfig, v: str) -> None:
    direction, _, at = v.partition("@")
    direction = direction.strip().lower()
    if direction not in FALL_DIRECTIONS:
        raise ValueError(f"fall direction {direction!r} is not one of {', '.join(FALL_DIRECTIONS)}")
    start = float(at) if at else 0.0
    if start < 0.0:
        raise ValueError(f"fall time {start} is before the robot started")
    c.faults.fall = Fall(direction, start)


def _set_press(c: SimConfig, v: str) -> None:
    name, sep, span = v.partition("@")
    bit = BUTTONS.get(name.strip().upper())
    if bit is None or not sep:
        raise ValueError(f"expected BUTTON@T or BUTTON@T0-T1 with BUTTON one of "
                         f"{', '.join(BUTTONS)}, got {v!r}")
    window = _window(span)
    if "-" not in span:
        window.end = window.start + PRESS_S
    c.faults.presses.append(Press(bit, window))


def _set_voltage_ramp(c: SimConfig, v: str) -> None:
    volts, sep, span = v.partition("@")
    if not sep:
        raise ValueError(f"expected V@T0-T1 (or V@T, a step at T), got {v!r}")
    start, dash, end = span.partition("-")
    ramp = Ramp(_bounded(SUPPLY, float(volts)), float(start),
                float(end) if dash else float(start))
    if ramp.end < ramp.start:
        raise ValueError(f"ramp {span!r} ends before it starts")
    ramps = c.faults.voltage_ramps
    ramps.append(ramp)
    ramps.sort(key=lambda r: r.start)


def _set_usb_latency(c: SimConfig, v: str) -> None:
    c.usb_latency_ms = _bounded(LATENCY_TIMER, float(v))


def _set_rx_idle(c: SimConfig, v: str) -> None:
    c.rx_idle_ms = _bounded(RX_IDLE, float(v))


def _set_turnaround(c: SimConfig, v: str) -> None:
    key, us = _split(v, "US")
    c.turnaround_us[_device(key)] = _bounded(TURNAROUND, float(us))


_FEET = {"both": ("right", "left"), "none": (), "left": ("left",), "right": ("right",)}
_FEET_NAME = {feet: name for name, feet in _FEET.items()}
_SIDES = ("left", "right")
_ON_OFF = {True: "on", False: "off"}


def _set_feet(c: SimConfig, v: str) -> None:
    word = v.strip().lower()
    if word not in _FEET:
        raise ValueError(f"feet {v!r} is not one of {', '.join(_FEET)}")
    c.feet = _FEET[word]


def _side(text: str) -> str:
    side = text.strip().lower()
    if side not in _SIDES:
        raise ValueError(f"side {text!r} is not left or right")
    return side


def _set_fsr_id(c: SimConfig, v: str) -> None:
    key, value = _split(v, "ID")
    c.fsr_id[_side(key)] = _bounded(BOARD_ID, int(value, 0))


def _set_fsr_baud(c: SimConfig, v: str) -> None:
    key, value = _split(v, "BPS")
    c.fsr_baud[_side(key)] = _bounded(BIT_RATE, int(value, 0))


def _set_leftover(c: SimConfig, v: str) -> None:
    key, setting = _split(v, "NAME=VALUE")
    name, sep, value = setting.partition("=")
    if not sep or not name.strip() or not value.strip():
        raise ValueError(f"expected ID:NAME=VALUE, got {v!r}")
    name, number = name.strip(), int(value, 0)
    tables = [t for t in (MX28, CM730, FSR) if name in t]
    if not tables:
        raise ValueError(f"no device has a register {name!r}")
    reg = tables[0][name]
    if not reg.min <= number <= reg.limit:
        raise ValueError(f"{name}={number} is outside {reg.min}..{reg.limit}")
    c.leftover.append((_device(key), name, number))


def _set_firmware(c: SimConfig, v: str) -> None:
    key, fw = _split(v, "FW")
    servo = _device(key)
    version = _bounded(FIRMWARE, int(fw, 0))
    servos = SERVO_IDS if servo == ALL else (servo,)
    for s in servos:
        if s not in SERVO_IDS:
            raise ValueError(f"firmware applies to servos 1..20, not {s}")
        c.firmware[s] = version


def _set_seed(c: SimConfig, v: str) -> None:
    c.seed = int(v, 0)


def _set_power(c: SimConfig, v: str) -> None:
    c.power = _on_off(v)


def _set_voltage(c: SimConfig, v: str) -> None:
    c.voltage = float(v)


def _set_imu_noise(c: SimConfig, v: str) -> None:
    c.imu_noise = float(v)


def _set_fsr_noise(c: SimConfig, v: str) -> None:
    c.fsr_noise = float(v)


def _set_boot_ms(c: SimConfig, v: str) -> None:
    c.boot_s = float(v) * 1e-3


def _set_physics(c: SimConfig, v: str) -> None:
    c.physics = _on_off(v)


def _set_slope(c: SimConfig, v: str) -> None:
    c.slope_deg = float(v)
    c.physics = True


def _set_ball(c: SimConfig, v: str) -> None:
    x, sep, y = v.partition(",")
    if not sep:
        raise ValueError(f"expected X,Y in metres, got {v!r}")
    c.ball = (float(x), float(y))
    c.physics = True


def _set_camera_socket(c: SimConfig, v: str) -> None:
    path = v.strip()
    if path.lower() == "off":
        c.camera_socket = ""
        return
    if not path:
        raise ValueError("expected a socket path (or off)")
    c.camera_socket = path
    c.physics = True


def _set_physics_clock(c: SimConfig, v: str) -> None:
    clock = v.strip().lower()
    if clock not in PHYSICS_CLOCKS:
        raise ValueError(f"physics clock {v!r} is not one of {', '.join(PHYSICS_CLOCKS)}")
    c.physics_clock = clock


@dataclass(frozen=True, slots=True)
class Option:
    """One configuration option: URL key / CLI flag name, value syntax, help, and its setter."""

    name: str
    metavar: str
    help: str
    apply: Callable[[SimConfig, str], None]
    fault: bool = True  # listed among the fault options in --help
    split: bool = True  # a comma separates values (False: the value itself holds commas)
    const: str | None = None  # the value of the bare CLI flag (`--physics`), None: one is needed


OPTIONS: tuple[Option, ...] = (
    Option("seed", "N", "seed of every random choice (noise, probabilistic faults); default "
           f"{_DEFAULT.seed}", _set_seed, fault=False),
    Option("power", "on|off", "start with CM-730 DXL power on and the servos booted, as if a "
           f"previous run left it on; default {_ON_OFF[_DEFAULT.power]} (a cold robot: write "
           "CM-730 addr 24 = 1 first)", _set_power, fault=False),
    Option("firmware", "ID:FW", "MX-28 firmware of a servo (default "
           f"{MX28['firmware_version'].default}); 29 puts P at 26 and D at 28; below 27 (too old "
           "for darwind) the servo still works, with fw 27's registers", _set_firmware,
           fault=False),
    Option("voltage", "V", f"supply voltage seen by every device; default {_DEFAULT.voltage:g}",
           _set_voltage, fault=False),
    Option("imu_noise", "COUNTS", "std. deviation of gyro/accel readings; default "
           f"{_DEFAULT.imu_noise:g}", _set_imu_noise, fault=False),
    Option("fsr_noise", "MN", "std. deviation of each FSR cell in mN; default "
           f"{_DEFAULT.fsr_noise:g}", _set_fsr_noise, fault=False),
    Option("boot_ms", "MS", "servo/FSR boot time after DXL power on; default "
           f"{_DEFAULT.boot_s * 1e3:g}", _set_boot_ms, fault=False),
    Option("usb_latency_ms", "MS", "the FTDI latency timer between the CM-730 and the host: "
           "bytes reach the host in 62-byte USB packets or when the timer expires; default "
           f"{_DEFAULT.usb_latency_ms:g} (darwind's udev rule), 16 is the kernel's default, 0 "
           "hands every byte over as it leaves the bus", _set_usb_latency, fault=False),
    Option("rx_idle_ms", "MS", "silence after which an instruction still incomplete is "
           f"dropped, its bytes discarded; default {_DEFAULT.rx_idle_ms:g}. A host that writes "
           "one request in pieces far apart in this process's time needs more: an emulated "
           "machine, whose 1 ms USB frames take tens of ms here", _set_rx_idle, fault=False),
    Option("turnaround", "ID:US", "a device's time from the end of an instruction to its "
           f"status packet, on top of its Return Delay Time; default {DEFAULT_TURNAROUND_US:g} "
           "µs for every device (* for all)", _set_turnaround, fault=False),
    Option("feet", "|".join(_FEET), "which foot pressure boards are fitted (they are an option "
           f"on the DARwIn-OP); default {_FEET_NAME[_DEFAULT.feet]}", _set_feet, fault=False),
    Option("fsr_id", "SIDE:ID", "a foot board's ID register, e.g. left:100 (a new board's "
           "factory ID); default left 112, right 111", _set_fsr_id, fault=False),
    Option("fsr_baud", "SIDE:BPS", "a foot board's bit rate, e.g. left:57600 (a new board's "
           "factory rate); default 1000000", _set_fsr_baud, fault=False),
    Option("leftover", "ID:NAME=VALUE", "a register a previous program left set, e.g. "
           "*:moving_speed=40 (a slow start-up tutorial) or 7:torque_limit=0 (an alarm "
           "shutdown); NAME as in protocol/tables; RAM registers last only with power on",
           _set_leftover, fault=False),
    Option("drop", "ID:RATE", "drop the device's replies: RATE is a probability (0.5) or 1/N "
           "for every Nth reply; a dropped bulk-read reply stalls the devices after it",
           _set_drop),
    Option("corrupt", "ID:RATE", "flip one byte of the device's replies (RATE as for drop); "
           "the bus saw it intact, so a bulk-read chain goes on", _set_corrupt),
    Option("delay_us", "US", "extra delay before every reply, in microseconds", _set_delay_us),
    Option("delay", "ID:US", "extra delay before this device's replies, in microseconds",
           _set_delay),
    Option("errors", "ID:BITS", "raise status bits on a device, e.g. 7:OVERLOAD or "
           "7:OVERLOAD|OVERHEATING or 7:0x20 (alarm shutdown cuts the servo's torque)",
           _set_errors),
    Option("vanish", "ID[@T0[-T1]]", "take a device off the bus (it neither hears nor answers) "
           "from T0 to T1 seconds of sim time; no window = for good", _set_vanish),
    Option("unplug", "T0[-T1]", "the whole port vanishes from T0 to T1 seconds (reads and writes "
           "fail like a USB unplug; reopen once it is back)", _set_unplug),
    Option("fall", "DIR[@T]", f"the robot falls over from T seconds (default 0), DIR one of "
           f"{', '.join(FALL_DIRECTIONS)} (sideways: onto its right side): the CM-730's gravity "
           f"vector turns to lying in {FALL_S:g} s, the gyro reads the rotation meanwhile; it "
           "stays down", _set_fall),
    Option("press", "BUTTON@T[-T1]", "press a CM-730 button, MODE or START, at T seconds: for "
           f"a tap of {PRESS_S:g} s, or held until T1", _set_press, fault=False),
    Option("voltage_ramp", "V@T0[-T1]", "the supply sags (or rises) from what it is at T0 to V "
           "volts at T1, linearly, and stays there (no T1: a step at T0), a battery running "
           "down: every device sees it (CM-730 address 50, the servos' speed)",
           _set_voltage_ramp, fault=False),
    Option("physics", "on|off", "a MuJoCo body behind the devices (needs the [sim] extra: "
           "pip install -e '.[sim]'): servos, IMU and FSRs from physics; default "
           f"{_ON_OFF[_DEFAULT.physics]}", _set_physics, fault=False, const="on"),
    Option("slope", "DEG", "physics scene: the floor rises DEG degrees toward the robot's "
           "forward (negative: downhill); implies physics", _set_slope, fault=False),
    Option("ball", "X,Y", "physics scene: a ball at X,Y metres (the robot starts at 0,0 facing "
           "+x); implies physics", _set_ball, fault=False, split=False),
    Option("physics_clock", "|".join(PHYSICS_CLOCKS),
           "lockstep: the body moves at each SYNC_WRITE and BULK_READ to the request's time, "
           "deterministic and as fast as the host cycles; wall: once the host has begun its "
           "cycle it also moves on with the clock between requests (interactive runs); default "
           f"{_DEFAULT.physics_clock}", _set_physics_clock, fault=False),
    Option("camera_socket", "PATH|off", "physics: render the head camera at 30 frames per "
           "second of simulated time and serve the frames on the Unix socket PATH, read by "
           "`darwind run --camera sim:PATH` (darwind.sim.camera); implies physics. sim-bus "
           "--physics serves one by default (its path is logged at start-up); off: none",
           _set_camera_socket, fault=False, split=False),
)
BY_NAME: dict[str, Option] = {o.name: o for o in OPTIONS}


def apply_option(config: SimConfig, name: str, value: str) -> None:
    """Apply one option (comma-separated values allowed); errors name the option and value."""
    option = BY_NAME.get(name)
    if option is None:
        close = suggest(name, BY_NAME)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise ValueError(f"unknown simulator option {name!r}{hint}; known: {', '.join(BY_NAME)}")
    for part in value.split(",") if option.split else (value,):
        try:
            option.apply(config, part.strip())
        except ValueError as exc:
            raise ValueError(f"option {name}={part!r}: {exc}; syntax {name}={option.metavar}"
                             ) from None


def config_from_options(options: Mapping[str, Iterable[str]]) -> SimConfig:
    """A SimConfig from option names to their values (a parsed query string, CLI lists)."""
    config = SimConfig()
    for name, values in options.items():
        for value in values:
            apply_option(config, name, value)
    return config
