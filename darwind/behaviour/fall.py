"""Fall detection from the accelerometer, fast enough to stop within 250 ms.

The ROBOTIS framework averages the forward/back accelerometer over 30 cycles (240 ms) and calls
the robot fallen forward below 390 counts (about -0.95 g) and backward above 580 (+0.53 g).
That average alone uses up the whole 250 ms budget, so darwind keeps the framework's thresholds
(converted to g, configurable) but averages over a short window (daemon.yaml's 5 cycles, 40 ms:
enough to reject a single jolt from a foot strike) and also watches the sideways axis, which the
framework ignores although a DARwIn-OP falls sideways as readily.

Inputs are in g, on the CM-730's register axes as darwind.robot.sensors reports them, read the
way the framework reads them: accelerometer Y is forward/back (it falls low when the robot
pitches forward) and X is right/left. Upright, both read about 0 g.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class FallThresholds:
    """Where the mean acceleration along an axis means the trunk is down (g), and how many
    cycles the mean takes; the values are daemon.yaml's safety.fall_* settings."""

    forward_g: float      # mean Y below this: fallen forward (pitched forward, Y reads -g)
    backward_g: float     # mean Y above this: fallen backward
    side_g: float         # |mean X| beyond this: lying on a side
    window: int           # cycles averaged (8 ms each)


# The board's X sign is UNCONFIRMED (docs/robot.md, IMU), so a sideways fall is not given a side.
NONE, FORWARD, BACKWARD, SIDEWAYS = "none", "forward", "backward", "sideways"


class FallDetector:
    """Moving average of the accelerometer, checked against FallThresholds each cycle."""

    __slots__ = ("thresholds", "_x", "_y", "_k", "_sx", "_sy", "_n", "state")

    def __init__(self, thresholds: FallThresholds) -> None:
        if thresholds.window < 1:
            raise ValueError(f"fall window must be at least 1 cycle, got {thresholds.window}")
        self.thresholds = thresholds
        w = thresholds.window
        self._x = [0.0] * w
        self._y = [0.0] * w
        self._k = 0
        self._sx = 0.0
        self._sy = 0.0
        self._n = 0
        self.state = NONE

    def update(self, forward_g: float, side_g: float) -> str:
        """Add one sample (CM-730 accel Y, accel X); return the fall direction, or NONE."""
        k = self._k
        self._sx += forward_g - self._x[k]
        self._sy += side_g - self._y[k]
        self._x[k] = forward_g
        self._y[k] = side_g
        self._k = (k + 1) % len(self._x)
        if self._n < len(self._x):
            self._n += 1
            if self._n < len(self._x):
                return self.state
        th = self.thresholds
        mx = self._sx / self._n
        my = self._sy / self._n
        if mx < th.forward_g:
            self.state = FORWARD
        elif mx > th.backward_g:
            self.state = BACKWARD
        elif my > th.side_g or my < -th.side_g:
            self.state = SIDEWAYS
        else:
            self.state = NONE
        return self.state

    def reset(self) -> None:
        """Forget the history (after the robot was put back on its feet)."""
        FallDetector.__init__(self, self.thresholds)
