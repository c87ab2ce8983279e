"""Shared pieces of the physics tests: holding a pose, decoding the boards, a CPG walk."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Mapping

from darwind.cpg import Cpg
from darwind.robot.calibration import load_calibration
from darwind.robot.convert import ServoMap
from darwind.robot.joints import CPG_TARGET_JOINTS, JOINTS, LEFT, RIGHT
from darwind.robot.sensors import Cm730Decoder, FootDecoder, FootLoad
from darwind.sim.physics.body import PhysicsBody, standing_pose

CYCLE_S = 0.008                       # the daemon's bus cycle
P32 = [32] * len(JOINTS)
TORQUE_ON = [True] * len(JOINTS)
CALIBRATION = load_calibration()      # calibration/default.yaml, as the daemon reads it
FEET = {RIGHT: FootDecoder(CALIBRATION.fsr.right), LEFT: FootDecoder(CALIBRATION.fsr.left)}
IMU = Cm730Decoder(CALIBRATION.imu)
FALLEN_UPRIGHT = 0.5                  # torso tilted past 60 deg: fallen


def hold(body: PhysicsBody, pose: Mapping[str, float], seconds: float,
         p_gains: list[int] = P32, torque: list[bool] = TORQUE_ON) -> None:
    """Step the body in 8 ms cycles with every servo commanded to `pose`."""
    goals = body.counts_for(pose)
    for _ in range(round(seconds / CYCLE_S)):
        body.step(CYCLE_S, goals, p_gains, torque)


def foot(body: PhysicsBody, side: str) -> FootLoad:
    """The FSR board's registers on `side` through the daemon's decoder (default calibration)."""
    r = body.fsr(side)
    block = b"".join(c.to_bytes(2, "little") for c in r.cells) + bytes((r.x, r.y))
    return FEET[side].decode(block)


def accel_g(body: PhysicsBody) -> tuple[float, float, float]:
    """The accelerometer in g, decoded as the daemon decodes it (default calibration)."""
    c = body.imu_counts()
    return IMU.accel_g(c.accel_x, c.accel_y, c.accel_z)


def loads_n(body: PhysicsBody) -> tuple[float, float]:
    """(left, right) foot load in N: the sum of the four cells, as the CPG is fed."""
    return sum(body.fsr(LEFT).cells) / 1000.0, sum(body.fsr(RIGHT).cells) / 1000.0


@dataclass(frozen=True, slots=True)
class WalkResult:
    """How a CPG walk went: progress of the torso, whether and when it fell, what it cost."""

    forward_m: float
    sideways_m: float
    yaw_deg: float
    fell_at_s: float | None
    min_upright: float
    wall_s: float
    simulated_s: float

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall second of the walk (physics + CPG + sensor reads)."""
        return self.simulated_s / self.wall_s


def walk(params: Mapping[str, float | bool], seconds: float, body: PhysicsBody | None = None,
         settle_s: float = 1.0) -> WalkResult:
    """Stand in the CPG's offsets, start it, run it for `seconds` with the FSR loads fed back.

    Each 8 ms: read both boards, step the CPG with the loads, encode its 12 targets with the
    daemon's ServoMap (no offsets), hold the arms and head in their standing pose.
    """
    cpg = Cpg(params)
    pose = standing_pose(cpg)
    body = body if body is not None else PhysicsBody(pose=pose)
    hold(body, pose, settle_s)
    goals = body.counts_for(pose)
    legs = ServoMap(CPG_TARGET_JOINTS, {})
    slots = [j.id - 1 for j in CPG_TARGET_JOINTS]
    x0, y0, _ = body.truth_torso_position()
    yaw0 = body.truth_yaw()
    cpg.start()
    fell_at, min_up = None, 1.0
    t0, start = body.time, time.perf_counter()
    for _ in range(round(seconds / CYCLE_S)):
        out = cpg.step(CYCLE_S, *loads_n(body))
        legs.encode(out.targets)
        for slot, goal in zip(slots, legs.goals):
            goals[slot] = goal
        body.step(CYCLE_S, goals, P32, TORQUE_ON)
        up = body.truth_upright()
        min_up = min(min_up, up)
        if fell_at is None and up < FALLEN_UPRIGHT:
            fell_at = body.time - t0
    wall = time.perf_counter() - start
    x, y, _ = body.truth_torso_position()
    return WalkResult(x - x0, y - y0, math.degrees(body.truth_yaw() - yaw0), fell_at, min_up,
                      wall, body.time - t0)
