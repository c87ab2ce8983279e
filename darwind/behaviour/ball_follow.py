"""Ball following (seed §4.4): walk where the head looks, A_compass from tilt, A_turn from pan.

A pure law: ``BallFollower.step(observation, pan_deg, tilt_deg, dt)`` each loop cycle, with what
the vision mailbox gave (None if nothing new) and the head angles that head tracking commanded
(as the ROBOTIS BallFollower uses the commanded, not the measured, head joints). It returns a
``FollowCommand``: the two CPG amplitudes and whether to walk.

Mapping (configurable, defaults from the seed):

- A_compass = compass_feet + (compass_horizon − compass_feet)·(tilt − tilt_feet)/(tilt_horizon −
  tilt_feet), clamped between the two: gaze at the horizon → 12, at the feet → 0. The tilt that
  looks at the horizon is +40°: ROBOTIS Head.cpp sets its limits from the eye's tilt offset,
  top = EYE_TILT_OFFSET_ANGLE (40°) and bottom = 40° − 65°, and BallFollower's "tilt %"
  (tilt − bottom)/(top − bottom) is this same mapping. The feet are the head's bottom limit
  (darwind.behaviour.head.TILT_LIMITS_DEG), so the lowest gaze gives exactly 0.
- A_turn = turn_full · pan / pan_full_deg, clamped to ±turn_max: pan ±90° → ±15. Pan + = left,
  so A_turn + = turn left (darwind.cpg.conventions: + A_turn turns the robot left).

Smoothing: while following, each amplitude tracks its target through a first-order lag
(time constant tau) whose slew is also rate-limited; the walk starts on the first sighting.
When the ball has been missing for more than ``lost_frames`` frames, or the camera is lost or
silent (darwind.behaviour.head.BallPresence), the targets become 0 and both amplitudes ramp
down linearly at ``stop_rate_per_s`` (which reaches 0 exactly, unlike the lag); ``walk`` turns
False once both are 0, as ROBOTIS BallFollower stops Walking only when goal and current values
are all zero. A new sighting resumes following.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from darwind.behaviour.head import TILT_LIMITS_DEG, BallPresence, clamp, towards
from darwind.vision.observation import Observation


@dataclass(frozen=True, slots=True)
class BallFollowConfig:
    """Ball-following parameters (CPG amplitudes in degrees, head angles in degrees, seconds)."""

    compass_horizon: float = 12.0
    compass_feet: float = 0.0
    tilt_horizon_deg: float = 40.0
    tilt_feet_deg: float = TILT_LIMITS_DEG[0]
    turn_full: float = 15.0
    pan_full_deg: float = 90.0
    turn_max: float = 15.0
    compass_tau_s: float = 0.5
    compass_rate_per_s: float = 8.0
    turn_tau_s: float = 0.3
    turn_rate_per_s: float = 20.0
    stop_rate_per_s: float = 24.0
    lost_frames: int = 10
    max_silence_s: float = 0.5

    def __post_init__(self) -> None:
        if self.tilt_horizon_deg == self.tilt_feet_deg:
            raise ValueError(f"ball_follow.tilt_horizon_deg and tilt_feet_deg are both "
                             f"{self.tilt_feet_deg}: they must differ")
        if self.pan_full_deg <= 0:
            raise ValueError(f"ball_follow.pan_full_deg: {self.pan_full_deg} must be > 0")
        for name in ("turn_max", "compass_tau_s", "turn_tau_s", "compass_rate_per_s",
                     "turn_rate_per_s", "stop_rate_per_s", "max_silence_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"ball_follow.{name}: {getattr(self, name)} must be > 0")
        if self.lost_frames < 0:
            raise ValueError(f"ball_follow.lost_frames: {self.lost_frames} must be >= 0")


@dataclass(frozen=True, slots=True)
class FollowCommand:
    """What ball following asks of the CPG this cycle."""

    a_compass: float
    a_turn: float
    walk: bool  # False: stop walking (amplitudes are 0)
    following: bool  # the ball is seen or only briefly missing


class BallFollower:
    """The ball-following law; see the module docstring."""

    def __init__(self, config: BallFollowConfig = BallFollowConfig()) -> None:
        self.config = config
        self.presence = BallPresence(config.max_silence_s)
        self.following = False
        self.a_compass = 0.0
        self.a_turn = 0.0

    def targets(self, pan_deg: float, tilt_deg: float) -> tuple[float, float]:
        """(A_compass, A_turn) the head angles ask for, before smoothing."""
        c = self.config
        share = (tilt_deg - c.tilt_feet_deg) / (c.tilt_horizon_deg - c.tilt_feet_deg)
        compass = c.compass_feet + (c.compass_horizon - c.compass_feet) * share
        lo, hi = sorted((c.compass_feet, c.compass_horizon))
        turn = c.turn_full * pan_deg / c.pan_full_deg
        return clamp(compass, lo, hi), clamp(turn, -c.turn_max, c.turn_max)

    def step(self, observation: Observation | None, pan_deg: float, tilt_deg: float,
             dt: float) -> FollowCommand:
        """One loop cycle: new observation (or None), commanded head angles → CPG command."""
        c = self.config
        presence = self.presence
        presence.update(observation, dt)
        if presence.camera_ok and presence.seen:
            self.following = True
        elif not presence.camera_ok or presence.missed > c.lost_frames:
            self.following = False
        if self.following:
            compass, turn = self.targets(pan_deg, tilt_deg)
            self.a_compass = _lag(self.a_compass, compass, c.compass_tau_s, c.compass_rate_per_s, dt)
            self.a_turn = _lag(self.a_turn, turn, c.turn_tau_s, c.turn_rate_per_s, dt)
        else:
            self.a_compass = towards(self.a_compass, 0.0, c.stop_rate_per_s * dt)
            self.a_turn = towards(self.a_turn, 0.0, c.stop_rate_per_s * dt)
        walk = self.following or self.a_compass != 0.0 or self.a_turn != 0.0
        return FollowCommand(self.a_compass, self.a_turn, walk, self.following)


def _lag(x: float, target: float, tau: float, rate: float, dt: float) -> float:
    """First-order step of x towards target (time constant tau), slew limited to rate·dt."""
    step = (target - x) * (1.0 - math.exp(-dt / tau))
    return x + clamp(step, -rate * dt, rate * dt)
