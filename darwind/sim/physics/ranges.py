"""The physics body's uncertain parameters: each one's nominal value, plausible range and source.

``Variant`` holds them all at once (the nominal body by default); darwind.sim.physics.body's
``PhysicsBody.vary`` applies one to a built body in place. ``UNCERTAIN`` lists them with their
ranges, the rows of the sensitivity table (``darwind experiment sensitivity``,
docs/physics-model.md). The ranges are what the sources allow, not what makes a walk work: the
nominal values are the sources' best estimates and stay inside their ranges.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Callable

from darwind.robot import facts as F
from darwind.robot.facts import Vec3
from darwind.sim.physics.model import Contact, Scene, ServoModel


@dataclass(frozen=True, slots=True)
class Variant:
    """Every uncertain parameter of the physics body and its floor (nominal by default)."""

    servo: ServoModel = ServoModel()
    contact: Contact = Contact()
    floor_friction: float = Scene().friction
    torso_com: Vec3 = F.TORSO_COM
    sole_length_m: float = F.SOLE.size[0]


@dataclass(frozen=True, slots=True)
class Uncertain:
    """One uncertain parameter: its range, its source, and how to read and set it in a Variant."""

    name: str
    unit: str
    low: float
    high: float
    source: str
    get: Callable[[Variant], float]
    put: Callable[[Variant, float], Variant]

    @property
    def nominal(self) -> float:
        """The nominal body's value."""
        return self.get(Variant())

    def at(self, value: float) -> Variant:
        """The nominal body with this parameter at `value`."""
        return self.put(Variant(), value)


def _servo(field: str) -> tuple[Callable[[Variant], float], Callable[[Variant, float], Variant]]:
    def get(v: Variant) -> float:
        return float(getattr(v.servo, field))

    def put(v: Variant, value: float) -> Variant:
        return dataclasses.replace(v, servo=dataclasses.replace(v.servo, **{field: value}))
    return get, put


def _torso(axis: int) -> tuple[Callable[[Variant], float], Callable[[Variant, float], Variant]]:
    def get(v: Variant) -> float:
        return v.torso_com[axis]

    def put(v: Variant, value: float) -> Variant:
        com = list(v.torso_com)
        com[axis] = value
        return dataclasses.replace(v, torso_com=(com[0], com[1], com[2]))
    return get, put


def _field(name: str) -> tuple[Callable[[Variant], float], Callable[[Variant, float], Variant]]:
    def get(v: Variant) -> float:
        return float(getattr(v, name))

    def put(v: Variant, value: float) -> Variant:
        change: dict[str, Any] = {name: value}
        return dataclasses.replace(v, **change)
    return get, put


def _contact_get(v: Variant) -> float:
    return v.contact.timeconst


def _contact_put(v: Variant, value: float) -> Variant:
    return dataclasses.replace(v, contact=dataclasses.replace(v.contact, timeconst=value))


UNCERTAIN: tuple[Uncertain, ...] = (
    Uncertain("stiffness at P 32", "N m/rad", 12.1, 13.8,
              "BAM's MX firmware P term with the e-Manual's stall torque at 11.1-12.6 V",
              *_servo("stiffness_at_p32")),
    Uncertain("back-EMF damping (share of 0.434)", "", 0.75, 1.35,
              "BAM's kt^2/R fits against the datasheets: MX-64 0.73-1.22, MX-106 0.91-1.36",
              *_servo("back_emf_share")),
    Uncertain("gear viscous damping", "N m s/rad", 0.001, 0.02,
              "BAM's MX-64/MX-106 viscous friction scaled by stall torque: 0.0003-0.018",
              *_servo("damping")),
    Uncertain("armature (reflected rotor)", "kg m^2", 0.0019, 0.0045,
              "BAM's MX-64 rotor scaled by the motors' torque ratio, to its square",
              *_servo("armature")),
    Uncertain("gear dry friction", "N m", 0.02, 0.05,
              "BAM's MX-64/MX-106 Coulomb and Stribeck friction scaled by stall torque",
              *_servo("frictionloss")),
    Uncertain("contact time constant", "s", 0.005, 0.02,
              "estimate: 0.026 mm (stiff sole on pads) to 0.35 mm (MuJoCo's default) of sink",
              _contact_get, _contact_put),
    Uncertain("floor friction", "", 0.6, 1.2,
              "plastic sole on wood or lino (about 0.6) to rubber-padded soles (above 1)",
              *_field("floor_friction")),
    Uncertain("torso CoM x", "m", F.TORSO_COM[0] - 0.010, F.TORSO_COM[0] + 0.010,
              "CAD value -19.3 mm; +/-10 mm covers where battery and PC boards can sit",
              *_torso(0)),
    Uncertain("torso CoM z", "m", F.TORSO_COM[2] - 0.010, F.TORSO_COM[2] + 0.010,
              "CAD value -38.7 mm; +/-10 mm as for x",
              *_torso(2)),
    Uncertain("sole length", "m", 0.0923, F.SOLE.size[0],
              "NUbots' measured heel 45.1 + toe 47.2 mm (the pads) to Webots' 105 mm box",
              *_field("sole_length_m")),
)
