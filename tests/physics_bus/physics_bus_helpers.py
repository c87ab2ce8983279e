"""The daemon's loop on the physics robot, in process and in lockstep: one `Loop.cycle()` per
8 ms of a simulated clock, over ``dxlsim://`` (instant timing), so a simulated second costs what
the CPU needs, not a wall second, and every run is the same run.

The loop, bus and BodyIO are the daemon's own (built as darwind.daemon.Daemon.start_robot
builds them); only the ticker is replaced by the simulated clock. The test keeps the
SimulatedRobot, whose physics body is the truth oracle; the loop talks to it only through bytes.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Callable

import serial

from darwind.bus import Bus
from darwind.config import load_config
from darwind.cpg import load_preset
from darwind.loop import Loop
from darwind.robot.body import BodyIO
from darwind.robot.bringup import bring_up
from darwind.robot.calibration import load_calibration
from darwind.robot.joints import JOINTS
from darwind.sim import ManualClock, SimulatedRobot, config_from_options, register_url_handler
from darwind.sim.physics.body import PhysicsBody

FALLEN_UPRIGHT = 0.5   # torso tilted past 60 deg: fallen (truth)


@dataclass
class Run:
    """A standing robot under the daemon's loop, and the clock that drives both."""

    loop: Loop
    robot: SimulatedRobot
    clock: ManualClock
    port: Any

    @property
    def truth(self) -> PhysicsBody:
        """The physics body: ground truth and scene disturbances, for the test only."""
        return self.robot.body.body

    def run(self, seconds: float, each: Callable[[Run], None] | None = None) -> None:
        """Run the loop for `seconds` of simulated time, calling `each` after every cycle."""
        for _ in range(round(seconds / self.loop.dt)):
            self.clock.advance(self.loop.dt)
            self.loop.cycle()
            if each is not None:
                each(self)

    def close(self) -> None:
        self.port.close()


def standing(options: str = "") -> Run:
    """The daemon's stack on `dxlsim://?physics=on&power=on&OPTIONS`, brought up and standing."""
    register_url_handler()
    clock = ManualClock(0.0)
    query = "physics=on&power=on" + (f"&{options}" if options else "")
    import urllib.parse
    robot = SimulatedRobot(config_from_options(urllib.parse.parse_qs(query)), start=0.0)
    port = serial.serial_for_url("dxlsim://", baudrate=1_000_000, timeout=0.05, clock=clock,
                                 robot=robot)
    config = load_config(None)
    bus = Bus(port, latency=config.bus_latency_s)
    body = BodyIO(load_calibration(), JOINTS, feet=True)
    devices, measured = bring_up(bus, body, boot_wait_s=config.boot_wait_s, p_gain=config.p_gain)
    loop = Loop(bus, body, dataclasses.replace(config.loop_config, startup_move_s=2.0))
    loop.devices = devices
    loop.begin(measured)
    goals, _ = body.encode(loop.targets)
    bus.send(goals)
    loop._torque(True)
    run = Run(loop, robot, clock, port)
    for _ in range(500):
        run.run(loop.dt)
        if loop.ready:
            break
    assert loop.ready and loop.mode == "idle", (loop.mode, loop.fault_text)
    return run


def walk(run: Run, preset: str, seconds: float, **values: Any) -> dict[str, float]:
    """Walk with `preset` and `values` for `seconds`; the torso's truth displacement and more."""
    loop = run.loop
    loop.gait_preset(preset, load_preset(preset))
    loop.walk_set(values)
    body = run.truth
    x0, y0, _ = body.truth_torso_position()
    yaw0 = body.truth_yaw()
    yaws = [yaw0]
    low = [1.0]

    def watch(r: Run) -> None:
        yaws.append(r.truth.truth_yaw())
        low[0] = min(low[0], r.truth.truth_upright())

    loop.walk_start()
    run.run(seconds, watch)
    x, y, _ = body.truth_torso_position()
    unwrapped = sum(math.remainder(b - a, 2 * math.pi) for a, b in zip(yaws, yaws[1:]))
    return {"forward_m": (x - x0) * math.cos(yaw0) + (y - y0) * math.sin(yaw0),
            "sideways_m": -(x - x0) * math.sin(yaw0) + (y - y0) * math.cos(yaw0),
            "yaw_deg": math.degrees(unwrapped), "min_upright": low[0],
            "mode": loop.mode}
