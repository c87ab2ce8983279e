"""The gait engine interface: what the loop needs from a walking generator, CPG or ZMP alike.

Both engines in darwind satisfy ``GaitEngine``: darwind.cpg.Cpg (the paper's CPG) and
darwind.zmp.ZmpWalker (its ZMP comparison walker). A caller that speaks only this interface
can step either one:

- ``step(dt, load_left, load_right)`` once per cycle, the foot loads in newtons (the CPG's phase
  regulation uses them; the ZMP walker is open loop and ignores them), returning an output with
  the 12 leg joint targets (degrees, darwind.cpg.conventions order and signs), the walker time
  and a phase per leg in the CPG's convention (swing from -pi/2 to pi/2), for telemetry;
- ``start()``, ``stop()``, ``walking`` (from start until stop), ``stopped`` (at rest again),
  ``reset()`` (standing, nothing under way);
- ``offset_posture()``: the 12 targets the engine stands in, what the robot is brought to
  before walking and what a stopped engine holds;
- parameters by name: ``specs`` (darwind.settings.keys.Key records: unit, range, default,
  meaning), ``get``, ``set`` (validated; refused with darwind.cpg.params.ParamError), ``params``;
- the walk command, the same for both: ``set_walk(compass, turn, lateral)`` in the CPG's terms,
  compass and turn being the degrees of its A_compass and A_turn, lateral a sideways speed in
  m/s. The ZMP walker maps compass and turn onto its forward and turning speeds
  (darwind.zmp.walker explains the scale) and walks lateral; the CPG has no sideways step and
  refuses any lateral but 0. ``walk_command()`` reads it back;
- ``name``: "cpg" or "zmp", what telemetry records as the engine that ran.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any, Protocol, runtime_checkable

from darwind.cpg.params import ParamError, Value, check_param
from darwind.settings.keys import Key
from darwind.zmp.params import STANDING_ONLY as ZMP_STANDING_ONLY

ENGINES: tuple[str, ...] = ("cpg", "zmp")
ENGINE_TITLES = {"cpg": "CPG", "zmp": "ZMP walker"}   # for messages: "the CPG", "the ZMP walker"
# Each engine's own parameter that a word of the walk command sets (set_walk maps it there).
COMMAND_PARAMS: dict[str, dict[str, str]] = {
    "cpg": {"compass": "A_compass", "turn": "A_turn"},
    "zmp": {"compass": "vx", "turn": "vyaw", "lateral": "vy"},
}
# Each engine's speeds, reported beside the walk command: the CPG's step frequency, the ZMP
# walker's velocities (what the command maps onto).
ENGINE_SPEEDS: dict[str, tuple[str, ...]] = {"cpg": ("omega",), "zmp": ("vx", "vy", "vyaw")}
WALK_COMMAND = ("compass", "turn", "lateral")   # the command's words, as set_walk takes them
# Each engine's parameters that change its standing posture, refused while it walks (the CPG
# moves continuously from one set of offsets to the next, walking or not).
STANDING_ONLY: dict[str, frozenset[str]] = {"cpg": frozenset(), "zmp": ZMP_STANDING_ONLY}


@runtime_checkable
class GaitOutput(Protocol):
    """What a step returns, at least (engines return richer records, reused between steps)."""

    time: float
    targets: list[float]
    phases: list[float]


@runtime_checkable
class GaitEngine(Protocol):
    """A walking generator the loop can step (see the module docstring)."""

    name: str

    @property
    def specs(self) -> Mapping[str, Key]: ...

    def get(self, name: str) -> Value: ...

    def set(self, name: str, value: Value) -> None: ...

    def params(self) -> dict[str, Value]: ...

    def set_walk(self, compass: float, turn: float, lateral: float = 0.0) -> None: ...

    def walk_command(self) -> tuple[float, float, float]: ...

    def start(self) -> None: ...

    def stop(self) -> None: ...

    def reset(self) -> None: ...

    @property
    def walking(self) -> bool: ...

    @property
    def stopped(self) -> bool: ...

    @property
    def time(self) -> float: ...

    @property
    def phases(self) -> tuple[float, float]: ...

    def offset_posture(self) -> list[float]: ...

    def step(self, dt: float, load_left: float, load_right: float) -> GaitOutput: ...


def make_engine(name: str, params: Mapping[str, Value] | None = None) -> GaitEngine:
    """A new engine by name ("cpg" or "zmp"), standing, with params over its defaults."""
    if name == "cpg":
        from darwind.cpg import Cpg
        return Cpg(params)
    if name == "zmp":
        from darwind.zmp import ZmpWalker
        return ZmpWalker(params)
    raise ParamError(f"unknown gait engine {name!r}; engines: {', '.join(ENGINES)}")


def walk_params(engine: GaitEngine) -> dict[str, Any]:
    """The walk command in force by walk.set's names: compass, turn and lateral (set_walk's),
    and the engine's own speeds (ENGINE_SPEEDS)."""
    compass, turn, lateral = engine.walk_command()
    out: dict[str, Any] = {"compass": round(compass, 4), "turn": round(turn, 4),
                           "lateral": lateral}
    for name in ENGINE_SPEEDS[engine.name]:
        out[name] = engine.get(name)
    return out


def set_walk_params(engine: GaitEngine, values: Mapping[str, Any],
                    engines: Iterable[GaitEngine] = ()) -> bool:
    """walk.set on `engine`: the walk command's words (WALK_COMMAND, through its set_walk) and
    its own parameters by name. Everything is checked before anything is set; refused with a
    ParamError that names the problem: a parameter that only another of `engines` has (naming
    it), an unknown name ("did you mean"), a command word and the parameter it sets given
    together, a value out of range, a STANDING_ONLY parameter while the engine walks. True when
    a STANDING_ONLY parameter was set: the engine's standing posture changed, and the caller
    must move the robot there (the engine's targets jump to it)."""
    title, owner = ENGINE_TITLES[engine.name], engine.name.upper()
    problems = []
    for name in values:
        if name in WALK_COMMAND or name in engine.specs:
            continue
        other = next((e for e in engines if name in e.specs), None)
        if other is None:
            try:
                check_param(engine.specs, name, None, owner=title)
            except ParamError as exc:
                problems.append(str(exc))
        else:
            problems.append(f"{name} is a parameter of the {ENGINE_TITLES[other.name]}, not of "
                            f"the {title} in use (switch with `darwinctl gait {other.name}` "
                            f"while standing)")
    sets = COMMAND_PARAMS[engine.name]
    problems += [f"{word} and {sets[word]} both set the {owner} engine's {sets[word]}: give one"
                 for word in WALK_COMMAND if word in values and sets.get(word) in values]
    if problems:
        raise ParamError("; ".join(problems))
    own = {name: check_param(engine.specs, name, value, owner=owner)
           for name, value in values.items() if name not in WALK_COMMAND}
    reshape = sorted(STANDING_ONLY[engine.name] & own.keys())
    if reshape and not engine.stopped:
        raise ParamError(f"{', '.join(reshape)}: the {title}'s posture and pendulum change only "
                         f"while it stands; walk.stop, wait until status says stopped, then "
                         f"set them")
    if any(word in values for word in WALK_COMMAND):   # all three checked, none set if refused
        compass, turn, lateral = engine.walk_command()
        engine.set_walk(values.get("compass", compass), values.get("turn", turn),
                        values.get("lateral", lateral))
    for name in sorted(own, key=lambda n: n not in reshape):   # the posture first
        engine.set(name, own[name])
    return bool(reshape)
