"""Shared pieces of the physics tests: holding a pose and decoding the boards (the body alone), and
a walk of the daemon as shipped on the physics robot (darwind.experiments.rig: its own loop,
start-up, foot decoders, calibration and supervision, in lockstep through the simulated bus)."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Mapping

from darwind.experiments.rig import Rig
from darwind.robot.calibration import load_calibration
from darwind.robot.joints import JOINTS, LEFT, RIGHT
from darwind.robot.sensors import Cm730Decoder, FootDecoder, FootLoad
from darwind.sim.physics.body import PhysicsBody
from darwind.telemetry.record import EVENT_BITS, names_of

CYCLE_S = 0.008                       # the daemon's bus cycle
P32 = [32] * len(JOINTS)
TORQUE_ON = [True] * len(JOINTS)
CALIBRATION = load_calibration()      # calibration/default.yaml, as the daemon reads it
FEET = {RIGHT: FootDecoder(CALIBRATION.fsr.right), LEFT: FootDecoder(CALIBRATION.fsr.left)}
IMU = Cm730Decoder(CALIBRATION.imu)
FALLEN_UPRIGHT = 0.5                  # torso tilted past 60 deg: fallen
AFTER_FALL_S = 1.0                    # a walk ends this long after a fall (the daemon has gone
#                                       safe by then): what a fallen robot does is not measured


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


@dataclass(frozen=True, slots=True)
class WalkResult:
    """How a walk went: progress of the torso, whether and when it fell, what it cost."""

    forward_m: float
    sideways_m: float
    yaw_deg: float
    fell_at_s: float | None
    min_upright: float
    wall_s: float
    simulated_s: float
    events: Mapping[str, int]    # phase-regulation triggers, from the daemon's telemetry
    phase_travel_rad: float      # how far the left leg's phase ran, from the telemetry
    mode: str                    # the daemon's mode at the end (walk, or safe after a fall)

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall second of the walk (the daemon's loop, bus and physics)."""
        return self.simulated_s / self.wall_s


def walk(preset: str, seconds: float, *, slope_deg: float = 0.0,
         **values: float | bool) -> WalkResult:
    """The daemon stands the robot up in `preset`'s offsets (on a floor rising `slope_deg`
    towards its forward), takes `values` (walk.set's CPG names) and walks `seconds`, or until
    AFTER_FALL_S after a fall."""
    rig = Rig(preset, slope_deg=slope_deg).standing()
    try:
        body, loop = rig.truth, rig.loop
        loop.walk_set(values)
        x0, y0, _ = body.truth_torso_position()
        yaw0 = body.truth_yaw()
        t0 = rig.time
        state = {"fell_at": None, "min_up": 1.0, "turned": 0.0, "yaw": yaw0, "travel": 0.0,
                 "phase": loop.cpg.phases[0]}
        events: dict[str, int] = {}
        ring, seen = rig.daemon.ring, rig.daemon.ring.seq

        def watch(r: Rig) -> None:
            up = r.truth.truth_upright()
            state["min_up"] = min(state["min_up"], up)
            if state["fell_at"] is None and up < FALLEN_UPRIGHT:
                state["fell_at"] = r.time - t0
            yaw = r.truth.truth_yaw()
            state["turned"] += math.remainder(yaw - state["yaw"], 2 * math.pi)
            state["yaw"] = yaw
            record = ring.latest()
            phase = float(record["phase"][0])
            state["travel"] += math.remainder(phase - state["phase"], 2 * math.pi)
            state["phase"] = phase
            for name in names_of(int(record["events"]), EVENT_BITS):
                mechanism = name.rsplit("_", 1)[0]
                events[mechanism] = events.get(mechanism, 0) + 1

        def fallen_long_enough() -> bool:
            return state["fell_at"] is not None and rig.time - t0 > state["fell_at"] + AFTER_FALL_S

        loop.walk_start()
        start = time.perf_counter()
        rig.run(seconds, until=fallen_long_enough, each=watch)
        wall = time.perf_counter() - start
        assert ring.seq - seen == round((rig.time - t0) / loop.dt)   # every cycle published
        x, y, _ = body.truth_torso_position()
        return WalkResult(x - x0, y - y0, math.degrees(state["turned"]), state["fell_at"],
                          state["min_up"], wall, rig.time - t0, events, state["travel"],
                          loop.mode)
    finally:
        rig.close()
