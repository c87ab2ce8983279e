"""The simulated DARwIn-OP: its devices on a simulated Dynamixel bus, with fault injection.

One core, `SimulatedRobot.handle(bytes, now) -> [Reply]`, reached two ways:

- in process as a pyserial URL, ``dxlsim://[NAME][?options]``: importing this package registers
  the URL handler with pyserial (darwind/sim/urlhandler/protocol_dxlsim.py documents the URL);
  the hardware layer (darwind.bus) knows nothing of it;
- as a real serial device: ``darwind sim-bus`` serves it on a pseudo-terminal (darwind/sim/cli.py).

What the devices do is in darwind/sim/devices/, the bus timing and BULK_READ chaining in
darwind/sim/robot.py, building a robot from its options (the physics body, the head camera) in
darwind/sim/build.py, the interface a body implements in darwind/sim/body.py, the foot-load
model in darwind/sim/feet.py, the options and faults in darwind/sim/config.py.
"""

from __future__ import annotations

import serial

from darwind.sim.build import build_robot
from darwind.sim.config import ALL, OPTIONS, Faults, Rate, SimConfig, Window, config_from_options
from darwind.sim.robot import ManualClock, Reply, SimulatedRobot
from darwind.sim.urlhandler.protocol_dxlsim import robot_for_url, serve, served

URL_HANDLER_PACKAGE = "darwind.sim.urlhandler"

__all__ = ["ALL", "OPTIONS", "Faults", "ManualClock", "Rate", "Reply", "SimConfig",
           "SimulatedRobot", "Window", "build_robot", "config_from_options",
           "register_url_handler", "robot_for_url", "serve", "served"]


def register_url_handler() -> None:
    """Make ``serial.serial_for_url("dxlsim://...")`` open a simulated robot (idempotent; done
    when this package is imported)."""
    if URL_HANDLER_PACKAGE not in serial.protocol_handler_packages:
        serial.protocol_handler_packages.append(URL_HANDLER_PACKAGE)


register_url_handler()
