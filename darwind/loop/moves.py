"""A timed, eased move of every joint: how the loop goes from one posture to another (start-up,
the safe state's crouch, a new stance)."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass
class Move:
    """A timed, cosine-eased move of every joint from one posture to another."""

    start: list[float]
    end: list[float]
    duration: float
    t: float = 0.0

    def step(self, dt: float, out: list[float]) -> bool:
        """Write this cycle's posture into `out`; True once the move is complete."""
        self.t += dt
        s = (1.0 if self.t >= self.duration
             else 0.5 - 0.5 * math.cos(math.pi * self.t / self.duration))
        for i, (a, b) in enumerate(zip(self.start, self.end)):
            out[i] = a + (b - a) * s
        return s >= 1.0
