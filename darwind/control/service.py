"""The command socket bound to a running daemon: method params from their owners, handlers that
hand commands (darwind.loop.commands) to the loop's inbox and make its answers into replies
(darwind.control.replies), and telemetry from the ring.

Validation happens here, in the server's thread, against the owners' tables (the CPG's parameter
specs, the head's limits, the presets, the postures, the telemetry record); the loop only ever
applies a command that was already checked. Slow work (reading calibration and preset YAML) is done
here too, and only its result crosses into the loop. Parsing YAML is milliseconds of Python that
hold the interpreter lock, which the loop's thread then waits for when it wakes; so the handlers
parse the shipped presets and the calibration when they are made, before the daemon starts its
loop, keep the results, and a request parses again only a calibration whose files now hold other
bytes (shipped presets do not change while the daemon runs: their names are read once too).
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Iterator, Mapping, Protocol

from darwind.behaviour.buttons import EVENTS as BUTTON_EVENTS
from darwind.control.jsonrpc import COMMAND_FAILED, INVALID_PARAMS, Param, RpcError
from darwind.control.methods import Tables, build_methods
from darwind.control.replies import reply
from darwind.control.server import ControlServer, ServerConfig, socket_path
from darwind.cpg.core import MECHANISMS
from darwind.cpg.params import ParamError, load_preset, preset_names
from darwind.gait import COMMAND_PARAMS, ENGINE_TITLES, ENGINES
from darwind.settings.keys import Key
from darwind.loop.commands import (ApplyCalibration, Estop, GaitPreset, GetStatus, GetUp,
                                   PlayMotion, SetEngine, SetHead, SetMode, SetPosture,
                                   SetRegulation, SetTorque, StopMotion, WalkSet, WalkStart,
                                   WalkStop)
from darwind.mailbox import Pending
from darwind.motion.library import listing
from darwind.motion.model import Motion
from darwind.robot.postures import POSTURES
from darwind.telemetry.record import FAULT_BITS, FIELDS, MODES, names_of
from darwind.zmp import PARAMS as ZMP_PARAMS
from darwind.zmp.walker import COMPASS_M_S_PER_DEG, TURN_DEG_S_PER_DEG

if TYPE_CHECKING:
    from darwind.config import DaemonConfig
    from darwind.loop import Loop
    from darwind.robot.calibration import Calibration


class Served(Protocol):
    """What the command socket needs of the daemon it serves (darwind.daemon.Daemon): its loop,
    its configuration and its run options (the socket's path, the calibration file). A protocol,
    so that the control layer does not import the daemon that starts it."""

    loop: Loop | None
    config: DaemonConfig
    args: Any


# walk.set's protocol names for the CPG's parameters that the walk command both engines take
# sets (darwind.gait: the loop hands compass and turn to the engine's set_walk); every other
# name passes as is.
WALK_ALIASES = COMMAND_PARAMS["cpg"]
REGULATION_PARAMS = ("tau_adv", "tau_del", "w_a_del", "w_b_del", "load_threshold_L",
                     "load_threshold_R", "load_hysteresis", "load_share_on", "load_share_off",
                     "bearing_share_on", "bearing_share_off")


def _param(name: str, spec: Param, engine: str = "") -> Param:
    """A gait engine's parameter as a socket param: the same key under its protocol name, marked
    with the engine it belongs to (if not both), with no default to fill in (a request sets only
    what it names)."""
    return dataclasses.replace(spec, name=name, default=None,
                               doc=f"{engine}: {spec.doc}" if engine else spec.doc)


def tables_for(loop: Loop) -> Tables:
    """The socket's validation tables, from the loop's engines, head limits, presets and
    postures."""
    head = loop.config.head
    return socket_tables(loop.cpg.specs, head.pan_limits_deg, head.tilt_limits_deg,
                         loop.zmp.specs, motions=loop.motions)


def socket_tables(specs: Mapping[str, Key], pan_limits_deg: tuple[float, float],
                  tilt_limits_deg: tuple[float, float],
                  zmp_specs: Mapping[str, Key] = ZMP_PARAMS,
                  motions: Mapping[str, Motion] | None = None) -> Tables:
    """The socket's validation tables from their owners: both gait engines' parameter specs
    (the CPG's, the ZMP walker's), the head's limits, the shipped presets, the postures, the
    telemetry record and the motions. walk.set takes the walk command both engines share
    (compass, turn: the CPG's ranges; lateral: the ZMP walker's vy), then each engine's own
    parameters, marked with the engine; a name both have, with other units, is checked by the
    engine in use."""
    aliased = {v: k for k, v in WALK_ALIASES.items()}
    walk = {}
    for name, spec in specs.items():
        if spec.type is not bool and name not in REGULATION_PARAMS:
            word = aliased.get(name)
            walk[word or name] = _param(word or name, spec, "" if word else "CPG")
    for word, zmp, scale in (("compass", "vx", COMPASS_M_S_PER_DEG),
                             ("turn", "vyaw", TURN_DEG_S_PER_DEG)):
        walk[word] = dataclasses.replace(
            walk[word], doc=f"the walk command: the CPG's {WALK_ALIASES[word]} "
            f"({specs[WALK_ALIASES[word]].doc}); the ZMP walker's {zmp} at "
            f"{scale:.5g} {zmp_specs[zmp].unit} per degree")
    vy = zmp_specs["vy"]
    walk["lateral"] = Param("lateral", float, min=vy.min, max=vy.max, unit=vy.unit,
                            doc="sideways speed, + to the left: the ZMP walker's vy (the CPG "
                            "cannot step sideways and takes only 0)")
    for name, spec in zmp_specs.items():
        if name in walk:   # the same name in both engines: each checks its own
            cpg = specs[name]
            walk[name] = Param(name, float, doc=f"CPG: {cpg.doc} ({cpg.unit}); ZMP "
                               f"walker: {spec.doc} ({spec.unit}); the engine in use "
                               f"checks the range")
        else:
            walk[name] = _param(name, spec, ENGINE_TITLES["zmp"])
    first = {word: walk[word] for word in ("compass", "turn", "lateral")}   # the command
    return Tables(
        walk=list((first | walk).values()),
        head=(Param("pan", min=pan_limits_deg[0], max=pan_limits_deg[1], unit="deg",
                    doc="head pan, + looks left"),
              Param("tilt", min=tilt_limits_deg[0], max=tilt_limits_deg[1], unit="deg",
                    doc="head tilt, + looks up")),
        regulation=[_param(n, specs[n]) for n in REGULATION_PARAMS if n in specs],
        mechanisms=tuple(MECHANISMS),
        presets=preset_names(),
        engines=ENGINES,
        postures=("stance",) + tuple(POSTURES),
        telemetry_fields=tuple(name for name, _, _ in FIELDS),
        motions=None if motions is None else listing(motions),
    )


def telemetry_provider(loop: Loop) -> Callable[[], Mapping[str, Any] | None]:
    """The newest telemetry record as JSON-ready values: arrays as lists, NaN as None,
    mode, faults and the latest button event by name (as darwinctl watch shows them)."""
    def latest() -> Mapping[str, Any] | None:
        rec = loop.ring.latest()
        if rec is None:
            return None
        out: dict[str, Any] = {}
        for name, _, count in FIELDS:
            value = rec[name]
            out[name] = ([None if isinstance(v, float) and math.isnan(v) else v
                          for v in value.tolist()] if count > 1 else value.item())
        out["mode"] = MODES[out["mode"]]
        out["engine"] = ENGINES[out["engine"]]
        out["faults"] = names_of(out["faults"], FAULT_BITS)
        out["button_event"] = BUTTON_EVENTS[out["button_event"]]
        return out
    return latest


def next_wake_of(loop: Loop) -> Callable[[float], float | None]:
    """When the loop next wakes after `now` (its ticker's next deadline on the grid of
    deadlines, which a reconnect keeps), or None before its ticker runs."""
    def next_wake(now: float) -> float | None:
        ticker = loop.ticker
        if ticker is None:
            return None
        return ticker.start + math.floor((now - ticker.start) / ticker.period + 1) * ticker.period
    return next_wake


def handlers_for(daemon: Served) -> dict[str, Callable[[dict[str, Any]], Any]]:
    """One handler per daemon method: each hands the loop a command (darwind.loop.commands)
    and returns its Pending, whose answer is the reply (darwind.control.replies).

    Every shipped preset and the calibration are parsed here, once (see the module's docstring).
    """
    loop = daemon.loop
    assert loop is not None
    inbox = loop.inbox

    def on_loop(command: Any, answer: Callable[[Any], Any] = reply) -> Pending:
        return inbox.submit(command, answer)

    def walk_set(p: dict[str, Any]) -> Pending:
        values = {k: v for k, v in p.items() if v is not None}
        if not values:
            raise RpcError(INVALID_PARAMS, "walk.set: name at least one parameter, e.g. "
                           '{"compass": 8}')
        return on_loop(WalkSet(values))

    presets: dict[str, dict[str, Any]] = {}

    def preset(name: str) -> dict[str, Any]:
        """A shipped preset's values, read (here, not on the loop's thread) the first time."""
        if name not in presets:
            try:
                presets[name] = load_preset(name, loop.cpg.specs)
            except ParamError as exc:
                raise RpcError(COMMAND_FAILED, f"gait.preset: {exc}") from None
        return dict(presets[name])

    def gait_preset(p: dict[str, Any]) -> Pending:
        return on_loop(GaitPreset(p["name"], preset(p["name"])))

    def regulation_set(p: dict[str, Any]) -> Pending:
        named = p.get("mechanism")
        switches = {f"reg_{m}": p["enabled"] for m in (MECHANISMS if named is None
                                                        else (named,))}
        params = {k: v for k, v in p.items() if k in REGULATION_PARAMS and v is not None}
        return on_loop(SetRegulation(switches, params))

    motion_listing = listing(loop.motions)   # what motion.list answers, made once
    reloaded = CachedCalibration()
    # parsed now, before the loop runs; what fails is left for a request to report
    for name in preset_names():
        with contextlib.suppress(RpcError):
            preset(name)
    with contextlib.suppress(RpcError):
        reloaded.load(daemon.args.calibration)

    def calibration_reload(p: dict[str, Any]) -> Pending:
        file = daemon.args.calibration or "calibration/default.yaml"
        return on_loop(ApplyCalibration(reloaded.load(daemon.args.calibration)),
                       lambda _applied: {"file": file})

    return {
        "status": lambda p: on_loop(GetStatus()),
        "walk.start": lambda p: on_loop(WalkStart()),
        "walk.stop": lambda p: on_loop(WalkStop()),
        "walk.set": walk_set,
        "gait.preset": gait_preset,
        "gait.engine": lambda p: on_loop(SetEngine(p["name"])),
        "mode.set": lambda p: on_loop(SetMode(p["mode"])),
        "head.set": lambda p: on_loop(SetHead(p.get("pan"), p.get("tilt"))),
        "torque.set": lambda p: on_loop(SetTorque(p["enabled"])),
        "posture.set": lambda p: on_loop(SetPosture(p["name"])),
        "regulation.set": regulation_set,
        "calibration.reload": calibration_reload,
        "estop": lambda p: on_loop(Estop()),
        "motion.play": lambda p: on_loop(PlayMotion(p["name"], p["hold"])),
        "motion.stop": lambda p: on_loop(StopMotion(p["brake"])),
        "motion.list": lambda p: motion_listing,   # the library does not change: no loop
        "getup": lambda p: on_loop(GetUp()),
    }


@dataclass
class CachedCalibration:
    """calibration.reload's last outcome, kept while the files hold the same bytes."""

    contents: tuple[bytes | None, ...] | None = None   # of the files, when last parsed
    outcome: Calibration | RpcError | None = None      # what parsing them gave

    def load(self, path: str | None) -> Calibration:
        """The calibration of the default file with the one at `path` (if any) merged over it,
        parsed again only if either file changed; an RpcError (COMMAND_FAILED, each problem in
        its data) if they do not make a valid calibration."""
        from darwind.robot.calibration import DEFAULT_PATH, CalibrationError, load_calibration
        contents = tuple(_contents(f) for f in (DEFAULT_PATH, path) if f is not None)
        if contents != self.contents:
            try:
                self.outcome = load_calibration(path)
            except CalibrationError as exc:
                problems = [{"key": pr.key, "message": pr.message,
                             "where": None if pr.origin is None else str(pr.origin)}
                            for pr in exc.problems]
                self.outcome = RpcError(COMMAND_FAILED, f"calibration.reload: {exc}; the "
                                        "calibration in force is unchanged", {"problems": problems})
            self.contents = contents
        if isinstance(self.outcome, RpcError):
            error = self.outcome
            raise RpcError(error.code, error.message, error.data)
        assert self.outcome is not None
        return self.outcome


def _contents(path: str | Path) -> bytes | None:
    """A file's bytes, or None if it cannot be read (loading it then says why)."""
    try:
        return Path(path).read_bytes()
    except OSError:
        return None


def server_config(config: DaemonConfig, path: str) -> ServerConfig:
    """The server's limits and allow-list from the daemon configuration's socket section."""
    sock = config.socket
    defaults = ServerConfig(path=path)
    return ServerConfig(
        path=path,
        allow_uids=defaults.allow_uids | frozenset(sock.allow_uids),
        allow_gids=frozenset(sock.allow_gids) or defaults.allow_gids,
        max_clients=sock.max_clients, rate=sock.rate, burst=max(defaults.burst, defaults.max_batch))


@contextlib.contextmanager
def start_control(daemon: Served) -> Iterator[ControlServer]:
    """The command socket for a daemon whose loop exists, stopped on exit."""
    loop = daemon.loop
    assert loop is not None
    config = server_config(daemon.config, socket_path(daemon.args.socket))
    server = ControlServer(build_methods(tables_for(loop), handlers_for(daemon)), config,
                           telemetry=telemetry_provider(loop), next_wake=next_wake_of(loop))
    server.start()
    try:
        yield server
    finally:
        server.stop()
