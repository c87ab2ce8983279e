"""What vision tells the rest of darwind: a detection, and an observation stamped in time.

Pure records, no OpenCV and no numpy, so the loop and the behaviour laws can import them on any
machine and they pickle cheaply between the vision process and the daemon.

Angles follow the ROBOTIS BallTracker: ``angle_x_deg`` > 0 when the ball is left of the image
centre, ``angle_y_deg`` > 0 when it is above; i.e. the head pan and tilt changes (pan + = left,
tilt + = up) that would centre it.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class Detection:
    """One ball found in one image: where, how big, how sure."""

    centre_px: tuple[float, float]  # (x, y), sub-pixel; pixel i's centre is at coordinate i
    radius_px: float
    angle_x_deg: float  # + = ball left of the optical axis
    angle_y_deg: float  # + = ball above the optical axis
    area: int  # pixels in the accepted blob, after clean-up
    confidence: float  # 0..1, see darwind.vision.detect


class Status(str, enum.Enum):
    """What a vision observation says about the ball."""

    BALL = "ball"  # seen in this frame: ``detection`` is set
    NO_BALL = "no_ball"  # a frame arrived and the ball is not in it
    LOST = "lost"  # no frames: camera failed, unplugged, or the stream ended; ``reason`` says


@dataclass(frozen=True, slots=True)
class Observation:
    """One message from vision to the loop; ``timestamp`` is time.monotonic() at capture."""

    timestamp: float
    status: Status
    detection: Detection | None = None
    frame_index: int = -1
    reason: str = ""

    @property
    def ball(self) -> Detection | None:
        """The detection when the ball was seen, else None."""
        return self.detection if self.status is Status.BALL else None
