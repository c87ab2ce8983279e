"""How the loop runs and reacts (LoopConfig, filled by darwind.config from daemon.yaml), and the
few fixed times and counts of its behaviour that are not settings."""

from __future__ import annotations

from dataclasses import dataclass

from darwind.behaviour.ball_follow import BallFollowConfig
from darwind.behaviour.battery import BatteryConfig
from darwind.behaviour.buttons import ButtonConfig
from darwind.behaviour.fall import FallThresholds
from darwind.behaviour.head import HeadConfig
from darwind.behaviour.leds import LedConfig
from darwind.startup import ServoSetup

ENGINE_MOVE_S = 1.5   # a switch of engines moves the robot to the new one's stance this slowly
RECOVER = ("off", "command", "auto")   # after a fall: stay down, get up on `getup`, get up
AUTO_GETUPS = 3        # fall.recover auto: get-ups in a row without a command in between
STANCE_AFTER_MOTION_S = 0.5   # the shortest move from a motion's last pose to the stance


@dataclass(frozen=True)
class LoopConfig:
    """How the loop runs and reacts: darwind.config fills it from daemon.yaml, where every
    default is."""

    rate_hz: float
    preset: str
    engine: str                          # the gait engine at start-up (darwind.gait.ENGINES)
    startup_move_s: float                # the slow move to the offset posture
    max_joint_speed_dps: float           # and no joint faster than this on the way
    stale_cycles: int                    # a device silent longer than this stops the walk
    safe_state: str                      # "crouch" or "torque_off"
    safe_move_s: float                   # time to reach the crouch in the safe state
    shutdown_timeout_s: float            # SIGTERM: longest wait for the walk to ramp down
    fall: FallThresholds
    head: HeadConfig
    ball_follow: BallFollowConfig
    servos: ServoSetup                   # start-up's gains; a motion's P gains start from them
    recover: str                         # after a fall: one of RECOVER
    buttons: ButtonConfig                # the CM-730's MODE and START
    leds: LedConfig                      # its LED panel, head and eyes
    battery: BatteryConfig               # the low-battery warning and the cut-off
