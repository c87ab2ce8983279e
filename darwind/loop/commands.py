"""What the loop is asked to do, as data, and what it answers, as data.

The control layer (darwind.control.service) checks a request's params, builds one of these
commands and hands it to the loop's inbox; the loop applies it on its own thread (``Loop.apply``)
and answers with an outcome record; the control layer turns that into the socket's reply
(darwind.control.replies). So the loop knows nothing of JSON and the socket's words, and a
command that the loop refuses raises CommandError with the reason.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

from darwind.loop.modes import Mode


class CommandError(ValueError):
    """A command the loop cannot carry out in its present state; the message says why."""


# ---- commands ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class GetStatus:
    """The state a person or a script asks for (`status`)."""


@dataclass(frozen=True)
class WalkStart:
    """Start walking (idle becomes walk)."""


@dataclass(frozen=True)
class WalkStop:
    """Stop walking: the step ends, the legs settle in the stance."""


@dataclass(frozen=True)
class WalkSet:
    """Walk parameters of the engine in use, and the walk command, by name (already checked)."""

    values: Mapping[str, Any]


@dataclass(frozen=True)
class GaitPreset:
    """One of the CPG's parameter tables, already read (`values`: no YAML on the loop)."""

    name: str
    values: Mapping[str, Any]


@dataclass(frozen=True)
class SetEngine:
    """Walk with the gait engine `name` from now on."""

    name: str


@dataclass(frozen=True)
class SetRegulation:
    """Phase regulation's mechanisms switched (`switches`: reg_MECHANISM -> on) and its
    parameters set (`params`)."""

    switches: Mapping[str, bool]
    params: Mapping[str, Any]


@dataclass(frozen=True)
class SetMode:
    """Switch behaviour mode (one of USER_MODES)."""

    mode: str


@dataclass(frozen=True)
class SetHead:
    """Point the head (deg); None leaves that joint's target as it is."""

    pan: float | None
    tilt: float | None


@dataclass(frozen=True)
class SetTorque:
    """Torque on or off."""

    on: bool


@dataclass(frozen=True)
class SetPosture:
    """Hold a named posture, or "stance" for the gait engine's."""

    name: str


@dataclass(frozen=True)
class ApplyCalibration:
    """A calibration already read and checked, from the next cycle on."""

    calibration: Any


@dataclass(frozen=True)
class Estop:
    """The safe state at once."""

    why: str = "emergency stop requested"


@dataclass(frozen=True)
class PlayMotion:
    """Play motion `name`; with `hold` keep its last pose afterwards."""

    name: str
    hold: bool = False


@dataclass(frozen=True)
class StopMotion:
    """Stop the motion after its pass, or with `brake` at once."""

    brake: bool = False


@dataclass(frozen=True)
class GetUp:
    """After a fall, in the safe state: get up."""


# ---- outcomes ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class Snapshot:
    """The loop's state for `status`, as the loop has it (the reply rounds and arranges it)."""

    mode: Mode
    ready: bool
    walking: bool
    stopped: bool
    engine: str
    preset: str
    torque: bool
    phases: tuple[float, ...]
    command: Mapping[str, Any]            # the walk command in force (darwind.gait.walk_params)
    held: list[str]                       # what the ZMP walker holds back, in words
    head: tuple[float, float]
    feet_n: tuple[float, float]
    feet_read: bool
    regulation: bool
    feet_note: str
    faults: Mapping[str, str]
    motion: Mapping[str, Any]             # darwind.motion.player.MotionPlayer.status
    recover: str
    battery_volts: float | None
    battery_low: bool
    battery_cutoff: bool
    buttons_enabled: bool
    selected: str
    menu: tuple[str, ...]
    buttons_held: int
    button_last: int                      # darwind.behaviour.buttons.EVENTS code
    button_events: int
    leds_enabled: bool
    leds: Mapping[str, Any]               # darwind.behaviour.leds.Leds.state
    cycles: int
    overruns: int
    skipped: int
    lateness_s: float
    vision_frames: int
    bus: Mapping[str, int] = field(default_factory=dict)   # the bus's counters


@dataclass(frozen=True)
class Walking:
    """The walk started (in `mode`) or is stopping (`mode` None)."""

    walking: bool
    mode: Mode | None = None


@dataclass(frozen=True)
class WalkSettings:
    """The walk command in force and the values just set."""

    command: Mapping[str, Any]
    values: Mapping[str, Any]


@dataclass(frozen=True)
class PresetApplied:
    """A preset applied, and the walk command in force."""

    name: str
    command: Mapping[str, Any]


@dataclass(frozen=True)
class EngineSet:
    """The gait engine in use and its walk command."""

    engine: str
    command: Mapping[str, Any]


@dataclass(frozen=True)
class RegulationSet:
    """Each phase-regulation mechanism's state now, and the parameters just set."""

    mechanisms: Mapping[str, bool]
    params: Mapping[str, Any]


@dataclass(frozen=True)
class ModeSet:
    """The mode now; `then` the mode taken once standing (leaving the safe state)."""

    mode: Mode
    then: Mode | None = None


@dataclass(frozen=True)
class HeadSet:
    """The head target now (deg)."""

    pan: float
    tilt: float


@dataclass(frozen=True)
class TorqueSet:
    """The torque and the mode now."""

    torque: bool
    mode: Mode


@dataclass(frozen=True)
class PostureSet:
    """The posture moved to."""

    name: str


@dataclass(frozen=True)
class CalibrationApplied:
    """The calibration is in force from the next cycle."""


@dataclass(frozen=True)
class SafeNow:
    """The safe state was taken: crouched or limp (`safe_state`)."""

    safe_state: str


@dataclass(frozen=True)
class MotionStarted:
    """Motion `name` plays."""

    name: str
    hold: bool


@dataclass(frozen=True)
class MotionStopping:
    """Motion `name` ends after its pass (through its exit link)."""

    name: str | None


@dataclass(frozen=True)
class MotionStopped:
    """Motion `name` was braked; the mode now."""

    name: str | None
    mode: Mode


@dataclass(frozen=True)
class GettingUp:
    """A get-up began, in its first phase."""

    phase: str
