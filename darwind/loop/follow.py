"""Ball following in the loop: the head tracks the ball, the walk follows the head.

The laws are darwind.behaviour's (HeadTracker, BallFollower: pure, a step a cycle); this part
holds them for the mode's duration, turns the follower's command into the gait engine's walk
command, and starts or stops the walk as the ball comes into reach or goes out of it.
"""

from __future__ import annotations

import logging

from darwind.behaviour.ball_follow import BallFollowConfig, BallFollower
from darwind.behaviour.head import HeadConfig, HeadTracker
from darwind.gait import GaitEngine
from darwind.vision.observation import Observation

log = logging.getLogger("darwind.loop")


class Following:
    """The head tracker and the follower of one stretch of ball_follow mode."""

    def __init__(self, head: HeadConfig, follow: BallFollowConfig) -> None:
        self._head_config, self._follow_config = head, follow
        self.head = HeadTracker(head)
        self.follower = BallFollower(follow)
        self.arrived = False     # the ball is at the feet: the walk has stopped there

    def restart(self, pan_deg: float, tilt_deg: float) -> None:
        """A new stretch of ball following, the head starting where it points now."""
        self.head = HeadTracker(self._head_config, pan_deg=pan_deg, tilt_deg=tilt_deg)
        self.follower = BallFollower(self._follow_config)
        self.arrived = False

    def step(self, observation: Observation | None, dt: float, gait: GaitEngine,
             may_walk: bool) -> tuple[float, float]:
        """One cycle: the head's (pan, tilt) target in degrees; the walk command set on `gait`,
        the walk started when the follower asks and `may_walk` (no fault, no shutdown, battery
        above its cut-off), stopped when it asks to stop."""
        pan, tilt = self.head.step(observation, dt)
        cmd = self.follower.step(observation, pan, tilt, dt)
        if cmd.arrived is not self.arrived:      # a transition: rare, worth a line
            self.arrived = cmd.arrived
            log.info("ball following: %s", "the ball is at the feet; walk stopped"
                     if cmd.arrived else "the ball moved away; following it")
        gait.set_walk(round(cmd.a_compass, 3), round(cmd.a_turn, 3), 0.0)
        if cmd.walk and not gait.walking and may_walk:
            gait.start()
        elif not cmd.walk and gait.walking:
            gait.stop()
        return pan, tilt
