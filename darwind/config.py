"""The daemon's configuration: one declared schema, built-in defaults, strict checks.

`darwind run --config FILE` merges FILE over these defaults; every key is checked as the
calibration's are (darwind.settings): unknown keys get a "did you mean", values their range, and
each error names the file, the line, the key and the allowed range.
Calibration is per robot (offsets, sensors); this file is how the daemon behaves (loop, safety,
gait, socket) and is usually the same on every robot of a lab.

The built-in values are darwind/daemon.yaml's, the only place they are written, with the reason
for each beside it: the file people read and copy, loaded under every configuration as the
calibration's default.yaml is. The schema below says what each key may be; the records the
loop and the behaviours take (LoopConfig, FallThresholds, HeadConfig, BallFollowConfig) have no
defaults of their own for these keys, so `load_config().loop_config` is how code and tests get
the daemon's.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Collection, Mapping

from darwind.behaviour.ball_follow import BallFollowConfig
from darwind.behaviour.battery import BatteryConfig
from darwind.behaviour.buttons import MOTION_ENTRY, ButtonConfig, unknown_motions
from darwind.behaviour.fall import FallThresholds
from darwind.behaviour.leds import PANEL_PATTERNS, LedConfig
from darwind.cpg.params import preset_names
from darwind.gait import ENGINES
from darwind.loop import RECOVER, LoopConfig
from darwind.modes import USER_MODE_NAMES
from darwind.behaviour.head import HeadConfig
from darwind.startup import ServoSetup
from darwind.feet import FEET_SETTINGS
from darwind.robot.joints import BY_NAME
from darwind.settings import files
from darwind.settings.keys import Key
from darwind.settings.tree import (Cells, Choice, IntList, Items, Number, Origin, Problem,
                                   Record, SettingsError, Text, Value, setting)


class ConfigError(SettingsError):
    """A daemon configuration file that does not follow the schema; lists every problem."""

    what = "configuration"


FLAG = Value(Key("", bool))
COLOUR = Cells(Number(int, 0, 255), 3)


class OffChoice(Choice):
    """A Choice with "off" among its options, taken as YAML reads a bare ``off``: false."""

    def check(self, value: Any, path: Any, raw: Any, ctx: Any) -> Any:
        return super().check("off" if value is False else value, path, raw, ctx)


class MenuEntry(Choice):
    """A behaviour mode for the buttons' menu, or ``motion:NAME``; that NAME is a motion the
    daemon checks once it has loaded the motion files (`check_menu`)."""

    def describe(self) -> str:
        return super().describe() + f", or '{MOTION_ENTRY}NAME' (a motion)"

    def check(self, value: Any, path: Any, raw: Any, ctx: Any) -> Any:
        if isinstance(value, str) and value.startswith(MOTION_ENTRY) and value[len(MOTION_ENTRY):]:
            return value
        return super().check(value, path, raw, ctx)


@dataclass(frozen=True, slots=True)
class BusSection:
    latency_ms: float = setting(Number(float, 0.0, 50.0, "ms"), "USB margin added to every "
                                "reply deadline with the FTDI latency timer at 1 ms (3 ms is "
                                "ample); a longer timer found on the port is added on top")
    device_delay_us: float = setting(Number(float, 0.0, 1000.0, "us"), "per reply: a device's "
                                     "Return Delay Time (0 after start-up) plus its turnaround")
    boot_wait_s: float = setting(Number(float, 0.0, 5.0, "s"), "wait after DXL power on")


@dataclass(frozen=True, slots=True)
class LoopSection:
    rate_hz: float = setting(Number(float, 25.0, 250.0, "Hz"), "control rate (ROBOTIS: 125)")
    realtime_priority: int = setting(Number(int, 0, 99), "SCHED_FIFO priority, 0 = do not ask")
    stale_cycles: int = setting(Number(int, 1, 250, "cycles"), "a device silent longer than this "
                                "stops the walk")


@dataclass(frozen=True, slots=True)
class StartupSection:
    move_s: float = setting(Number(float, 2.0, 30.0, "s"), "slow move to the standing posture")
    max_joint_speed_dps: float = setting(Number(float, 5.0, 360.0, "deg/s"), "and no joint "
                                         "faster than this on the way")
    p_gain: int = setting(Number(int, 1, 254), "servo P gain of the legs and head while "
                          "standing and walking (ROBOTIS: 32)")
    arm_p_gain: int = setting(Number(int, 1, 254), "servo P gain of the arms (ROBOTIS Walking: 8, "
                              "so that a fall does not strip their gears)")
    i_gain: int = setting(Number(int, 0, 254), "servo I gain of every joint (ROBOTIS: 0)")
    d_gain: int = setting(Number(int, 0, 254), "servo D gain of every joint (ROBOTIS: 0)")
    torque_limit: int = setting(Number(int, 1, 1023), "Torque Limit of every servo, 1023 = 100 % "
                                "(a servo powers up with its Max Torque, 1023 from the factory)")
    moving_speed: int = setting(Number(int, 0, 1023), "Moving Speed of every servo, 0 = no "
                                "limit (ROBOTIS MotionManager writes 0); the start-up move is "
                                "slow anyway")


@dataclass(frozen=True, slots=True)
class GaitSection:
    preset: str = setting(Choice(tuple(preset_names())), "CPG parameter table at start-up")
    engine: str = setting(Choice(ENGINES), "gait engine at start-up: cpg (the paper's CPG) or "
                          "zmp (the ZMP preview-control walker); `darwinctl gait` switches "
                          "while standing")


@dataclass(frozen=True, slots=True)
class SafetySection:
    safe_state: str = setting(Choice(("crouch", "torque_off")), "after a fall, an estop or a "
                              "fatal fault")
    safe_move_s: float = setting(Number(float, 0.1, 5.0, "s"), "time to reach the crouch (not "
                                 "speed-limited: after a fall it must not wait)")
    shutdown_timeout_s: float = setting(Number(float, 0.5, 30.0, "s"), "SIGTERM: longest wait "
                                        "for the walk to ramp down")
    fall_forward_g: float = setting(Number(float, -1.5, 0.0, "g"), "mean accel Y below this: "
                                    "fallen forward (ROBOTIS: 390 counts = -0.953 g)")
    fall_backward_g: float = setting(Number(float, 0.0, 1.5, "g"), "mean accel Y above this: "
                                     "fallen backward (ROBOTIS: 580 counts = 0.531 g)")
    fall_side_g: float = setting(Number(float, 0.2, 1.5, "g"), "|mean accel X| above this: "
                                 "fallen sideways")
    fall_window_cycles: int = setting(Number(int, 1, 30, "cycles"), "samples averaged (the "
                                      "framework's 30 would take 240 ms alone)")
    low_voltage_v: float = setting(Number(float, 6.0, 16.0, "V"), "battery below this is reported")
    battery_cutoff_v: float = setting(Number(float, 0.0, 16.0, "V"), "battery under this for "
                                      "battery_cutoff_hold_s: the walk finishes its step, the "
                                      "robot crouches, torque off, and no walk until it clears "
                                      "(0 = no cut-off)")
    battery_cutoff_hold_s: float = setting(Number(float, 0.0, 60.0, "s"), "how long the "
                                           "battery must stay under the cut-off (a walking dip "
                                           "does not)")
    battery_resume_v: float = setting(Number(float, 6.0, 16.0, "V"), "the cut-off clears once "
                                      "the supply reads this (a charged battery, the 12 V "
                                      "supply); a spent LiPo recovering at rest does not")

    def problems(self) -> list[tuple[tuple[str, ...], str]]:
        """Cross-key rule: the cut-off clears above where it trips."""
        if self.battery_cutoff_v and not self.battery_cutoff_v < self.battery_resume_v:
            return [(("battery_resume_v", "battery_cutoff_v"), f"battery_resume_v "
                     f"{self.battery_resume_v} must be above battery_cutoff_v "
                     f"{self.battery_cutoff_v} (or battery_cutoff_v 0: no cut-off)")]
        return []


@dataclass(frozen=True, slots=True)
class FallSection:
    recover: str = setting(OffChoice(RECOVER), "after a fall: off = stay down in the safe "
                           "state; command = get up on `getup` (darwinctl getup); auto = get up "
                           "at once")


@dataclass(frozen=True, slots=True)
class MotionSection:
    files: tuple = setting(Items(Text(4096), 0, 64), "motion files merged over the shipped ones, "
                           "in order (absolute paths; `darwind motion import` makes one from a "
                           "ROBOTIS motion_4096.bin)")


_PAN, _TILT = BY_NAME["head_pan"], BY_NAME["head_tilt"]


@dataclass(frozen=True, slots=True)
class HeadSection:
    pan_limits_deg: tuple = setting(Cells(Number(float, _PAN.min_deg, _PAN.max_deg, "deg"), 2),
                                    "head pan range (right, left), + = left (ROBOTIS [Head "
                                    "Pan/Tilt] right_limit, left_limit)")
    tilt_limits_deg: tuple = setting(Cells(Number(float, _TILT.min_deg, _TILT.max_deg, "deg"), 2),
                                     "head tilt range (bottom, top), + = up (bottom_limit, "
                                     "top_limit)")
    home_deg: tuple = setting(Cells(Number(float, _PAN.min_deg, _PAN.max_deg, "deg"), 2),
                              "where the head rests (pan, tilt) (pan_home, tilt_home)")

    def problems(self) -> list[tuple[tuple[str, ...], str]]:
        """Cross-key rules: each range open, home inside both."""
        out: list[tuple[tuple[str, ...], str]] = []
        for key in ("pan_limits_deg", "tilt_limits_deg"):
            lo, hi = getattr(self, key)
            if not lo < hi:
                out.append(((key,), f"{key} {list(getattr(self, key))} must be (low, high) "
                                    f"with low < high"))
        for k, key in enumerate(("pan_limits_deg", "tilt_limits_deg")):
            lo, hi = getattr(self, key)
            if not lo <= self.home_deg[k] <= hi:
                out.append((("home_deg", key), f"home_deg {list(self.home_deg)} must lie "
                                               f"inside {key} {list(getattr(self, key))}"))
        return out


@dataclass(frozen=True, slots=True)
class BallFollowSection:
    compass_horizon: float = setting(Number(float, -20.0, 20.0, "deg"), "A_compass with the gaze "
                                     "at the horizon (the paper, 4.4: 12)")
    compass_feet: float = setting(Number(float, -20.0, 20.0, "deg"), "A_compass with the gaze at "
                                  "the feet (the paper, 4.4: 0)")
    compass_min: float = setting(Number(float, -20.0, 20.0, "deg"), "A_compass at least this "
                                 "while following, until the ball is at the feet (between "
                                 "compass_feet and compass_horizon)")
    arrive_below_deg: float = setting(Number(float, -23.0, 0.0, "deg"), "the ball this far "
                                      "below the image centre with the head at its lowest tilt "
                                      "is at the feet: the walk stops (ROBOTIS: -5)")
    turn_full: float = setting(Number(float, 0.0, 30.0, "deg"), "A_turn at pan = pan_full_deg "
                               "(the paper, 4.4: 15)")
    pan_full_deg: float = setting(Number(float, 10.0, 120.0, "deg"), "head pan for turn_full "
                                  "(the paper, 4.4: 90)")
    lost_frames: int = setting(Number(int, 0, 300, "frames"), "ball missing this long stops "
                               "the walk")


@dataclass(frozen=True, slots=True)
class ButtonsSection:
    enabled: bool = setting(FLAG, "the CM-730's MODE and START buttons drive the robot (false: "
                            "they are ignored)")
    debounce_s: float = setting(Number(float, 0.0, 0.5, "s"), "a button's contact must hold "
                                "this long to count")
    long_press_s: float = setting(Number(float, 0.5, 10.0, "s"), "START held this long: the "
                                  "safe state, like estop")
    modes: tuple = setting(Items(MenuEntry(USER_MODE_NAMES), 1, len(PANEL_PATTERNS)),
                           "what MODE cycles through, the first selected at start-up and after "
                           "a stop; START starts or stops the one selected (motion:NAME: plays "
                           "motion NAME once)")

    def problems(self) -> list[tuple[tuple[str, ...], str]]:
        """Cross-key rules: a long press is longer than the debounce, each mode listed once."""
        out: list[tuple[tuple[str, ...], str]] = []
        if not self.debounce_s < self.long_press_s:
            out.append((("debounce_s", "long_press_s"), f"debounce_s {self.debounce_s} must be "
                        f"below long_press_s {self.long_press_s}"))
        twice = sorted({m for m in self.modes if self.modes.count(m) > 1})
        if twice:
            out.append((("modes",), f"modes {list(self.modes)} list {', '.join(twice)} more "
                        "than once"))
        return out


@dataclass(frozen=True, slots=True)
class LedsSection:
    enabled: bool = setting(FLAG, "the daemon sets the CM-730's LEDs: the back panel shows the "
                            "selected mode, the eyes the state, the head whether the ball is "
                            "seen (false: never written)")
    ready: tuple = setting(COLOUR, "eye colour (red, green, blue; 0..255) standing ready; "
                           "blinking while standing up")
    walking: tuple = setting(COLOUR, "eye colour while walking")
    fault: tuple = setting(COLOUR, "eye colour while a fault is active (low battery, a silent "
                           "device, the camera lost, ...)")
    safe: tuple = setting(COLOUR, "eye colour in the safe state; blinking under the battery "
                          "cut-off")
    ball: tuple = setting(COLOUR, "head colour while vision sees the ball")


@dataclass(frozen=True, slots=True)
class SocketSection:
    allow_uids: tuple = setting(IntList(0, 2**32 - 2), "user IDs allowed besides root and the "
                                "daemon's own user")
    allow_gids: tuple = setting(IntList(0, 2**32 - 2), "group IDs allowed (empty: the daemon's "
                                "own group, i.e. the service's)")
    max_clients: int = setting(Number(int, 1, 64), "connections at once")
    rate: float = setting(Number(float, 1.0, 1000.0, "req/s"), "requests per second per client")


@dataclass(frozen=True, slots=True)
class DaemonConfig:
    """Everything about how the daemon runs. Each field is one section of the YAML file."""

    feet: str = setting(OffChoice(FEET_SETTINGS), "foot pressure boards (IDs 112, 111): "
                        "optional = used when both answer, else the walk runs open loop (phase "
                        "regulation off); required = start-up fails without them; off = never "
                        "read")
    bus: BusSection = setting(Record(BusSection), "serial bus timing")
    loop: LoopSection = setting(Record(LoopSection), "the real-time loop")
    startup: StartupSection = setting(Record(StartupSection), "start-up")
    gait: GaitSection = setting(Record(GaitSection), "walking")
    safety: SafetySection = setting(Record(SafetySection), "safe state and fault thresholds")
    fall: FallSection = setting(Record(FallSection), "what follows a fall")
    motion: MotionSection = setting(Record(MotionSection), "keyframe motions")
    head: HeadSection = setting(Record(HeadSection), "head range and home")
    ball_follow: BallFollowSection = setting(Record(BallFollowSection), "ball following")
    buttons: ButtonsSection = setting(Record(ButtonsSection), "the CM-730's buttons")
    leds: LedsSection = setting(Record(LedsSection), "the CM-730's LEDs")
    socket: SocketSection = setting(Record(SocketSection), "command socket")

    @property
    def bus_latency_s(self) -> float:
        return self.bus.latency_ms / 1000.0

    def reply_margin_s(self, latency_timer_ms: float | None) -> float:
        """The USB margin of every reply deadline for a port whose FTDI latency timer is
        `latency_timer_ms` (None: unknown, taken as the udev rule's 1 ms)."""
        timer = 1.0 if latency_timer_ms is None else latency_timer_ms
        return self.bus_latency_s + max(0.0, timer - 1.0) / 1000.0

    @property
    def device_delay_s(self) -> float:
        return self.bus.device_delay_us * 1e-6

    @property
    def boot_wait_s(self) -> float:
        return self.bus.boot_wait_s

    @property
    def realtime_priority(self) -> int:
        return self.loop.realtime_priority

    @property
    def p_gain(self) -> int:
        return self.startup.p_gain

    @property
    def servo_setup(self) -> ServoSetup:
        """What start-up writes to every servo."""
        s = self.startup
        return ServoSetup(p_gain=s.p_gain, arm_p_gain=s.arm_p_gain, i_gain=s.i_gain,
                          d_gain=s.d_gain, torque_limit=s.torque_limit,
                          moving_speed=s.moving_speed)

    @property
    def loop_config(self) -> LoopConfig:
        """What the loop needs, in its own terms."""
        s = self.safety
        b = self.ball_follow
        return LoopConfig(
            rate_hz=self.loop.rate_hz, preset=self.gait.preset, engine=self.gait.engine,
            startup_move_s=self.startup.move_s,
            max_joint_speed_dps=self.startup.max_joint_speed_dps,
            stale_cycles=self.loop.stale_cycles, safe_state=s.safe_state,
            safe_move_s=s.safe_move_s, shutdown_timeout_s=s.shutdown_timeout_s,
            servos=self.servo_setup, recover=self.fall.recover,
            fall=FallThresholds(s.fall_forward_g, s.fall_backward_g, s.fall_side_g,
                                s.fall_window_cycles),
            head=HeadConfig(pan_limits_deg=self.head.pan_limits_deg,
                            tilt_limits_deg=self.head.tilt_limits_deg,
                            home_deg=self.head.home_deg),
            ball_follow=BallFollowConfig(compass_horizon=b.compass_horizon,
                                         compass_feet=b.compass_feet,
                                         compass_min=b.compass_min,
                                         arrive_below_deg=b.arrive_below_deg,
                                         # the feet and the arrival: the head's lowest tilt
                                         tilt_feet_deg=self.head.tilt_limits_deg[0],
                                         turn_full=b.turn_full,
                                         pan_full_deg=b.pan_full_deg, turn_max=b.turn_full,
                                         lost_frames=b.lost_frames),
            buttons=ButtonConfig(self.buttons.enabled, self.buttons.debounce_s,
                                 self.buttons.long_press_s, self.buttons.modes),
            leds=LedConfig(*(getattr(self.leds, name) for name in (
                "enabled", "ready", "walking", "fault", "safe", "ball"))),
            battery=BatteryConfig(s.low_voltage_v, s.battery_cutoff_v, s.battery_cutoff_hold_s,
                                  s.battery_resume_v))


DEFAULT_PATH = Path(__file__).resolve().parent / "daemon.yaml"
SCHEMA = Record(DaemonConfig)


def load_config(path: str | os.PathLike | None = None,
                default: str | os.PathLike = DEFAULT_PATH) -> DaemonConfig:
    """The built-in defaults with the file at `path` (if any) merged over them."""
    return files.load_tree(SCHEMA, [default] + ([path] if path is not None else []), ConfigError)


def write_overrides(path: str | os.PathLike, updates: Mapping[str, Any],
                    default: str | os.PathLike = DEFAULT_PATH) -> dict:
    """Merge `updates` into the configuration file at `path` (created if absent), keeping the
    rest; nothing is written unless the result loads. Returns the file's new tree."""
    return files.write_overrides(path, updates, default, SCHEMA, ConfigError)



def check_menu(config: DaemonConfig, motions: Collection[str],
               path: str | os.PathLike | None = None) -> None:
    """Refuse a menu entry ``motion:NAME`` (buttons.modes) whose NAME is none of `motions`, the
    motions loaded (the shipped ones and motion.files), naming the known ones. `path` is the
    file that was merged over the defaults, where such an entry was written."""
    unknown = unknown_motions(config.buttons.modes, motions)
    if unknown:
        raise ConfigError([Problem(
            "buttons.modes", f"{', '.join(unknown)} {'names' if len(unknown) == 1 else 'name'} "
            f"no motion; the motions are {', '.join(sorted(motions)) or 'none'} (the shipped "
            "ones and motion.files)", Origin(os.fspath(DEFAULT_PATH if path is None else path)))])
