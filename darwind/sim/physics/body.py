"""PhysicsBody: the DARwIn-OP in MuJoCo, commanded and read in the units of its bus devices.

What the simulated bus's devices will serve from it (darwind/sim/devices/ holds the register
semantics; this is the body behind them):

- servos, by ID 1..20 (darwind.robot.joints): ``step(dt, goals, p_gains, torque_enable,
  torque_limits)`` takes goal counts, P gains, Torque Enable and Torque Limit as the control table
  holds them; ``present_position()``, ``present_speed()``, ``present_load()`` answer as the MX-28
  registers do. A goal count c puts joint n's target at direction_n * (c - 2048) * 360/4096 deg of
  joint space, the relation the daemon's darwind.robot.convert inverts: no calibration offset,
  the simulated horns sit exactly at the servos' zero. Speed and load: magnitude 0..1023 with bit
  10 set for the clockwise (count-decreasing) sense; speed 0.114 rpm per unit, load per mille of
  the stall torque (the P term's share of full output in darwind.sim.physics.model's motor model).
- FSR boards: ``fsr(side)`` -> darwind.sim.feet.FSRReading, four cells in mN (noise added, below
  the 0.493 N a cell can measure reads 0) and the board's centre-of-pressure bytes, computed from
  the cells as the board would (127 + 127 * (F_plus - F_minus) / F, 0..254, 255 when no cell
  reads): darwind.sim.feet.board_reading, the one simulated board (cell order, X/Y sense
  calibration/default.yaml's) shared with the kinematic robot.
- CM-730 IMU: ``imu_counts()`` -> darwind.robot.sensors.ImuCounts, 10-bit words centred at 512:
  accelerometer 128 counts per g (+/-4 g), gyro 1/SensorModel.gyro_dps_per_count counts per deg/s
  (calibration/default.yaml's 0.9765625 deg/s per count, +/-500 deg/s), each axis with a fixed
  bias drawn once from its seed and fresh Gaussian noise per read. Axes are facts.ACCEL_AXES and
  facts.GYRO_AXES (Webots'): upright and still, accel Z reads 512 + 128, and accel Y falls below
  512 when the trunk pitches forward, as darwind.behaviour.fall expects; gyro Y is the pitch rate
  and gyro X the roll rate (the framework's FB_GYRO and RL_GYRO), right-handed about the gyro's
  axes (Y to the robot's right, X backward).
- the head camera: ``render_head()``, BGR 240 x 320, rotated 180 deg as the DARwIn-OP's camera
  delivers it (mounted upside down): darwind.vision.sources.CameraSource's flip (both axes, as the
  ROBOTIS framework does) turns it upright.

Ground truth (``truth_*``) is for tests only; nothing that plays the robot may read it.
Everything is deterministic for a given seed: MuJoCo is, and the noise comes from one seeded
numpy Generator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping, Sequence

import mujoco
import numpy as np

from darwind.cpg import Cpg
from darwind.robot.joints import CPG_TARGET_JOINTS, JOINTS, LEFT, RIGHT
from darwind.robot.postures import POSTURES
from darwind.robot.sensors import ImuCounts
from darwind.sim.feet import FSRReading, board_reading
from darwind.robot import facts as F
from darwind.sim.physics.model import (CAMERA_FOLLOW, CAMERA_HEAD, P_GAIN_DEFAULT, ROBOT,
                                       Contact, Scene, ServoModel, build_mjcf, fsr_site)
from darwind.sim.physics.ranges import Variant
from protocol.tables import fsr as fsr_table
from protocol.tables.cm730 import ACCEL_G_PER_COUNT
from protocol.tables.mx28 import CENTRE, MX28, RESOLUTION

STANDARD_GRAVITY = 9.80665                    # m/s^2 per g, what an accelerometer's g means
WORD_MAX = 0x3FF                              # present speed/load magnitude
CW_BIT = 0x400                                # present speed/load: bit 10 = clockwise
TORQUE_LIMIT_MAX = MX28["torque_limit"].limit  # 1023
RPM_PER_SPEED_UNIT = MX28["present_speed"].scale   # 0.114
IMU_MAX = 1023
IMU_CENTRE = 512
FSR_CELL_LIMIT = fsr_table.FSR["fsr1"].limit  # 65535 mN
SETTLE_CLEARANCE_M = 0.0005                   # the lowest sole corner starts this high
LOWER_S = 0.4                                 # reset(): the weight comes onto the feet this long
SETTLE_S = 0.5                                # then the robot comes to rest this long
LOWER_STEP_S = 0.008                          # gravity grows in steps this long while lowering

_Settings = tuple[tuple[int, ...], tuple[bool, ...], tuple[int, ...] | None]  # P, torque, limit


@dataclass(frozen=True, slots=True)
class SensorModel:
    """IMU and FSR imperfections: scale, bias, noise (counts, mN); all but the scale are choices."""

    gyro_dps_per_count: float = 500.0 / 512.0  # calibration/default.yaml (ROBOTIS e-Manual)
    gyro_bias_sigma: float = 2.0    # counts: each axis's fixed bias ~ N(0, this), drawn once
    gyro_noise: float = 1.0         # counts rms per read (the framework's gyro calibration
    #                                 accepts a standard deviation below 2.0)
    accel_bias_sigma: float = 1.5   # counts (about 0.012 g)
    accel_noise: float = 1.0        # counts rms per read
    fsr_noise_mn: float = 20.0      # mN rms per cell per read
    fsr_min_cell_mn: int = 493      # a cell's smallest measurable load (EM-OP: 0.493 N)


def standing_pose(cpg: Cpg | None = None) -> dict[str, float]:
    """Joint-space degrees of the CPG's offset posture (legs) with the walking arms, head level."""
    legs = (cpg if cpg is not None else Cpg()).offset_posture()
    pose = dict(POSTURES["crouch"])
    pose.update({joint.name: angle for joint, angle in zip(CPG_TARGET_JOINTS, legs)})
    return pose


def quat_from_to(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The shortest rotation (w, x, y, z) taking unit vector a onto unit vector b."""
    axis = np.cross(a, b)
    s, c = float(np.linalg.norm(axis)), float(np.dot(a, b))
    if s < 1e-12:
        return np.array([1.0, 0.0, 0.0, 0.0])
    half = 0.5 * math.atan2(s, c)
    return np.concatenate(([math.cos(half)], axis / s * math.sin(half)))


class PhysicsBody:
    """The simulated robot: step it with servo commands, read it as its devices would."""

    def __init__(self, scene: Scene = Scene(), servo: ServoModel = ServoModel(),
                 sensors: SensorModel = SensorModel(), *, seed: int = 0,
                 timestep: float = 0.001, pose: Mapping[str, float] | None = None,
                 contact: Contact = Contact()) -> None:
        """Build the model and stand the robot in `pose` (default: standing_pose())."""
        self.scene, self.servo, self.sensors = scene, servo, sensors
        self.model = mujoco.MjModel.from_xml_string(build_mjcf(scene, servo, timestep, contact))
        self.data = mujoco.MjData(self.model)
        m = self.model
        names = [j.name for j in JOINTS]
        self._qadr = np.array([m.joint(n).qposadr[0] for n in names])
        self._dadr = np.array([m.joint(n).dofadr[0] for n in names])
        self._direction = np.array([float(j.direction) for j in JOINTS])
        self._rad_per_count = 2.0 * math.pi / RESOLUTION
        self._fsr_adr = {side: np.array([m.sensor(fsr_site(side, k)).adr[0] for k in range(1, 5)])
                         for side in (RIGHT, LEFT)}
        self._accel_adr = int(m.sensor("accel").adr[0])
        self._gyro_adr = int(m.sensor("gyro").adr[0])
        self._torso = m.body("torso").id
        self._feet = [m.geom(f"{p}foot_0").id for p in ("r_", "l_")]
        self._floor = m.geom("floor").id
        self._rng = np.random.default_rng(seed)
        self._gyro_bias = self._rng.normal(0.0, sensors.gyro_bias_sigma, 3)
        self._accel_bias = self._rng.normal(0.0, sensors.accel_bias_sigma, 3)
        self._mech_damping = servo.damping
        self._settings: _Settings | None = None
        self._push: tuple[np.ndarray, float] | None = None   # force (N, world), until (s)
        self._renderers: dict[tuple[int, int], mujoco.Renderer] = {}
        self.reset(pose)

    def vary(self, variant: Variant) -> None:
        """Give the built body another set of its uncertain parameters (darwind.sim.physics.
        ranges), in place: servos, sole contact, floor friction, torso CoM, sole length. Takes
        effect from the next step; reset() to start over standing in them."""
        m, servo = self.model, variant.servo
        self.servo = servo
        self._mech_damping = servo.damping
        m.dof_armature[self._dadr] = servo.armature
        m.dof_frictionloss[self._dadr] = servo.frictionloss
        self._settings = None                      # kp, damping, force range: at the next step
        touching = (m.geom_contype == ROBOT) | (np.arange(m.ngeom) == self._floor)
        m.geom_solref[touching] = (variant.contact.timeconst, variant.contact.dampratio)
        m.geom_friction[self._floor, 0] = variant.floor_friction
        m.body_ipos[self._torso] = variant.torso_com
        for geom in self._feet:
            m.geom_size[geom, 0] = variant.sole_length_m / 2.0
        mujoco.mj_setConst(m, self.data)

    # --- state ---------------------------------------------------------------------------------

    @property
    def time(self) -> float:
        """Simulated seconds since the last reset."""
        return float(self.data.time)

    def counts_for(self, pose: Mapping[str, float]) -> list[int]:
        """Goal counts by servo ID order that put each joint at `pose` (deg; missing joints 0)."""
        deg = np.array([pose.get(j.name, 0.0) for j in JOINTS])
        counts = np.rint(CENTRE + self._direction * deg * RESOLUTION / 360.0)
        return [int(c) for c in np.clip(counts, 0, RESOLUTION - 1)]

    def reset(self, pose: Mapping[str, float] | None = None) -> None:
        """Stand the robot still in `pose` (joint-space deg; default standing_pose()), torque on.

        The trunk is tilted so that the mean sole normal is the floor's (the CPG's offsets lean it
        forward; on a slope the robot stands square to the floor, not to gravity) and lowered
        until the lowest sole corner is just above the floor. It is then lowered onto its feet as
        a hand lets go of it: with its servos holding `pose` (P = 32, torque on), gravity grows
        from 0 to full over LOWER_S, so the joints take their load and sag as slowly as a robot
        set down by hand, instead of dropping onto unloaded joints at full weight (which rocks it
        back on its heels; on a slope that alone tips a robot statics says would stand). It then
        settles for SETTLE_S and the clock is set back to 0, so the first readings are of a robot
        at rest on its feet.
        """
        pose = pose if pose is not None else standing_pose()
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        d.qpos[self._qadr] = [math.radians(pose.get(j.name, 0.0)) for j in JOINTS]
        d.qpos[0:3] = (0.0, 0.0, 0.0)
        d.qpos[3:7] = (1.0, 0.0, 0.0, 0.0)
        mujoco.mj_kinematics(m, d)
        slope = math.radians(self.scene.slope_deg)
        floor_normal = np.array([-math.sin(slope), 0.0, math.cos(slope)])
        normal = sum(d.geom_xmat[g].reshape(3, 3)[:, 2] for g in self._feet)
        d.qpos[3:7] = quat_from_to(normal / np.linalg.norm(normal), floor_normal)
        mujoco.mj_kinematics(m, d)
        lowest = min(float(np.dot(c, floor_normal)) for g in self._feet
                     for c in self._box_corners(g))
        d.qpos[2] = (SETTLE_CLEARANCE_M - lowest) / floor_normal[2]
        self._settings = None
        self._push = None
        d.xfrc_applied[:] = 0.0
        goals = self.counts_for(pose)
        gains, torque = [P_GAIN_DEFAULT] * len(JOINTS), [True] * len(JOINTS)
        weight = m.opt.gravity.copy()
        steps = round(LOWER_S / LOWER_STEP_S)
        try:
            for k in range(1, steps + 1):
                m.opt.gravity[:] = weight * (k / steps)
                self.step(LOWER_STEP_S, goals, gains, torque)
        finally:
            m.opt.gravity[:] = weight
        self.step(SETTLE_S, goals, gains, torque)
        d.time = 0.0

    def _box_corners(self, geom: int) -> list[np.ndarray]:
        d = self.data
        centre, rot = d.geom_xpos[geom], d.geom_xmat[geom].reshape(3, 3)
        half = self.model.geom_size[geom]
        return [centre + rot @ (half * np.array([sx, sy, sz]))
                for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]

    # --- servos --------------------------------------------------------------------------------

    def step(self, dt: float, goals: Sequence[int], p_gains: Sequence[int],
             torque_enable: Sequence[bool], torque_limits: Sequence[int] | None = None) -> None:
        """Advance dt seconds (a whole number of timesteps) holding these servo commands.

        Each sequence is by servo ID order (SERVO_IDS): goal position counts, P gain, Torque
        Enable, Torque Limit (0..1023; None = 1023 everywhere).
        """
        n = round(dt / self.model.opt.timestep)
        if n < 1 or abs(n * self.model.opt.timestep - dt) > 1e-9:
            raise ValueError(f"dt {dt!r} s is not a whole number of {self.model.opt.timestep} s "
                             f"timesteps")
        self._command(goals, p_gains, torque_enable, torque_limits)
        if self._push is not None:
            force, until = self._push
            pushed = min(n, math.ceil((until - self.time) / self.model.opt.timestep - 1e-9))
            if pushed > 0:
                self.data.xfrc_applied[self._torso, 0:3] = force
                mujoco.mj_step(self.model, self.data, nstep=pushed)
                n -= pushed
            if self.time >= until - 1e-12:
                self.data.xfrc_applied[self._torso, 0:3] = 0.0
                self._push = None
        if n:
            mujoco.mj_step(self.model, self.data, nstep=n)

    def hold(self, dt: float) -> None:
        """Let dt seconds pass with the robot held still where it stands, as a person holds a
        robot whose servos are still limp: the clock (and so the camera) runs, nothing moves."""
        n = round(dt / self.model.opt.timestep)
        if n < 1 or abs(n * self.model.opt.timestep - dt) > 1e-9:
            raise ValueError(f"dt {dt!r} s is not a whole number of {self.model.opt.timestep} s "
                             f"timesteps")
        self.data.qvel[:] = 0.0
        self.data.time += n * self.model.opt.timestep
        mujoco.mj_forward(self.model, self.data)

    def push(self, force_n: Sequence[float], duration_s: float) -> None:
        """A scene disturbance: a hand pushes the trunk's centre of mass with `force_n` (world
        frame x, y, z in N) for `duration_s` from now, an impulse of force x duration (N s)."""
        if duration_s <= 0:
            raise ValueError(f"push duration must be positive, got {duration_s} s")
        self._push = (np.asarray(force_n, dtype=float), self.time + duration_s)

    def _command(self, goals: Sequence[int], p_gains: Sequence[int],
                 torque_enable: Sequence[bool], torque_limits: Sequence[int] | None) -> None:
        """Set the actuators' targets; touch gains, damping and force ranges only on a change."""
        goal = np.asarray(goals, dtype=float)
        self.data.ctrl[:] = self._direction * (goal - CENTRE) * self._rad_per_count
        limits = tuple(torque_limits) if torque_limits is not None else None
        settings = (tuple(p_gains), tuple(bool(t) for t in torque_enable), limits)
        if settings == self._settings:
            return
        self._settings = settings
        m, servo = self.model, self.servo
        on = np.array(settings[1])
        kp = np.where(on, servo.stiffness_at_p32 * np.asarray(p_gains, float) / P_GAIN_DEFAULT, 0.0)
        m.actuator_gainprm[:, 0] = kp
        m.actuator_biasprm[:, 1] = -kp
        m.dof_damping[self._dadr] = self._mech_damping + np.where(on, servo.back_emf_damping, 0.0)
        share = (np.asarray(limits, float) / TORQUE_LIMIT_MAX if limits is not None
                 else np.ones(len(JOINTS)))
        m.actuator_forcerange[:, 0] = -servo.stall_torque * share
        m.actuator_forcerange[:, 1] = servo.stall_torque * share

    def present_position(self) -> list[int]:
        """Present Position of servos 1..20, counts 0..4095."""
        q = self.data.qpos[self._qadr] * self._direction / self._rad_per_count + CENTRE
        return [int(c) for c in np.clip(np.rint(q), 0, RESOLUTION - 1)]

    def present_speed(self) -> list[int]:
        """Present Speed of servos 1..20: 0.114 rpm per unit, bit 10 = counts falling."""
        v = self.data.qvel[self._dadr] * self._direction
        units = np.minimum(np.rint(np.abs(v) * 60.0 / (2.0 * math.pi) / RPM_PER_SPEED_UNIT),
                           WORD_MAX)
        return [int(u) | (CW_BIT if s < 0 and u else 0) for u, s in zip(units, v)]

    def present_load(self) -> list[int]:
        """Present Load of servos 1..20: per mille of stall torque, bit 10 = toward lower counts."""
        torque = self.data.actuator_force * self._direction
        units = np.minimum(np.rint(np.abs(torque) / self.servo.stall_torque * WORD_MAX), WORD_MAX)
        return [int(u) | (CW_BIT if s < 0 and u else 0) for u, s in zip(units, torque)]

    # --- sensors -------------------------------------------------------------------------------

    def fsr(self, side: str) -> FSRReading:
        """What the FSR board under the foot on `side` (RIGHT or LEFT) reads now."""
        force_mn = self.data.sensordata[self._fsr_adr[side]] * 1000.0
        noisy = force_mn + self._rng.normal(0.0, self.sensors.fsr_noise_mn, 4)
        cells = [0 if c < self.sensors.fsr_min_cell_mn else min(int(round(c)), FSR_CELL_LIMIT)
                 for c in noisy]
        return board_reading(side, (cells[0], cells[1], cells[2], cells[3]))

    def imu_counts(self) -> ImuCounts:
        """The CM-730's gyro and accelerometer words now (10-bit, 512 = zero), bias and noise in."""
        s, sd = self.sensors, self.data.sensordata
        accel = (sd[self._accel_adr:self._accel_adr + 3] / STANDARD_GRAVITY / ACCEL_G_PER_COUNT
                 + IMU_CENTRE + self._accel_bias + self._rng.normal(0.0, s.accel_noise, 3))
        gyro = (np.degrees(sd[self._gyro_adr:self._gyro_adr + 3]) / s.gyro_dps_per_count
                + IMU_CENTRE + self._gyro_bias + self._rng.normal(0.0, s.gyro_noise, 3))
        a = np.clip(np.rint(accel), 0, IMU_MAX).astype(int)
        g = np.clip(np.rint(gyro), 0, IMU_MAX).astype(int)
        return ImuCounts(int(g[0]), int(g[1]), int(g[2]), int(a[0]), int(a[1]), int(a[2]))

    # --- cameras -------------------------------------------------------------------------------

    def _renderer(self, width: int, height: int) -> mujoco.Renderer:
        renderer = self._renderers.get((width, height))
        if renderer is None:
            renderer = mujoco.Renderer(self.model, height, width)
            for flag in (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION,
                         mujoco.mjtRndFlag.mjRND_SKYBOX):
                renderer.scene.flags[flag] = 0
            self._renderers[(width, height)] = renderer
        return renderer

    def render_head(self) -> np.ndarray:
        """The head camera's frame as the real camera delivers it: BGR, 240 x 320, upside down."""
        width, height = F.CAMERA_SIZE
        renderer = self._renderer(width, height)
        renderer.update_scene(self.data, camera=CAMERA_HEAD)
        return np.ascontiguousarray(renderer.render()[::-1, ::-1, ::-1])

    def render_view(self, width: int = 640, height: int = 480) -> np.ndarray:
        """An upright BGR frame from the external camera that follows the robot (for people)."""
        renderer = self._renderer(width, height)
        renderer.update_scene(self.data, camera=CAMERA_FOLLOW)
        return np.ascontiguousarray(renderer.render()[:, :, ::-1])

    def close(self) -> None:
        """Release the renderers' GL contexts (do it explicitly: OSMesa complains at exit)."""
        for renderer in self._renderers.values():
            renderer.close()
        self._renderers.clear()

    # --- ground truth: test oracles only ---------------------------------------------------------

    def truth_torso_position(self) -> tuple[float, float, float]:
        """TEST ORACLE: the torso frame's origin in the world, m."""
        x, y, z = self.data.xpos[self._torso]
        return float(x), float(y), float(z)

    def truth_yaw(self) -> float:
        """TEST ORACLE: heading of the torso's forward axis, rad, counter-clockwise from +x."""
        rot = self.data.xmat[self._torso].reshape(3, 3)
        return math.atan2(rot[1, 0], rot[0, 0])

    def truth_roll_pitch(self) -> tuple[float, float]:
        """TEST ORACLE: torso roll (+ = left side up) and pitch (+ = nose down), rad."""
        rot = self.data.xmat[self._torso].reshape(3, 3)
        return math.atan2(rot[2, 1], rot[2, 2]), math.asin(max(-1.0, min(1.0, -rot[2, 0])))

    def truth_upright(self) -> float:
        """TEST ORACLE: cosine of the torso's tilt from vertical (1 upright, 0 lying)."""
        return float(self.data.xmat[self._torso][8])

    def truth_sole_height(self, side: str) -> float:
        """TEST ORACLE: how far the lowest corner of the sole on `side` is above the floor, m."""
        geom = self._feet[0 if side == RIGHT else 1]
        slope = math.radians(self.scene.slope_deg)
        normal = np.array([-math.sin(slope), 0.0, math.cos(slope)])
        return min(float(np.dot(c, normal)) for c in self._box_corners(geom))

    def truth_foot_force(self, side: str) -> float:
        """TEST ORACLE: the noiseless total normal force on the sole on `side`, N."""
        return float(self.data.sensordata[self._fsr_adr[side]].sum())

    def truth_sole_ends_clearance(self) -> tuple[float, float]:
        """TEST ORACLE: how high (m) the toe corners and the heel corners of the soles are above
        the floor, the lower of the four of each (negative: pressed into the soft floor)."""
        slope = math.radians(self.scene.slope_deg)
        normal = np.array([-math.sin(slope), 0.0, math.cos(slope)])
        toes: list[float] = []
        heels: list[float] = []
        for geom in self._feet:
            rot, centre = self.data.geom_xmat[geom].reshape(3, 3), self.data.geom_xpos[geom]
            for corner in self._box_corners(geom):
                local = rot.T @ (corner - centre)
                if local[2] < 0.0:
                    (toes if local[0] > 0.0 else heels).append(float(np.dot(corner, normal)))
        return min(toes), min(heels)
