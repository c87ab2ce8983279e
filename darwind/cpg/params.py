"""The CPG's parameters: one table of names, units, ranges and meanings, and the paper's presets.

``PARAMS`` is what the command socket validates user requests against. A primitive set that
introduces a new amplitude declares its spec in its YAML (``amplitudes:``); ``Cpg.specs`` is
this table plus those.

The defaults are Table 2 (the real DARwIn-OP) with the roll offsets angled inward, plus the
values the paper leaves open, chosen here (the reasoning sits next to each value below):

alpha = 1 /s
    Eq. 2 makes z - O the profile high-passed at the corner alpha: the cycle mean converges to
    the offset O, and an amplitude change settles with time constant 1/alpha. At the step
    frequency omega the primitive comes out with gain omega/sqrt(omega^2 + alpha^2) and a phase
    lead of atan(alpha/omega), so it differs from its analytic profile (minus the cycle mean) by
    alpha/sqrt(omega^2 + alpha^2) of its amplitude (less for the higher harmonics of a bell). At
    Table 2's omega = 5.24 /s, alpha = 1 gives 1.8 % amplitude loss, 11 deg of lead, a 19 %
    difference (1.7 deg on A_compass = 9), and settles a change to 5 % in 3 s (2.5 step
    cycles). An early rough MuJoCo model walked at 1-2 /s and fell at 0.5 /s (docs/cpg.md); 1
    keeps the shape closest to what the tables were tuned on. tests/cpg/test_cpg_pattern.py
    shows the trade.
tau_adv = 250 rad/s
    An advance adds tau_adv to the phase rate; at 250 it crosses the whole pi/2 advance window in
    at most 6.3 ms, inside the 8 ms step that saw the load change, and it divides z's rate by
    1 + tau_adv = 251, so the joints hold still (< 0.5 % of their normal motion) while the phase
    jumps (Eq. 29/34). The step function stops the advance exactly at the window's edge (see
    darwind.cpg.core), so a large tau_adv costs no overshoot.
w_a_del = w_b_del = 0.1 rad
    The delay windows |phi -+ pi/2| < w. A hold engages at most w before the nominal transition
    (19 ms at Table 2's omega); the window, 2w = 0.2 rad wide, is wider than one step's phase
    advance at the largest allowed omega (12 rad/s x 8 ms = 0.096 rad), so no step can jump over
    it; it is 3 % of the cycle, so the delay acts only at the transition.
tau_del = 30
    A delay divides the phase rate by 1 + tau_del, so a held phase creeps through its window at
    omega/31 (0.17 rad/s at Table 2): "held" for any observation shorter than a step, yet a foot
    whose sensor never changes state cannot stop the walk for longer than the time to creep
    across the window, 2w(1 + tau_del)/omega = 6.2/omega, about one step cycle (2pi/omega,
    1.2 s). That bounds the paper's warning (5.4) that a stance-to-swing delay with a low
    threshold can halt stepping.
load_threshold_L/R = 7 N, load_hysteresis = 4 N
    The contact floor, per foot, in newtons (calibration/default.yaml's fsr levels, which
    ``darwind calibrate fsr`` measures; the loop sets these from the calibration). A foot
    reading below threshold - h/2 = 5 N is in the air: unloaded and not bearing, whatever the
    other foot reads; only above threshold + h/2 = 9 N can it count as loaded. The robot weighs
    2.9 kg, 28.4 N: a standing foot carries about half (14 N) in double support and all of it
    in single support, well above 9 N; a swing foot carries 0 N at mid-swing (docs/cpg.md), and
    5 N is ten times an FSR cell's 0.49 N minimum measurable load (EM-OP; docs/robot.md, Foot
    boards), so readings at the floor of the sensors' range, even summed over a foot's four
    cells (2 N), leave a swinging foot unloaded. The 4 N band keeps one touchdown or lift-off
    from triggering twice (the NAO walkers' lesson: a support-foot switch on FSRs needs
    hysteresis, HULKs/hulk#411).
    The floor is the absolute part of the contact test; what decides above it is the foot's
    share of the weight (next).
load_share_on = 0.35, load_share_off = 0.15
    delta_i of Eq. 27, as a share: s_i = load_i / (load_L + load_R). Above the floor, a foot
    becomes loaded (delta = 1) when s_i > 0.35 and unloaded when s_i < 0.15; in between it keeps
    its state. A share needs no robot mass or FSR gain, and a slope or a bouncing trunk that
    changes the total changes it less than the loads. delta drives the touchdown mechanisms
    (a_adv, a_del) and the early unload (b_adv). On the MuJoCo body (Table 2, flat, regulation
    off) a foot's share is 0.00-0.02 from phi = -0.4 to +0.1 (in the air), rises through
    0.12-0.45 after it lands and never falls below 0.57 in late stance; 0.35 is a landed foot
    that has taken a third of the weight (10 N of 28.4, the old 9 N "loaded" level), 0.15 one
    that has given up nearly all of it (4 N, the old 5 N). Measured in physics (15 s walks, all
    four mechanisms on, the MuJoCo body and CPG of 13 Dec 2026 before the amplitude-ramp
    forcing change): 0.25/0.10 and 0.35/0.15 walked every case tried (Table 2 on slopes
    -6 ... +3 deg and at A_compass 4 ... 14; Table 1 on slopes -6 ... +2 and at A_compass
    6 ... 14); 0.5/0.2 fell on Table 2 at +2 deg and Table 1 at +2 deg and A_compass 4, 0.6/0.3
    on Table 2 at A_compass 12 and 14 and on Table 1 flat. After that change 0.35/0.15 still
    walks all but Table 2 uphill (+2, +3), Table 1 at +2 and -4; 0.25/0.10 falls on Table 2
    flat and 0.5/0.2 at +1 deg (the start, the first 2 s, is now the fragile part). On the
    physics body regulation fires a_adv at every step, early in its window (docs/experiments.md,
    "touchdown": the P 32 servos' sag under a single-support load takes the swing foot's
    clearance, so the foot is on the floor almost from lift-off; not these thresholds, which
    only delay a detection), and the walk is shorter-stepped than open loop.
bearing_share_on = 0.9, bearing_share_off = 0.85
    beta_i: the foot bears the body. The stance-to-swing hold (b_del, Fig. 17 C) acts while
    beta is 1: a foot is "still loaded at lift-off" only while it carries more than 0.9 of the
    weight, and the hold lets go when its share falls below 0.85. It cannot use delta: at
    phi = -pi/2 the balancing primitive (A_balancing cos phi) is zero, the body is centred
    between the feet and on the MuJoCo body the foot about to lift still carries 0.72-0.78 of
    the weight; with delta (unloaded below 0.15 or 5 N) b_del held nearly every lift-off, and a
    held phase freezes the very sway that would unload the foot, so the phase crept through the
    window at omega/31 (mean phase rate 3.6 rad/s against omega 5.24) and Table 2 fell after
    3 s. Above the 0.78 that a normal lift-off shows, b_del holds only a foot whose weight did
    not transfer (the other foot not down, a push onto the lifting side). The band keeps a
    share hovering at the level from starting and stopping the hold at every step. 0.75/0.70
    fired on Table 2 downhill (-6 deg) and fell there; 0.85 and 0.95 walked like 0.9.
amplitude_ramp = 20 deg/s
    Every amplitude moves towards its commanded value at most this fast (start, stop and any
    modulation). Table 2's largest amplitude, A_knee = 40, builds up in 2 s (1.7 step cycles);
    a ball-following change of A_compass by 12 takes 0.6 s, half a step cycle.
"""

from __future__ import annotations

from collections.abc import Mapping
from importlib import resources
from importlib.resources.abc import Traversable
from pathlib import Path

import yaml

from darwind.cpg.conventions import JOINTS
from darwind.settings.keys import Key, Refused, suggest

Value = float | bool


class ParamError(ValueError):
    """A parameter name, value or file that the CPG refuses; the message says what would do."""


OFFSET_NAMES: tuple[str, ...] = tuple(f"O_{joint}" for joint in JOINTS)

_SPECS: tuple[Key, ...] = (
    # rhythm layer
    Key("omega", float, 1.0, 12.0, "rad/s", 5.236,
        "step frequency: one step cycle (a left and a right step) takes 2*pi/omega s"),
    Key("k", float, 0.0, 5.0, "1/s", 1.0,
        "coupling strength that holds the two legs' phases half a cycle apart"),
    # pattern layer
    Key("alpha", float, 0.1, 10.0, "1/s", 1.0,
        "rate at which every joint returns to its offset; the high-pass corner of Eq. 2"),
    Key("O_hip_yaw", float, -20.0, 20.0, "deg", 0.0, "hip yaw offset (+ toes to the left)"),
    Key("O_hip_roll", float, -10.0, 10.0, "deg", -1.0,
        "hip roll offset, mirrored (+ abducts; - angles the legs inward)"),
    Key("O_hip_pitch", float, -60.0, 10.0, "deg", -30.0, "hip pitch offset (- thigh forward)"),
    Key("O_knee", float, 0.0, 100.0, "deg", 40.0, "knee offset (+ bends)"),
    Key("O_ankle_pitch", float, -30.0, 70.0, "deg", 20.0,
        "ankle pitch offset (+ toes up; flat sole at hip_pitch + knee)"),
    Key("O_ankle_roll", float, -10.0, 10.0, "deg", 1.0,
        "ankle roll offset, mirrored (+ outer edge up; flat sole at -hip_roll)"),
    # motion primitive amplitudes of the default set (darwind/cpg/primitives.yaml)
    Key("A_balancing", float, 0.0, 25.0, "deg", 10.0,
        "balancing: lateral sway of hip and ankle roll that puts the body over the stance foot"),
    Key("A_hip", float, 0.0, 40.0, "deg", 20.0,
        "flexion: hip flexion at mid-swing (foot clearance)"),
    Key("A_knee", float, 0.0, 80.0, "deg", 40.0,
        "flexion: knee bend at mid-swing (foot clearance)"),
    Key("A_compass", float, -16.0, 16.0, "deg", 9.0,
        "compass: fore-aft leg swing, i.e. step length; negative walks backwards"),
    Key("A_turn", float, -15.0, 15.0, "deg", 0.0, "turning: hip yaw swing; + turns left"),
    Key("A_yield", float, 0.0, 10.0, "deg", 2.0, "knee yield: knee flexion at mid-stance"),
    Key("A_rotation", float, -15.0, 15.0, "deg", 10.0,
        "pelvis rotation: hip yaw twist; + moves the stance-side hip forward during swing"),
    # start, stop, modulation
    Key("amplitude_ramp", float, 1.0, 10000.0, "deg/s", 20.0,
        "fastest change of any amplitude (start, stop, modulation); 10000 is a step"),
    Key("stop_tolerance", float, 0.01, 5.0, "deg", 0.1,
        "a stop is complete when every joint is this close to its offset"),
    # phase regulation (Eq. 25-37)
    Key("regulation", bool, default=True,
        doc="phase regulation from the foot loads; false turns all four off"),
    Key("reg_a_adv", bool, default=True,
        doc="early touchdown in late swing advances the phase into stance"),
    Key("reg_a_del", bool, default=True,
        doc="no touchdown at the swing-to-stance boundary holds the phase"),
    Key("reg_b_adv", bool, default=True,
        doc="early unload in late stance advances the phase into swing"),
    Key("reg_b_del", bool, default=True,
        doc="a foot still bearing the body at the stance-to-swing boundary holds the phase"),
    Key("tau_adv", float, 10.0, 5000.0, "rad/s", 250.0,
        "advance strength: added to the phase rate, divides the joints' rate by 1 + tau_adv"),
    Key("tau_del", float, 1.0, 1000.0, "", 30.0,
        "delay strength: divides the phase rate by 1 + tau_del"),
    Key("w_a_del", float, 0.01, 1.0, "rad", 0.1,
        "half-width of the swing-to-stance delay window around phase pi/2"),
    Key("w_b_del", float, 0.01, 1.0, "rad", 0.1,
        "half-width of the stance-to-swing delay window around phase -pi/2"),
    Key("load_threshold_L", float, 0.5, 30.0, "N", 7.0,
        "left foot contact floor (total newtons): in the air below threshold - h/2"),
    Key("load_threshold_R", float, 0.5, 30.0, "N", 7.0,
        "right foot contact floor (total newtons): in the air below threshold - h/2"),
    Key("load_hysteresis", float, 0.0, 10.0, "N", 4.0,
        "floor band: in the air below threshold - h/2, may count as loaded above + h/2"),
    Key("load_share_on", float, 0.0, 1.0, "fraction", 0.35,
        "above the floor, a foot is loaded (touched down) above this share of both feet's load"),
    Key("load_share_off", float, 0.0, 1.0, "fraction", 0.15,
        "a foot is unloaded below this share of both feet's load (keep it under load_share_on)"),
    Key("bearing_share_on", float, 0.0, 1.0, "fraction", 0.9,
        "a foot bears the body above this share: the stance-to-swing hold (b_del) may act"),
    Key("bearing_share_off", float, 0.0, 1.0, "fraction", 0.85,
        "the stance-to-swing hold lets go below this share (keep it under bearing_share_on)"),
)

PARAMS: Mapping[str, Key] = {spec.name: spec for spec in _SPECS}
"""Every parameter of the CPG with the default primitive set, by name."""


def check_param(specs: Mapping[str, Key], name: str, value: object,
                where: str = "", owner: str = "CPG") -> Value:
    """Validate one name and value against specs; return the value as its key's type (a switch
    also takes 0 and 1). Unknown names get the closest known ones (`owner` names whose
    parameters these are in that message)."""
    spec = specs.get(name)
    if spec is None:
        close = suggest(name, specs, n=3)
        hint = f"; did you mean {', '.join(close)}?" if close else ""
        raise ParamError(f"{where}{name}: unknown {owner} parameter{hint}")
    try:
        return spec.check(value)
    except Refused:
        pass
    if spec.type is bool and isinstance(value, int) and value in (0, 1):
        return bool(value)
    raise ParamError(_refusal(spec, value, where)) from None


def _refusal(spec: Key, value: object, where: str) -> str:
    """Why a parameter refused a value, with its name (after `where`), the value and the range."""
    label = f"{where}{spec.name}"
    if spec.type is bool:
        return f"{label}: {value!r} is not a switch; use true or false"
    if value.__class__ is bool or not isinstance(value, (int, float)):
        return (f"{label}: {value!r} is not a number "
                f"(allowed {spec.min:g} ... {spec.max:g} {spec.unit})")
    return (f"{label}: {value!r} is outside the allowed range "
            f"{spec.min:g} ... {spec.max:g} {spec.unit}")


def defaults(specs: Mapping[str, Key] = PARAMS) -> dict[str, Value]:
    """The default value of every parameter in specs."""
    return {name: spec.default for name, spec in specs.items()}


def _preset_dir() -> Traversable:
    return resources.files("darwind.cpg").joinpath("presets")


def preset_names() -> tuple[str, ...]:
    """Names of the presets shipped with darwind ("table1", "table2", "table3")."""
    return tuple(sorted(entry.name[:-5] for entry in _preset_dir().iterdir()
                        if entry.name.endswith(".yaml")))


def load_preset(name_or_path: str | Path,
                specs: Mapping[str, Key] = PARAMS) -> dict[str, Value]:
    """Every parameter's value for a shipped preset name or a preset YAML file, validated."""
    path = Path(name_or_path)
    if path.suffix in (".yaml", ".yml") or path.exists():
        origin, text = str(path), path.read_text(encoding="utf-8")
    else:
        entry = _preset_dir().joinpath(f"{name_or_path}.yaml")
        if not entry.is_file():
            raise ParamError(f"unknown CPG preset {str(name_or_path)!r}; "
                             f"shipped: {', '.join(preset_names())}, or give a .yaml path")
        origin, text = f"presets/{name_or_path}.yaml", entry.read_text(encoding="utf-8")
    return parse_preset(yaml.safe_load(text), origin, specs)


def parse_preset(data: object, origin: str,
                 specs: Mapping[str, Key] = PARAMS) -> dict[str, Value]:
    """Defaults overridden by a preset's ``params:`` mapping, every key and value checked."""
    if not isinstance(data, dict) or set(data) - {"description", "params"}:
        raise ParamError(f"{origin}: a preset is a mapping with 'params' "
                         f"(and optionally 'description')")
    given = data.get("params")
    if not isinstance(given, dict):
        raise ParamError(f"{origin}: 'params' must be a mapping of parameter names to values")
    values = defaults(specs)
    for name, value in given.items():
        values[name] = check_param(specs, str(name), value, where=f"{origin}: params.")
    return values


def check_params(values: Mapping[str, object], specs: Mapping[str, Key],
                 owner: str = "CPG") -> dict[str, Value]:
    """Defaults overridden by values, every name and value checked against specs."""
    result = defaults(specs)
    for name, value in values.items():
        result[name] = check_param(specs, name, value, owner=owner)
    return result
