"""Synthetic foot loads from the legs' phases, for traces and tests of phase regulation.

A pure stand-in for the foot sensors: each foot is on the ground from its touchdown phase to
its lift-off phase and in the air otherwise; the robot's weight is shared between the feet in
proportion to how firmly each is down. Shifting touchdown or lift-off away from the nominal
pi/2 and -pi/2 (conventions.py) produces the paper's Fig. 17 situations: an early touchdown
(advance into stance), an early unload (advance into swing), and with touchdown on time or late
the lifting foot still bearing the whole body at -pi/2 (hold at the stance-to-swing boundary:
the other foot takes weight only from pi/2, and the share is what the hold watches).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from darwind.cpg.conventions import HALF_PI, TWO_PI

ROBOT_WEIGHT_N = 2.9 * 9.81  # DARwIn-OP, 2.9 kg (EM-OP; docs/robot.md, The whole robot)


@dataclass(frozen=True, slots=True)
class SyntheticLoads:
    """Foot loads (N) as a function of (phi_L, phi_R): loaded in stance, unloaded in swing."""

    touchdown: float = 0.0    # rad: a foot lands at phase pi/2 + touchdown (< 0: early)
    liftoff: float = 0.0      # rad: a foot leaves at phase -pi/2 + liftoff (> 0: late)
    transition: float = 0.15  # rad over which a foot's contact builds up and fades
    weight: float = ROBOT_WEIGHT_N

    def __post_init__(self) -> None:
        stance = math.pi + self.liftoff - self.touchdown
        if not 2.0 * self.transition < stance < TWO_PI:
            raise ValueError(f"touchdown {self.touchdown:g} and liftoff {self.liftoff:g} rad leave "
                             f"a stance of {stance:g} rad; it must lie between twice the "
                             f"transition ({2 * self.transition:g}) and 2*pi")
        if not (self.transition > 0.0 and self.weight > 0.0):
            raise ValueError("transition and weight must be positive")

    def contact(self, phase: float) -> float:
        """How firmly a foot with this phase is down: 0 in the air, 1 in full contact."""
        into = (phase - HALF_PI - self.touchdown) % TWO_PI
        stance = math.pi + self.liftoff - self.touchdown
        if into > stance:
            return 0.0
        return min(1.0, into / self.transition, (stance - into) / self.transition)

    def __call__(self, phase_left: float, phase_right: float) -> tuple[float, float]:
        """(load_left, load_right) in newtons for the legs' phases."""
        left, right = self.contact(phase_left), self.contact(phase_right)
        total = left + right
        if total == 0.0:
            return 0.0, 0.0
        return self.weight * left / total, self.weight * right / total
