"""Head tracking: drive pan/tilt so the ball stays centred; hold, then scan, when it is gone.

A pure controller: ``HeadTracker.step(observation, dt)`` is called every loop cycle with what
``vision_mailbox.take()`` returned (None when no new frame arrived this cycle) and returns the
commanded (pan, tilt) in degrees, ROBOTIS convention: pan + = left, tilt + = up (joint space of
darwind.robot.joints).

Law. A new sighting sets the remaining error to the ball's angle off the optical axis (the
detector's angles: exactly the pan/tilt change that centres it). Every cycle the head moves by
``gain · error · dt``, at most ``max_rate · dt`` and never past the remaining error, and that
move is subtracted from the error; so between camera frames (30 Hz, against the loop's 125 Hz)
the head keeps closing the last measured error without overshooting it, and the next frame
corrects what the latency left. A measured error within ``deadband`` counts as none (no jitter
on a still ball). With ``gain`` = 6 s⁻¹ the head closes 63 % of an error in ≈ 0.17 s, i.e. 0.2
of it per camera frame, well inside the stability limit of a loop with a frame of delay. (ROBOTIS's
Head::MoveTracking is a per-frame signed-square PD; a linear rate law is independent of the
frame rate and of dt.)

Losing the ball (``BallPresence``): NO_BALL frames are counted; for up to ``hold_frames`` of them
the head finishes the last correction and holds (ROBOTIS BallTracker: 15 frames); after that it
scans: pan sweeps between ±scan_pan at scan_rate, the tilt switching between the scan_tilts levels
at each end of a sweep. A camera reported LOST, or no observation at all for ``max_silence_s``,
is not a missing ball but missing eyes: the head goes home and waits.

Limits (defaults): pan ±70° and tilt top +40° are the ROBOTIS Head code defaults; the bottom is
−20°, not Head.cpp's −25°, because darwind.robot.joints allows head_tilt only down to −20.4°
(the Webots self-collision limit), and a command clamped there would disagree with the angle the
ball follower reads. Decided on the physics robot (docs/experiments.md, ball): with ball
following's arrival rule (darwind.behaviour.ball_follow) the walk stops 0.17 m (torso to ball)
from a ball 0.6 m ahead with the bottom at −20°, and 0.14 m with −25° and the joint opened to
it, both within the 0.2 m asked; the 5° more would only bring the ball into kicking range, past
the self-collision limit, so darwind keeps −20°. Home is (0°, 10°), Head.cpp's tilt_home.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from darwind.vision.observation import Observation, Status

class HeadMode(str, enum.Enum):
    """What the head is doing, for telemetry."""

    TRACKING = "tracking"  # the ball is in the last frame
    HOLDING = "holding"  # missing for up to hold_frames frames: finish the last move, then wait
    SCANNING = "scanning"  # the ball is lost; sweeping to find it
    HOME = "home"  # no camera (lost, or silent): resting at home


@dataclass(frozen=True, slots=True)
class HeadConfig:
    """Head tracking parameters (degrees, seconds). The range and the home are the robot's, set
    in daemon.yaml's head section; the rest is the tracking law's own."""

    pan_limits_deg: tuple[float, float]     # right, left
    tilt_limits_deg: tuple[float, float]    # bottom, top
    home_deg: tuple[float, float]           # pan, tilt
    gain_per_s: float = 6.0
    max_rate_deg_s: float = 180.0
    deadband_deg: float = 0.3
    hold_frames: int = 15
    max_silence_s: float = 0.5
    scan_pan_deg: float = 60.0
    scan_tilts_deg: tuple[float, ...] = (20.0, -5.0)
    scan_rate_deg_s: float = 60.0

    def __post_init__(self) -> None:
        for name in ("pan_limits_deg", "tilt_limits_deg"):
            lo, hi = getattr(self, name)
            if not lo < hi:
                raise ValueError(f"head.{name}: {lo, hi} must be (low, high) with low < high")
        for name in ("gain_per_s", "max_rate_deg_s", "max_silence_s", "scan_rate_deg_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"head.{name}: {getattr(self, name)} must be > 0")
        if self.hold_frames < 0 or self.deadband_deg < 0 or self.scan_pan_deg < 0:
            raise ValueError("head.hold_frames, deadband_deg and scan_pan_deg must be >= 0")
        if not self.scan_tilts_deg:
            raise ValueError("head.scan_tilts_deg: needs at least one tilt level")


class BallPresence:
    """Whether the ball counts as seen, from the observations and the time between them.

    ``update(observation, dt)`` each loop cycle; then ``seen`` (the last frame had the ball),
    ``missed`` (NO_BALL frames since the last sighting, or since frames started to arrive), and
    ``camera_ok`` (False until the first frame, and once vision said LOST or has been silent for
    max_silence_s, until a frame arrives again).
    """

    __slots__ = ("max_silence_s", "missed", "seen", "camera_ok", "_silence")

    def __init__(self, max_silence_s: float) -> None:
        self.max_silence_s = max_silence_s
        self.missed = 0
        self.seen = False
        self.camera_ok = False
        self._silence = 0.0

    def update(self, observation: Observation | None, dt: float) -> None:
        """Account for one loop cycle that brought observation (None: nothing new)."""
        if observation is None:
            self._silence += dt
            if self._silence > self.max_silence_s:
                self.camera_ok = False
                self.seen = False
            return
        self._silence = 0.0
        if observation.status is Status.LOST:
            self.camera_ok = False
            self.seen = False
            return
        if not self.camera_ok:
            self.camera_ok = True
            self.missed = 0
        if observation.status is Status.BALL:
            self.seen = True
            self.missed = 0
        else:
            self.seen = False
            self.missed += 1


class HeadTracker:
    """The head-tracking controller; see the module docstring for the law."""

    def __init__(self, config: HeadConfig, *, pan_deg: float | None = None,
                 tilt_deg: float | None = None) -> None:
        self.config = config
        self.pan = config.home_deg[0] if pan_deg is None else clamp(pan_deg, *config.pan_limits_deg)
        self.tilt = (config.home_deg[1] if tilt_deg is None
                     else clamp(tilt_deg, *config.tilt_limits_deg))
        self.presence = BallPresence(config.max_silence_s)
        self.mode = HeadMode.HOME
        self._error = (0.0, 0.0)
        self._scan_dir = 1.0
        self._scan_level = 0

    def step(self, observation: Observation | None, dt: float) -> tuple[float, float]:
        """One loop cycle: take the new observation (or None) and return the (pan, tilt) command."""
        cfg = self.config
        presence = self.presence
        presence.update(observation, dt)
        if presence.seen and observation is not None and observation.detection is not None:
            d, band = observation.detection, cfg.deadband_deg
            self._error = (d.angle_x_deg if abs(d.angle_x_deg) > band else 0.0,
                           d.angle_y_deg if abs(d.angle_y_deg) > band else 0.0)
        if not presence.camera_ok:
            self._error = (0.0, 0.0)
            self.mode = HeadMode.HOME
            self.pan = towards(self.pan, cfg.home_deg[0], cfg.scan_rate_deg_s * dt)
            self.tilt = towards(self.tilt, cfg.home_deg[1], cfg.scan_rate_deg_s * dt)
        elif presence.missed <= cfg.hold_frames:
            self.mode = HeadMode.TRACKING if presence.seen else HeadMode.HOLDING
            ex, ey = self._error
            mx, my = self._move(ex, dt), self._move(ey, dt)
            pan = clamp(self.pan + mx, *cfg.pan_limits_deg)
            tilt = clamp(self.tilt + my, *cfg.tilt_limits_deg)
            # what a limit stopped stays
            self._error = (ex - (pan - self.pan), ey - (tilt - self.tilt))
            self.pan, self.tilt = pan, tilt
        else:
            if self.mode is not HeadMode.SCANNING:
                self._error = (0.0, 0.0)
                self._scan_dir = 1.0 if self.pan >= 0.0 else -1.0  # first towards where it was lost
            self.mode = HeadMode.SCANNING
            self._scan(dt)
        return self.pan, self.tilt

    def _move(self, error: float, dt: float) -> float:
        """The share of error to close in dt: gain·error·dt, rate-limited, never past error."""
        cfg = self.config
        step = clamp(cfg.gain_per_s * error * dt, -cfg.max_rate_deg_s * dt, cfg.max_rate_deg_s * dt)
        return step if abs(step) < abs(error) else error

    def _scan(self, dt: float) -> None:
        """Advance the scan: pan sweeps ±scan_pan, tilt switches level at each end of a sweep."""
        cfg = self.config
        lo = max(-cfg.scan_pan_deg, cfg.pan_limits_deg[0])
        hi = min(cfg.scan_pan_deg, cfg.pan_limits_deg[1])
        end = hi if self._scan_dir > 0 else lo
        self.pan = towards(self.pan, end, cfg.scan_rate_deg_s * dt)
        if self.pan == end:
            self._scan_dir = -self._scan_dir
            self._scan_level = (self._scan_level + 1) % len(cfg.scan_tilts_deg)
        level = clamp(cfg.scan_tilts_deg[self._scan_level], *cfg.tilt_limits_deg)
        self.tilt = towards(self.tilt, level, cfg.scan_rate_deg_s * dt)


def clamp(x: float, lo: float, hi: float) -> float:
    """x limited to [lo, hi]."""
    return lo if x < lo else hi if x > hi else x


def towards(x: float, target: float, max_step: float) -> float:
    """x moved towards target by at most max_step, landing on it exactly when within reach."""
    if abs(target - x) <= max_step:
        return target
    return x + max_step if target > x else x - max_step
