"""The command socket's methods, as data: names, params, documentation, examples.

The facts a method's params are checked against belong to other parts of the daemon — the CPG's
parameter table (names and ranges of ω, the amplitudes and offsets), the head's joint limits, the
phase-regulation mechanisms, the gait presets, the postures, the telemetry record's fields — so
``method_table`` takes them as a ``Tables`` record instead of repeating them here. The daemon
fills ``Tables`` from those owners and binds its handlers with ``build_methods``; ``darwinctl``
uses ``CLIENT_TABLES``, which knows the names the protocol fixes but none of the ranges (the
daemon checks those, and its error message gives the range).

``telemetry.subscribe`` and ``telemetry.unsubscribe`` are served by the socket server itself
(``SERVER_METHODS``): a subscription belongs to a connection. The daemon supplies the rest.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

from darwind.control.jsonrpc import Example, Handler, Method, Param
from darwind.modes import USER_MODE_NAMES

PROTOCOL_VERSION = "1.0"

MODES = USER_MODE_NAMES   # what mode.set takes (darwind.modes: light, no daemon loaded)
WALK_COMMAND = ("compass", "turn", "lateral", "omega")  # walk.set params the protocol names
HEAD_JOINTS = ("pan", "tilt")
SERVER_METHODS = ("telemetry.subscribe", "telemetry.unsubscribe")
# Methods whose params the daemon's tables extend beyond what CLIENT_TABLES knows (darwinctl
# passes those as --set NAME=VALUE), with an example for its help.
EXTENSIBLE = {"walk.set": "A_hip=20", "regulation.set": "tau_adv=0.5"}
# Telemetry fields `darwinctl watch` shows; the daemon's record must have them: mode (a name),
# phase [left, right] (rad), compass and turn (deg, the walk command), load [left, right] (N),
# lateness_us (the cycle's wake-up lateness), faults (a list of names), engine (the gait
# engine's name) and lateral (m/s, the walk command's sideways part).
WATCH_FIELDS = ("mode", "phase", "compass", "turn", "load", "lateness_us", "faults", "engine",
                "lateral")
TELEMETRY_MAX_RATE = 50.0  # Hz: enough for a person or a plot; the recorder reads every cycle
                           # from the ring buffer, not through the socket

# darwinctl's words for each method the daemon serves.
COMMANDS: dict[str, str] = {
    "status": "status",
    "walk.start": "walk start",
    "walk.stop": "walk stop",
    "walk.set": "walk",
    "gait.preset": "preset",
    "gait.engine": "gait",
    "mode.set": "mode",
    "head.set": "head",
    "torque.set": "torque",
    "posture.set": "posture",
    "regulation.set": "regulation",
    "calibration.reload": "calibration reload",
    "estop": "estop",
    "motion.play": "motion play",
    "motion.stop": "motion stop",
    "motion.list": "motion list",
    "getup": "getup",
}


@dataclass(frozen=True)
class Tables:
    """The daemon's facts that method params are validated against (None: any string)."""

    walk: Sequence[Param]
    head: Sequence[Param]
    regulation: Sequence[Param] = ()
    mechanisms: Sequence[str] | None = None
    presets: Sequence[str] | None = None
    engines: Sequence[str] | None = None
    postures: Sequence[str] | None = None
    telemetry_fields: Sequence[str] | None = None
    motions: Mapping[str, Mapping[str, Any]] | None = None   # name -> motion.list's entry


CLIENT_TABLES = Tables(
    walk=(Param("compass", doc="forward speed: the CPG's A_compass, the ZMP walker's vx in "
                "those degrees", unit="deg"),
          Param("turn", doc="turning, + turns left: the CPG's A_turn, the ZMP walker's vyaw in "
                "those degrees", unit="deg"),
          Param("lateral", doc="sideways speed, + to the left (the ZMP walker; the CPG takes "
                "only 0)", unit="m/s"),
          Param("omega", doc="the CPG's step frequency ω", unit="rad/s"),
          Param("vx", doc="the ZMP walker's forward speed", unit="m/s"),
          Param("vy", doc="the ZMP walker's sideways speed, + to the left", unit="m/s"),
          Param("vyaw", doc="the ZMP walker's turning rate, + turns left", unit="deg/s")),
    head=(Param("pan", doc="head pan, + looks left", unit="deg"),
          Param("tilt", doc="head tilt, + looks up", unit="deg")),
)


def _optional(params: Sequence[Param]) -> tuple[Param, ...]:
    """Params as a 'set what you name' method takes them: none required, no defaults."""
    return tuple(dataclasses.replace(p, required=False, default=None) for p in params)


def _require(what: str, params: Sequence[Param], names: Sequence[str]) -> None:
    missing = [n for n in names if n not in {p.name for p in params}]
    if missing:
        raise ValueError(f"Tables.{what} lacks {', '.join(missing)}, which the protocol names")


def method_table(tables: Tables) -> tuple[Method, ...]:
    """Every method of the protocol, without handlers, validated against the given tables."""
    _require("walk", tables.walk, WALK_COMMAND)
    _require("head", tables.head, HEAD_JOINTS)
    fields = tables.telemetry_fields
    if fields is not None and not set(WATCH_FIELDS) <= set(fields):
        raise ValueError("Tables.telemetry_fields lacks "
                         f"{', '.join(f for f in WATCH_FIELDS if f not in fields)}, "
                         "which darwinctl watch shows")
    walk_now = {"compass": 8.0, "turn": 0.0, "lateral": 0.0, "omega": 5.236}
    # regulation.set's example switches the last mechanism off (all are on at start-up);
    # darwinctl's tables know no mechanism names, so its example switches all, answer unshown.
    mechanisms = tuple(tables.mechanisms or ())
    regulation_example = (
        Example({"enabled": False, "mechanism": mechanisms[-1]},
                {m: m != mechanisms[-1] for m in mechanisms}) if mechanisms
        else Example({"enabled": False}, {}))
    return (
        Method("status", doc="The daemon's state: mode, whether it is ready (standing after "
               "start-up), walking (and stopped: the walk has come to rest), the gait engine "
               "in use (cpg or zmp), the CPG's preset, torque, the engine's phases, the walk "
               "command (compass, turn, lateral and the engine's speeds: the CPG's omega, the "
               "ZMP walker's vx, vy, vyaw), what the ZMP walker holds back (a target at a "
               "joint limit, a leg at its reach, a step at its longest), the head target, the "
               "load on each "
               "foot, the foot boards (read or not, phase regulation on or off, and why), the "
               "active faults with their reasons, the motion (what plays and its pose, a get-up's "
               "phase, how the last one ended, fall.recover), the battery (its smoothed voltage, "
               "low, the cut-off), the CM-730's buttons (on or off, the mode selected for START, "
               "the menu MODE cycles, the buttons held, the last event and how many so far), its "
               "LEDs (driven or not, the panel bits, the head and eye colours as 15-bit values, "
               "the state the eyes show, whether the head shows the ball), loop timing (cycles, "
               "overruns, "
               "skipped deadlines, the last cycle's lateness), the frames vision has reported "
               "on and the bus counters (replies "
               "timed out and corrupt, summed over the devices).",
               example=Example({}, {"mode": "walk", "ready": True, "walking": True,
                                    "stopped": False, "engine": "cpg", "preset": "table2",
                                    "torque": True, "phases": [1.571, -1.571],
                                    "command": walk_now, "held": [], "head": [0.0, 10.0],
                                    "feet_n": [14.2, 13.9],
                                    "feet": {"read": True, "regulation": True, "note": ""},
                                    "faults": {},
                                    "motion": {"playing": None, "pose": None, "getup": None,
                                               "lying": None, "last": "", "recover": "command"},
                                    "battery": {"volts": 11.62, "low": False, "cutoff": False},
                                    "buttons": {"enabled": True, "selected": "walk",
                                                "modes": ["idle", "walk", "ball_follow"],
                                                "held": 0, "last": "start", "events": 2},
                                    "leds": {"enabled": True, "panel": 1, "head": 0,
                                             "eye": 31744, "eyes": "walking", "ball": False},
                                    "cycles": 12000,
                                    "overruns": 0, "skipped": 0, "lateness_ms": 0.05,
                                    "vision_frames": 2880,
                                    "bus": {"tx_bytes": 1944000, "rx_bytes": 2628000,
                                            "port_errors": 0, "demotions": 0,
                                            "timeouts": 0, "corrupt": 0}})),
        Method("walk.start", doc="Start walking with the walk parameters in force (mode idle "
               "becomes walk; refused in the safe state, while faults that stop the walk are "
               "active and while the battery reads under its cut-off).",
               example=Example({}, {"walking": True, "mode": "walk"})),
        Method("walk.stop", doc="Stop walking: finish the step and stand in the offset posture.",
               example=Example({}, {"walking": False})),
        Method("walk.set", _optional(tables.walk),
               doc="Set walk parameters by name, each checked against its range. compass, turn "
               "and lateral are the walk command both engines take: the CPG's A_compass and "
               "A_turn (it refuses a lateral other than 0: it cannot step sideways); the ZMP "
               "walker's vx and vyaw at 0.085/11 m/s and 1.5625 °/s per degree, and its vy. "
               "Any other name is a parameter of the engine in use — the CPG's ω, amplitudes "
               "and offsets, or the ZMP walker's vx, vy, vyaw, timing, footsteps and posture — "
               "and a parameter of the other engine is refused, naming it. The CPG takes them "
               "at the next cycle, the ZMP walker at its next planned step (its posture and "
               "pendulum only while it stands: the robot then moves to the new stance). "
               "Answers the walk command in force and the values set.",
               example=Example({"compass": 8, "turn": 0}, walk_now)),
        Method("gait.preset", (Param("name", str, choices=tables.presets, required=True,
                                     doc="a parameter set of Matos & Santos (2014)"),),
               doc="Load a CPG preset (Tables 1-3 of Matos & Santos 2014); refused while the "
               "ZMP walker is in use. Answers the walk parameters in force.",
               example=Example({"name": "table2"}, {"compass": 9.0, "turn": 0.0,
                                                    "lateral": 0.0, "omega": 5.236,
                                                    "preset": "table2"})),
        Method("gait.engine", (Param("name", str, choices=tables.engines, required=True,
                                     doc="the gait engine: cpg (the paper's CPG) or zmp (the "
                                     "ZMP preview-control walker)"),),
               doc="Walk with the other gait engine from now on. Only while standing still: "
               "refused while walking or still coming to a stop (walk.stop, then wait until "
               "status says stopped). Standing, the robot moves to the new engine's standing "
               "posture in 1.5 s; in the safe state the next stand-up goes there. Answers the "
               "engine and its walk command; the engine's parameters are as it last had them.",
               example=Example({"name": "zmp"}, {"engine": "zmp", "command": {
                   "compass": 11.5176, "turn": 0.0, "lateral": 0.0, "vx": 0.089, "vy": 0.0,
                   "vyaw": 0.0}})),
        Method("mode.set", (Param("mode", str, choices=MODES, required=True,
                                  doc="what the robot does"),),
               doc="Switch behaviour: idle (stand), walk (walk.set commands), ball_follow "
               "(head tracks the ball, walk follows the head), head_manual (head.set commands). "
               'From the safe state the robot first stands up: the answer is {"mode": '
               '"starting", "then": MODE} and status says the mode once it stands.',
               example=Example({"mode": "ball_follow"}, {"mode": "ball_follow"})),
        Method("head.set", _optional(tables.head),
               doc="Point the head (in any mode but ball_follow, where the tracker drives it); "
               "angles beyond the joint limits are refused, not clamped.",
               example=Example({"pan": 10, "tilt": -5}, {"pan": 10.0, "tilt": -5.0})),
        Method("torque.set", (Param("enabled", bool, required=True,
                                    doc="true: servos hold their goal; false: limp"),),
               doc="Switch the servos' torque on or off. Off stops walking and leaves the robot "
               "limp in the safe state; on holds it where it is, and mode.set stands it up. "
               "After the battery cut-off, on and mode.set are refused until it clears.",
               example=Example({"enabled": True}, {"torque": True, "mode": "idle"})),
        Method("posture.set", (Param("name", str, choices=tables.postures, required=True,
                                     doc="a named posture of the robot"),),
               doc="Move to a named posture (stops walking first).",
               example=Example({"name": "crouch"}, {"posture": "crouch"})),
        Method("regulation.set",
               (Param("enabled", bool, required=True, doc="switch the mechanism on or off"),
                Param("mechanism", str, choices=tables.mechanisms,
                      doc="which phase-regulation mechanism; omitted: all")) +
               _optional(tables.regulation),
               doc="Phase regulation from the foot sensors: switch a mechanism (or all) on or "
               "off and set its parameters. Answers each mechanism's state and the parameters "
               "set.",
               example=regulation_example),
        Method("calibration.reload", doc="Re-read the calibration files; applied at the next "
               "cycle if valid, otherwise refused with the key, value and range at fault.",
               example=Example({}, {"file": "/etc/darwind/calibration.yaml"})),
        Method("telemetry.subscribe",
               (Param("fields", list, choices=fields,
                      doc="telemetry fields to send; omitted: all"),
                Param("rate", float, min=0.1, max=TELEMETRY_MAX_RATE, default=10.0, unit="Hz",
                      doc="notifications per second")),
               doc="Receive `telemetry` notifications on this connection, "
               '{"subscription": N, "record": {field: value}}, at the given rate.',
               example=Example({"fields": ["mode", "lateness_us"], "rate": 5},
                               {"subscription": 1, "fields": ["mode", "lateness_us"],
                                "rate": 5.0})),
        Method("telemetry.unsubscribe",
               (Param("subscription", int, min=1,
                      doc="the id telemetry.subscribe answered; omitted: all of this "
                      "connection's"),),
               doc="Stop telemetry notifications.",
               example=Example({"subscription": 1}, {"unsubscribed": [1]})),
        Method("estop", doc="Emergency stop: the configured safe state (crouch or torque off) "
               "at the next cycle, whatever the mode; it aborts a motion or a get-up.",
               example=Example({}, {"mode": "safe", "safe_state": "crouch"})),
        Method("motion.play",
               (Param("name", str, choices=None if tables.motions is None
                      else tuple(tables.motions), required=True,
                      doc="a motion of the daemon's library (motion.list)"),
                Param("hold", bool, default=False,
                      doc="keep the motion's last pose afterwards; false: move to the offset "
                      "posture")),
               doc="Play a keyframe motion (mode motion) from where the joints are: the first "
               "move to its first pose is rate-limited like the start-up ramp, the servos' P "
               "gains follow its stiffness. Refused while walking (walk.stop, then wait for "
               "status stopped), in ball_follow, while standing up and in the safe state. "
               "status (motion) and telemetry (mode, motion, motion_pose) say what plays; a fall "
               "or an estop aborts it within one cycle. Afterwards the robot moves to its offset "
               "posture and the mode it was in (or holds the last pose).",
               example=Example({"name": "walk_ready"}, {"motion": "walk_ready",
                                                        "mode": "motion", "hold": False})),
        Method("motion.stop",
               (Param("brake", bool, default=False,
                      doc="end at once and hold where the joints are; false: the motion takes "
                      "its exit link after the current pass"),),
               doc="Stop the motion playing: it ends after its current pass through its exit "
               "link (ROBOTIS Action::Stop; a get-up has none and plays on), or with brake at "
               "once (a get-up: the robot stays down in the safe state).",
               example=Example({"brake": True}, {"stopped": "walk_ready", "brake": True,
                                                 "mode": "idle"})),
        Method("motion.list",
               doc="The motions the daemon can play, in name order (telemetry's motion field "
               "counts in it from 1): what each does, its number of poses, its play time in s "
               "(poses' play and pause over its repeats), its ROBOTIS page, its next and exit "
               "links, and for a get-up how the robot lies for it.",
               example=Example({}, dict(tables.motions or {}))),
        Method("getup", doc="After a fall, in the safe state: get up (mode motion). The daemon "
               "waits until the robot lies still, chooses the get-up from the accelerometer "
               "(face down: getup_front, face up: getup_back; lying on a side it cannot, and "
               "stays down), plays it, moves to the offset posture and stands in mode idle, "
               "ready to walk. daemon.yaml fall.recover: off refuses it, auto does it by itself "
               "after every fall.",
               example=Example({}, {"mode": "motion", "getup": "settling"})),
    )


def build_methods(tables: Tables, handlers: Mapping[str, Handler]) -> tuple[Method, ...]:
    """The method table with the daemon's handlers bound (all but SERVER_METHODS, exactly)."""
    methods = method_table(tables)
    needed = {m.name for m in methods} - set(SERVER_METHODS)
    missing = sorted(needed - set(handlers))
    extra = sorted(set(handlers) - needed)
    if missing or extra:
        raise ValueError(f"handlers: missing {missing or 'none'}, not daemon methods "
                         f"{extra or 'none'}")
    return tuple(dataclasses.replace(m, handler=handlers[m.name]) if m.name in needed else m
                 for m in methods)
