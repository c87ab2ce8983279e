"""A physics-backed DARwIn-OP in MuJoCo (the optional ``darwind[sim]`` extra).

- darwind.robot.facts (outside the simulator: the daemon's kinematics use it too): the cited facts
  table (kinematics, masses, sensor placement), which the model is built from;
- darwind.sim.physics.model: MJCF generated from it and the joint table (``build_mjcf``), the
  MX-28 servo model, the scene options (slope, ball);
- darwind.sim.physics.body: ``PhysicsBody``, the robot to step, command in servo units and read
  in the devices' units (present position/speed/load, FSR cells, CM-730 IMU counts), with an
  offscreen head camera and ground-truth oracles for tests.

Importing this package imports no MuJoCo. It picks the offscreen OpenGL backend, which MuJoCo
reads once when it is first imported: MUJOCO_GL as set by the caller, else ``egl`` when libEGL is
installed (Mesa's llvmpipe renders without a GPU or display), else ``osmesa`` (Debian's
libosmesa6). Import this package before anything imports ``mujoco``.
"""

from __future__ import annotations

import ctypes.util
import importlib.util
import os

INSTALL_HINT = "pip install -e '.[sim]'"


def available() -> bool:
    """Whether MuJoCo can be imported (the [sim] extra is installed), without importing it."""
    return importlib.util.find_spec("mujoco") is not None


def _choose_gl_backend() -> None:
    """Set MUJOCO_GL for headless rendering unless the caller already chose one."""
    if "MUJOCO_GL" in os.environ:
        return
    for backend, library in (("egl", "EGL"), ("osmesa", "OSMesa")):
        if ctypes.util.find_library(library):
            os.environ["MUJOCO_GL"] = backend
            return


_choose_gl_backend()
