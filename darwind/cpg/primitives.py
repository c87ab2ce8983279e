"""Motion primitives as data: the two shapes, the primitive record, and the YAML loader.

A primitive set is the paper's developmental repertoire: adding a primitive, or switching one
off, is an edit of YAML (``darwind/cpg/primitives.yaml`` documents the format), never of code.
Loading validates everything and names the file, the key and the allowed values in its errors.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path

import yaml

from darwind.cpg.conventions import JOINTS, wrap_phase
from darwind.cpg.params import PARAMS, ParamError
from darwind.settings.keys import Key

SHAPES = ("sinusoid", "bell")

_PRIMITIVE_KEYS = {"description", "shape", "amplitude", "psi", "sigma", "joints",
                   "parallel_feet", "right_sign", "enabled"}
_AMPLITUDE_KEYS = {"min", "max", "default", "description"}
_ANGLE = re.compile(r"^\s*([+-]?)\s*(\d+(?:\.\d*)?)?\s*\*?\s*pi\s*(?:/\s*(\d+(?:\.\d*)?))?\s*$")


def sinusoid(x: float) -> float:
    """The sinusoid shape, cos x (Eq. 3 integrated: its forcing is -sin x times dphi/dt)."""
    return math.cos(x)


def bell(x: float, sigma: float) -> float:
    """The bell shape exp(-x^2 / 2 sigma^2) with x wrapped to [-pi, pi) (Eq. 4 integrated)."""
    x = wrap_phase(x)
    return math.exp(-x * x / (2.0 * sigma * sigma))


@dataclass(frozen=True)
class Primitive:
    """One motion primitive: a shape at a phase shift, driving joints with amplitude weights."""

    name: str
    shape: str                                 # "sinusoid" or "bell"
    psi: float                                 # phase shift, rad
    sigma: float | None                        # bell width, rad; None for sinusoids
    weights: Mapping[str, Mapping[str, float]]  # left leg: joint -> {amplitude name: weight}
    right_sign: float = 1.0                    # the right leg's weights are multiplied by it
    enabled: bool = True
    description: str = ""

    def shape_at(self, phase: float) -> float:
        """The unit shape of this primitive at a leg's phase (before amplitude and weight)."""
        if self.shape == "bell" and self.sigma is not None:   # a bell always has its sigma
            return bell(phase + self.psi, self.sigma)
        return sinusoid(phase + self.psi)

    def side_weights(self, side: str) -> dict[str, dict[str, float]]:
        """Joint -> {amplitude: weight} for one leg ("L" or "R"), the mirroring applied."""
        sign = self.right_sign if side == "R" else 1.0
        return {joint: {amp: sign * w for amp, w in combo.items()}
                for joint, combo in self.weights.items()}

    def profile(self, phase: float, side: str, amplitudes: Mapping[str, float]) -> dict[str, float]:
        """This primitive's analytic profile p(phase) per driven joint of one leg, in degrees."""
        unit = self.shape_at(phase)
        return {joint: unit * sum(w * amplitudes[amp] for amp, w in combo.items())
                for joint, combo in self.side_weights(side).items()}


@dataclass(frozen=True)
class PrimitiveSet:
    """An ordered repertoire of primitives and the amplitude parameters it declares."""

    primitives: tuple[Primitive, ...]
    amplitudes: Mapping[str, Key] = field(default_factory=dict)
    origin: str = "<primitives>"

    @property
    def enabled(self) -> tuple[Primitive, ...]:
        """The primitives that drive joints (``enabled: true``)."""
        return tuple(p for p in self.primitives if p.enabled)

    @property
    def names(self) -> tuple[str, ...]:
        """Names of all primitives, enabled or not, in file order."""
        return tuple(p.name for p in self.primitives)

    def get(self, name: str) -> Primitive:
        """The primitive called name, or ParamError listing the names there are."""
        for primitive in self.primitives:
            if primitive.name == name:
                return primitive
        raise ParamError(f"{self.origin}: no primitive {name!r}; there are {', '.join(self.names)}")

    def specs(self, base: Mapping[str, Key] = PARAMS) -> dict[str, Key]:
        """The parameter table of a CPG running this set: base plus the declared amplitudes."""
        return {**base, **self.amplitudes}

    def merged(self, other: PrimitiveSet) -> PrimitiveSet:
        """This set with other's primitives appended and its amplitudes added (names distinct)."""
        for kind, mine, theirs in (("primitive", self.names, other.names),
                                   ("amplitude", self.amplitudes, other.amplitudes)):
            clash = set(mine) & set(theirs)
            if clash:
                raise ParamError(f"{other.origin}: {kind}(s) {', '.join(sorted(clash))} "
                                 f"already in {self.origin}")
        return _checked(self.primitives + other.primitives,
                        {**self.amplitudes, **other.amplitudes}, f"{self.origin}+{other.origin}")

    def without(self, *names: str) -> PrimitiveSet:
        """This set with the named primitives switched off (``enabled: false``)."""
        for name in names:
            self.get(name)
        return PrimitiveSet(tuple(replace(p, enabled=False) if p.name in names else p
                                  for p in self.primitives), self.amplitudes, self.origin)

    @classmethod
    def from_yaml(cls, text: str, origin: str = "<yaml>") -> PrimitiveSet:
        """Parse and validate a primitive set from YAML text."""
        try:
            data = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise ParamError(f"{origin}: not valid YAML: {exc}") from exc
        return cls.from_mapping(data, origin)

    @classmethod
    def from_mapping(cls, data: object, origin: str = "<mapping>") -> PrimitiveSet:
        """Validate a primitive set given as the mapping its YAML loads to."""
        if not isinstance(data, dict) or not set(data) <= {"primitives", "amplitudes"}:
            raise ParamError(f"{origin}: a primitive set is a mapping with 'primitives' "
                             f"(and optionally 'amplitudes')")
        amplitudes = _parse_amplitudes(data.get("amplitudes") or {}, origin)
        entries = data.get("primitives")
        if not isinstance(entries, dict) or not entries:
            raise ParamError(f"{origin}: 'primitives' must map primitive names to definitions")
        primitives = tuple(_parse_primitive(str(name), spec, f"{origin}: primitives.{name}")
                           for name, spec in entries.items())
        return _checked(primitives, amplitudes, origin)


def load_primitives(path: str | Path | None = None) -> PrimitiveSet:
    """Load a primitive set from a YAML file, or the paper's six (the default) without a path."""
    if path is None:
        text = resources.files("darwind.cpg").joinpath("primitives.yaml").read_text("utf-8")
        return PrimitiveSet.from_yaml(text, "darwind/cpg/primitives.yaml")
    return PrimitiveSet.from_yaml(Path(path).read_text(encoding="utf-8"), str(path))


def _checked(primitives: tuple[Primitive, ...], amplitudes: Mapping[str, Key],
             origin: str) -> PrimitiveSet:
    """Check that every amplitude a primitive uses is a known parameter, then build the set."""
    specs = {**PARAMS, **amplitudes}
    for primitive in primitives:
        for combo in primitive.weights.values():
            for amp in combo:
                if amp not in specs:
                    raise ParamError(f"{origin}: primitives.{primitive.name} uses amplitude "
                                     f"{amp!r}, which is neither in darwind.cpg.params.PARAMS "
                                     f"nor declared under 'amplitudes:'")
    return PrimitiveSet(primitives, dict(amplitudes), origin)


def parse_angle(value: object, where: str) -> float:
    """A number of radians, or an expression like "pi/2", "-pi", "2*pi/3", as a float."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        if math.isfinite(value):
            return float(value)
    elif isinstance(value, str):
        match = _ANGLE.match(value)
        if match:
            sign, factor, divisor = match.groups()
            angle = math.pi * float(factor or 1.0) / float(divisor or 1.0)
            return -angle if sign == "-" else angle
    raise ParamError(f"{where}: {value!r} is not an angle; give radians as a number "
                     f"or an expression like pi/2, -pi, 2*pi/3")


def _parse_amplitudes(data: object, origin: str) -> dict[str, Key]:
    if not isinstance(data, dict):
        raise ParamError(f"{origin}: 'amplitudes' must map amplitude names to their ranges")
    specs = {}
    for name, spec in data.items():
        where = f"{origin}: amplitudes.{name}"
        if not isinstance(name, str) or not name.startswith("A_"):
            raise ParamError(f"{where}: amplitude parameters are named A_<something>")
        if name in PARAMS:
            raise ParamError(f"{where}: already a parameter of darwind.cpg.params.PARAMS; "
                             f"use it without declaring it")
        if not isinstance(spec, dict) or not {"min", "max"} <= set(spec) <= _AMPLITUDE_KEYS:
            raise ParamError(f"{where}: give min and max (and optionally default, description)")
        numbers = {}
        for key in ("min", "max", "default"):
            value = spec.get(key, 0.0)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value):
                raise ParamError(f"{where}.{key}: {value!r} is not a number of degrees")
            numbers[key] = float(value)
        if not numbers["min"] < numbers["max"]:
            raise ParamError(f"{where}: min {numbers['min']:g} must be below "
                             f"max {numbers['max']:g}")
        if not numbers["min"] <= numbers["default"] <= numbers["max"]:
            raise ParamError(f"{where}.default: {numbers['default']:g} is outside "
                             f"{numbers['min']:g} ... {numbers['max']:g}")
        specs[name] = Key(name, float, numbers["min"], numbers["max"], "deg", numbers["default"],
                          str(spec.get("description", "")))
    return specs


def _parse_weights(joints: object, amplitude: str | None,
                   where: str) -> dict[str, dict[str, float]]:
    if not isinstance(joints, dict) or not joints:
        raise ParamError(f"{where}.joints: map joint names ({', '.join(JOINTS)}) to weights")
    weights: dict[str, dict[str, float]] = {}
    for joint, value in joints.items():
        at = f"{where}.joints.{joint}"
        if joint not in JOINTS:
            raise ParamError(f"{at}: unknown joint; the leg joints are {', '.join(JOINTS)}")
        if isinstance(value, dict):
            combo = {}
            for amp, w in value.items():
                if not isinstance(amp, str) or not amp.startswith("A_"):
                    raise ParamError(f"{at}: {amp!r} is not an amplitude name (A_<something>)")
                combo[amp] = _weight(w, f"{at}.{amp}")
        else:
            if amplitude is None:
                raise ParamError(f"{at}: a plain weight multiplies the primitive's 'amplitude', "
                                 f"which is not given; name one, or write {{A_name: weight}}")
            combo = {amplitude: _weight(value, at)}
        weights[joint] = combo
    return weights


def _weight(value: object, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ParamError(f"{where}: {value!r} is not a number (a weight)")
    return float(value)


def _add(*combos: tuple[float, Mapping[str, float]]) -> dict[str, float]:
    total: dict[str, float] = {}
    for sign, combo in combos:
        for amp, w in combo.items():
            total[amp] = total.get(amp, 0.0) + sign * w
    return {amp: w for amp, w in total.items() if w != 0.0}


def _parse_primitive(name: str, spec: object, where: str) -> Primitive:
    if not isinstance(spec, dict):
        raise ParamError(f"{where}: a primitive is a mapping of "
                         f"{', '.join(sorted(_PRIMITIVE_KEYS))}")
    unknown = set(spec) - _PRIMITIVE_KEYS
    if unknown:
        raise ParamError(f"{where}: unknown key(s) {', '.join(sorted(map(str, unknown)))}; "
                         f"allowed: {', '.join(sorted(_PRIMITIVE_KEYS))}")
    shape = spec.get("shape")
    if shape not in SHAPES:
        raise ParamError(f"{where}.shape: {shape!r}; allowed: {', '.join(SHAPES)}")
    sigma = None
    if shape == "bell":
        if "sigma" not in spec:
            raise ParamError(f"{where}.sigma: a bell needs its width sigma (rad)")
        sigma = parse_angle(spec["sigma"], f"{where}.sigma")
        if not 0.0 < sigma <= math.pi:
            raise ParamError(f"{where}.sigma: {spec['sigma']!r} must be in (0, pi]")
    elif "sigma" in spec:
        raise ParamError(f"{where}.sigma: only bells have a width; remove it from a sinusoid")
    psi = parse_angle(spec.get("psi", 0.0), f"{where}.psi")
    amplitude = spec.get("amplitude")
    if amplitude is not None and (not isinstance(amplitude, str) or not amplitude.startswith("A_")):
        raise ParamError(f"{where}.amplitude: {amplitude!r} is not an amplitude name "
                         f"(A_<something>)")
    weights = _parse_weights(spec.get("joints"), amplitude, where)
    parallel = spec.get("parallel_feet", False)
    if not isinstance(parallel, bool):
        raise ParamError(f"{where}.parallel_feet: {parallel!r}; use true or false")
    if parallel:
        listed = {"ankle_pitch", "ankle_roll"} & set(weights)
        if listed:
            raise ParamError(f"{where}: parallel_feet derives the ankles; do not also list "
                             f"{', '.join(sorted(listed))}")
        pitch = _add((1.0, weights.get("hip_pitch", {})), (1.0, weights.get("knee", {})))
        roll = _add((-1.0, weights.get("hip_roll", {})))
        if pitch:
            weights["ankle_pitch"] = pitch
        if roll:
            weights["ankle_roll"] = roll
    right_sign = spec.get("right_sign", 1)
    if right_sign not in (1, -1) or isinstance(right_sign, bool):
        raise ParamError(f"{where}.right_sign: {right_sign!r}; allowed: 1, -1")
    enabled = spec.get("enabled", True)
    if not isinstance(enabled, bool):
        raise ParamError(f"{where}.enabled: {enabled!r}; use true or false")
    description = spec.get("description", "")
    ordered = {joint: weights[joint] for joint in JOINTS if joint in weights}
    return Primitive(name, shape, psi, sigma, ordered, float(right_sign), enabled, str(description))
