"""The MuJoCo body plugged into the simulated bus:
`SimulatedRobot(config, body=PhysicsBackend(...))`.

darwind.sim.robot.SimulatedRobot keeps the devices, registers and wire timing; this adapter makes a
darwind.sim.physics.body.PhysicsBody its `Body` (darwind.sim.body; darwind.sim.build.build_robot
plugs one in when the options ask for physics): at each of the host's cycle requests (SYNC_WRITE,
BULK_READ; or on every tick with a wall clock) it reads every servo's Goal Position, P Gain, Torque
Enable (with DXL power) and Torque Limit from the registers, steps the physics to the request's bus
time in whole physics steps holding those commands, and keeps the joints' present
position/speed/load for the servos to publish. The FSR boards and the CM-730's IMU read the body at
the moment they are read.

The physics clock starts at the first cycle request. Until the host first switches a servo's
torque on, the robot is held where it was put (PhysicsBody.reset: settled on its feet), as a
person holds a limp robot: time passes (the camera films) but nothing moves, so however long the
host takes to open the port, boot the servos and configure them (start-up's own SYNC_WRITEs and
bulk reads come before torque), it finds the robot at rest, not collapsed. After that the body is
free: torque switched off later lets it fall. Ground truth stays on `body` (a PhysicsBody:
truth_* oracles, push, render_*):
the bus never serves it, so nothing that talks to the robot can read it.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Sequence

from darwind.robot.joints import SERVO_IDS
from darwind.robot.sensors import ImuCounts
from darwind.sim.body import ServoRegisters, ServoState
from darwind.sim.feet import FSRReading
from darwind.sim.physics.body import PhysicsBody
from darwind.sim.physics.model import Ball, Scene

if TYPE_CHECKING:
    from darwind.sim.config import SimConfig

WALL_TICK_S = 0.004   # a wall-clock body moves on at least this often between requests


class PhysicsBackend:
    """A PhysicsBody behind the simulated robot's devices (a darwind.sim.body.Body)."""

    def __init__(self, body: PhysicsBody, *, wall_clock: bool = False) -> None:
        self.body = body
        self.wall_clock = wall_clock
        self.tick_s = WALL_TICK_S
        self._t0: float | None = None     # bus time of physics time 0: the first cycle request
        self._held = True                 # held still in someone's hands until torque is on
        self._state: dict[int, ServoState] = {}
        self._publish()

    @classmethod
    def from_config(cls, config: SimConfig) -> PhysicsBackend:
        """The body `config` describes: its scene (slope, ball), seed and clock."""
        ball = Ball(position=config.ball) if config.ball is not None else None
        scene = Scene(slope_deg=config.slope_deg, ball=ball)
        return cls(PhysicsBody(scene, seed=config.seed),
                   wall_clock=config.physics_clock == "wall")

    def advance(self, t: float, servos: Sequence[ServoRegisters]) -> None:
        """Step the physics to bus time `t` (whole steps) with the commands in the registers of
        `servos` (IDs 1..20, in order)."""
        if self._t0 is None:
            self._t0 = t
        body = self.body
        step = body.model.opt.timestep
        n = math.floor((t - self._t0 - body.time) / step + 1e-6)
        if n < 1:
            return
        torque = [s.torque_active(t) for s in servos]
        self._held = self._held and not any(torque)
        if self._held:
            body.hold(n * step)
            return
        body.step(n * step, [s.get("goal_position") for s in servos],
                  [s.get("p_gain") for s in servos], torque,
                  [s.get("torque_limit") for s in servos])
        self._publish()

    def _publish(self) -> None:
        body = self.body
        self._state = {i: ServoState(p, v, f) for i, p, v, f in
                       zip(SERVO_IDS, body.present_position(), body.present_speed(),
                           body.present_load())}

    def servo_state(self, servo_id: int) -> ServoState:
        """Servo `servo_id`'s joint after the last step."""
        return self._state[servo_id]

    def fsr(self, side: str) -> FSRReading:
        """The FSR board under the foot on `side`, read now (with its noise)."""
        return self.body.fsr(side)

    def imu_counts(self) -> ImuCounts:
        """The CM-730's IMU words, read now (with bias and noise)."""
        return self.body.imu_counts()
