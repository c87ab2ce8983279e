"""The DARwIn-OP as MJCF, generated from darwind.robot.facts and the project's joint table.

``build_mjcf(scene, servo)`` returns the model as an XML string (pure Python: no MuJoCo needed
to build it, only to compile it). What is in it:

- a free-floating torso and 20 hinge joints named and ranged as darwind.robot.joints says (the
  joint table's safe limits, in joint space); each joint's axis makes a positive joint-space angle
  mean what darwind.cpg.conventions says (facts.JOINT_AXES), so servo ID n is joint n with the
  real robot's sign and zero once darwind.sim.physics.body maps counts through the same table;
- primitive collision shapes only (boxes, one sphere), each foot one 105 x 66 x 13 mm box;
  self-collision off: robot geoms carry contype ROBOT and collide only with WORLD geoms (floor,
  ball), as Webots' ``selfCollision FALSE``;
- four touch sites per foot, one under each quadrant of the sole (the FSR cells), a gyro site and
  an accelerometer site on the torso with the CM-730's axes (facts.GYRO_AXES, facts.ACCEL_AXES);
- a head camera (320 x 240, 46 deg vertical field of view, looking 40 deg down at tilt 0) and an
  external camera that follows the robot for renders;
- one ``<position>`` actuator per joint, in servo-ID order, modelled on the MX-28 (ServoModel);
- a floor, tilted by ``Scene.slope_deg`` (uphill towards +x), and optionally a ball.

The MX-28 as a DC motor behind a P controller (ServoModel). Its output torque is
tau = T_stall * (clip(Kp * e / T_stall, -1, 1) - omega / omega_0), e the position error: the
P term saturates at the stall torque, and the back-EMF takes the available torque linearly to zero
at the no-load speed. In MuJoCo that is exactly a position actuator (kp = Kp, forcerange
+/-T_stall) plus joint damping T_stall / omega_0 (0.43 N m s/rad) on top of the gear's own
damping while the motor is driven, so the speed limit comes out of the physics rather than a
clamp. Kp scales with the control table's P gain (Kp = STIFFNESS_AT_P32 * P / 32); torque off
sets Kp to 0 and drops the back-EMF damping (the H-bridge no longer drives the motor), leaving the
joint back-drivable against the gear's damping, armature and friction. Torque Limit scales the
force range. darwind.sim.physics.body applies these at run time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from darwind.robot.joints import BY_NAME, JOINTS, Joint
from darwind.sim.feet import CELL_CORNERS
from darwind.robot import facts as F
from darwind.robot.facts import Box, Link, Sphere, Vec3

# --- the MX-28: each number's source and the range its sources allow (docs/physics-model.md) ---
# BAM (Rhoban/bam@1b5a1ce5: bam/dynamixel/actuator.py, bam/params/{mx64,mx106}/m1..m6.json)
# identified the MX-64 and MX-106 on pendulum benches. The MX-28 shares their firmware (the
# e-Manuals give all three the same P gain scaling), their kind of motor (coreless Maxon) and of
# gearbox (metal spur gears); BAM's dimensionless findings carry over, its torques are scaled by
# the stall torques (MX-28 2.5 N m, MX-64 6.0, MX-106 8.4 at 12 V).
MX_DUTY_PER_P_RAD = 0.158    # BAM, oscilloscope: PWM duty = 0.158 * P gain * error (rad)
MX_MAX_DUTY = 0.9625         # BAM, oscilloscope: the firmware's largest duty
P_GAIN_DEFAULT = 32          # MX-28 control table default and the ROBOTIS framework's
# The P term's stiffness at P = 32: full duty gives the stall torque (e-Manual: 2.5 N m at 12 V),
# so Kp = 2.5 / 0.9625 * 0.158 * 32 = 13.1 N m/rad; the torque saturates at 10.9 deg of error.
# Range: the supply, 11.1 V (3-cell LiPo, 2.3 N m) to 12.6 V (charged, 2.63 N m): 12.1-13.8.
STIFFNESS_AT_P32_NM_PER_RAD = (F.MX28_STALL_TORQUE_NM / MX_MAX_DUTY * MX_DUTY_PER_P_RAD
                               * P_GAIN_DEFAULT)
# Rotor inertia: not published. BAM's reflected armature is 0.011-0.012 kg m^2 on the MX-64
# (200:1, rotor 2.9e-7) and 0.025-0.027 on the MX-106 (225:1, 5.1e-7); scaling the MX-64's rotor
# by the motors' torque ratio (0.42: linear) to its square (0.18: inertia grows faster than
# torque with motor size) gives 0.5-1.2e-7 kg m^2 for the MX-28's, 0.0019-0.0045 kg m^2 reflected
# through 193:1. 8e-8 is that range's middle.
ROTOR_INERTIA_KG_M2 = 8e-8

WORLD, ROBOT = 1, 2             # contype/conaffinity bits: robot geoms meet world geoms only
GRAVITY = 9.81                  # m/s^2, MuJoCo's default
CAMERA_HEAD, CAMERA_FOLLOW = "head", "follow"
STAND_HEIGHT_M = F.LEG_LENGTH_M - F.HIP_POINT[2]   # torso origin above the soles, straight legs
COM_BELOW_TORSO_M = 0.12        # roughly, at the zero pose: where the follow camera aims


@dataclass(frozen=True, slots=True)
class ServoModel:
    """The MX-28 servo model: the P term, the motor's back-EMF, the gearbox's losses, the rotor.

    Each value's source and range: the constants above, the comments below and
    docs/physics-model.md, whose sensitivity table shows what each does at the ends of its range.
    Not modelled, with the reason: backlash (e-Manual: 20 arcmin, 0.33 deg; the encoder reads the
    output shaft, so the P term acts on the output's error and the play costs no static sag, only
    a torque reversal's crossing of the gap, 0.0058 rad at up to 5.76 rad/s: about 1 ms) and the
    gearbox's load-dependent static friction (BAM: 0.2-0.4 of the carried torque on the MX-64
    and MX-106 at rest; MuJoCo's dry friction creeps under a steady load, so it would not hold a
    posture in this engine; statics shows its bound).
    """

    stiffness_at_p32: float = STIFFNESS_AT_P32_NM_PER_RAD  # N m/rad at P = 32, above
    stall_torque: float = F.MX28_STALL_TORQUE_NM           # N m, e-Manual at 12 V
    no_load_speed: float = F.MX28_NO_LOAD_RAD_S            # rad/s, e-Manual 55 rpm at 12 V
    # The driven motor's back-EMF damping kt^2/R, as a share of the e-Manual's stall torque over
    # no-load speed (0.434 N m s/rad). BAM's fits give 0.73-1.22 of that on the MX-64, 0.91-1.36
    # on the MX-106 (its six friction models).
    back_emf_share: float = 1.0
    # Gear viscous friction, N m s/rad, always present. BAM: MX-64 0.0006-0.025, MX-106
    # 0.012-0.060; scaled by stall torque, 0.0003-0.018 for the MX-28: 0.01.
    damping: float = 0.01
    armature: float = ROTOR_INERTIA_KG_M2 * F.MX28_GEAR_RATIO ** 2   # kg m^2, 0.0030 (above)
    # Dry gear friction, N m, at rest. BAM: MX-64 0.06-0.12 (constant plus Stribeck parts),
    # MX-106 0.10-0.12; scaled by stall torque, 0.025-0.05 for the MX-28.
    frictionloss: float = 0.03

    @property
    def back_emf_damping(self) -> float:
        """Damping the driven motor adds, N m s/rad: its share of stall torque over no-load
        speed."""
        return self.back_emf_share * self.stall_torque / self.no_load_speed

    def kp(self, p_gain: float) -> float:
        """Position stiffness (N m/rad) for a control-table P gain."""
        return self.stiffness_at_p32 * p_gain / P_GAIN_DEFAULT


@dataclass(frozen=True, slots=True)
class Contact:
    """How soft the soles meet the floor: MuJoCo's contact time constant and damping ratio, for
    every robot geom and the floor (so it is the pair's, unmixed).

    No source gives the DARwIn-OP's sole compliance. A rigid sole plate on four small FSR pads on
    a hard floor compresses by tens of micrometres under a foot's 14 N; MuJoCo's default, 0.02 s,
    lets the standing soles sink 0.35 mm (a soft rubber sole). 0.01 s sinks them 0.10 mm, 0.005 s
    0.026 mm (the stiff end; MuJoCo wants at least two 1 ms steps). Measure it on the robot: a
    dial gauge on the ankle as the weight comes onto the foot.
    """

    timeconst: float = 0.01     # s; range 0.005 (0.026 mm sink) - 0.02 (MuJoCo default, 0.35 mm)
    dampratio: float = 1.0      # critical damping, MuJoCo's default: a sole does not bounce


@dataclass(frozen=True, slots=True)
class Ball:
    """A ball on the floor: where (x, y in m, world frame), how big, what colour, how heavy."""

    position: tuple[float, float] = (0.6, 0.0)
    radius: float = 0.04
    # Red, hue 356 deg (the ROBOTIS ColorFinder default that calibration/default.yaml uses).
    rgb: tuple[float, float, float] = (0.9, 0.09, 0.14)
    mass: float = 0.05


@dataclass(frozen=True, slots=True)
class Scene:
    """What the world holds besides the robot: a floor (optionally a slope) and a ball."""

    slope_deg: float = 0.0      # the floor rises this much towards +x (the robot's forward)
    ball: Ball | None = None
    friction: float = 1.0       # sliding friction of the floor

    def floor_height(self, x: float) -> float:
        """Height of the floor at world x (m)."""
        return x * math.tan(math.radians(self.slope_deg))


# --- XML helpers ------------------------------------------------------------------------------

def _v(values: tuple[float, ...] | list[float]) -> str:
    """Numbers as an MJCF attribute value, to 9 significant digits."""
    return " ".join(f"{v:.9g}" for v in values)


def _shape(shape: Box | Sphere, mirror: bool, name: str) -> str:
    centre = F.mirrored(shape.centre) if mirror else shape.centre
    if isinstance(shape, Sphere):
        return f'<geom name="{name}" type="sphere" size="{shape.radius:.9g}" pos="{_v(centre)}"/>'
    half = tuple(s / 2.0 for s in shape.size)
    return f'<geom name="{name}" type="box" size="{_v(half)}" pos="{_v(centre)}"/>'


def _link_content(link: Link, mirror: bool, prefix: str) -> list[str]:
    com = F.mirrored(link.com) if mirror else link.com
    lines = [f'<inertial pos="{_v(com)}" mass="{link.mass:.7g}" '
             f'diaginertia="{_v(link.inertia())}"/>']
    for k, shape in enumerate(link.collision):
        lines.append(_shape(shape, mirror, f"{prefix}{link.name}_{k}"))
    return lines


def _joint(joint: Joint, axis: Vec3) -> str:
    lo, hi = math.radians(joint.min_deg), math.radians(joint.max_deg)
    return f'<joint name="{joint.name}" axis="{_v(axis)}" range="{lo:.9g} {hi:.9g}"/>'


def _axis(stem: str, mirror: bool) -> Vec3:
    axis = F.JOINT_AXES[stem]
    return F.mirrored_axis(axis) if mirror and stem not in F.UNMIRRORED_JOINTS else axis


def _xyaxes(right: Vec3, up: Vec3) -> str:
    return _v(right + up)


def _fsr_sites(side: str, mirror: bool) -> list[str]:
    """The four FSR touch sites of one foot: quadrants of the sole, reaching 3 mm past its rim."""
    sx, sy, sz = F.SOLE.size
    cx, cy, cz = F.mirrored(F.SOLE.centre) if mirror else F.SOLE.centre
    margin = 0.003
    hx, hy = sx / 4.0 + margin / 2.0, sy / 4.0 + margin / 2.0
    sites = []
    for k, (fwd, left) in enumerate(CELL_CORNERS, start=1):
        pos = (cx + fwd * hx, cy + left * hy, cz - sz / 2.0)
        sites.append(f'<site name="{fsr_site(side, k)}" type="box" size="{_v((hx, hy, 0.004))}" '
                     f'pos="{_v(pos)}" rgba="1 0.5 0 0.3"/>')
    return sites


def fsr_site(side: str, cell: int) -> str:
    """Name of the touch site (and sensor) of FSR cell 1..4 under the foot on `side`."""
    return f"fsr_{side}_{cell}"


def _arm(prefix: str, mirror: bool) -> list[str]:
    name = {stem: BY_NAME[prefix + stem] for stem in ("shoulder_pitch", "shoulder_roll", "elbow")}
    roll_axis, elbow_axis = _axis("shoulder_roll", mirror), _axis("elbow", mirror)
    shoulder = F.mirrored(F.SHOULDER_AXIS) if mirror else F.SHOULDER_AXIS
    elbow = F.mirrored(F.ELBOW_IN_UPPER_ARM) if mirror else F.ELBOW_IN_UPPER_ARM
    # The zero offsets, as fixed rotations of the child frame about the joint's own axis.
    abduct = _v(roll_axis + (math.radians(F.UPPER_ARM_ZERO_ABDUCTION_DEG),))
    flex = _v(elbow_axis + (math.radians(F.FOREARM_ZERO_FLEXION_DEG),))
    return [
        f'<body name="{prefix}shoulder" pos="{_v(shoulder)}">',
        _joint(name["shoulder_pitch"], _axis("shoulder_pitch", mirror)),
        *_link_content(F.SHOULDER, mirror, prefix),
        f'<body name="{prefix}upper_arm" pos="0 0 {-F.SHOULDER_ROLL_BELOW_M}" '
        f'axisangle="{abduct}">',
        _joint(name["shoulder_roll"], roll_axis),
        *_link_content(F.UPPER_ARM, mirror, prefix),
        f'<body name="{prefix}forearm" pos="{_v(elbow)}" axisangle="{flex}">',
        _joint(name["elbow"], elbow_axis),
        *_link_content(F.FOREARM, mirror, prefix),
        "</body>", "</body>", "</body>",
    ]


def _leg(prefix: str, side: str, mirror: bool) -> list[str]:
    hip = F.mirrored(F.HIP_POINT) if mirror else F.HIP_POINT
    chain = (  # (link, joint stem, body offset from the parent's frame)
        (F.PELVIS_YAW, "hip_yaw", hip),
        (F.HIP, "hip_roll", (0.0, 0.0, 0.0)),
        (F.THIGH, "hip_pitch", (0.0, 0.0, 0.0)),
        (F.SHIN, "knee", (0.0, 0.0, -F.THIGH_M)),
        (F.ANKLE, "ankle_pitch", (0.0, 0.0, -F.CALF_M)),
        (F.FOOT, "ankle_roll", (0.0, 0.0, 0.0)),
    )
    lines: list[str] = []
    for link, stem, offset in chain:
        lines.append(f'<body name="{prefix}{link.name}" pos="{_v(offset)}">')
        lines.append(_joint(BY_NAME[prefix + stem], _axis(stem, mirror)))
        lines.extend(_link_content(link, mirror, prefix))
    lines.extend(_fsr_sites(side, mirror))
    lines.extend("</body>" for _ in chain)
    return lines


def _head() -> list[str]:
    down = math.radians(F.CAMERA_DOWN_AT_ZERO_DEG)
    up = (math.sin(down), 0.0, math.cos(down))        # image up; it looks along (cos, 0, -sin)
    return [
        f'<body name="neck" pos="{_v(F.NECK_AXIS)}">',
        _joint(BY_NAME["head_pan"], F.JOINT_AXES["head_pan"]),
        *_link_content(F.NECK, False, ""),
        '<body name="head">',
        _joint(BY_NAME["head_tilt"], F.JOINT_AXES["head_tilt"]),
        *_link_content(F.HEAD, False, ""),
        f'<camera name="{CAMERA_HEAD}" pos="{_v(F.CAMERA_POS)}" '
        f'xyaxes="{_xyaxes((0.0, -1.0, 0.0), up)}" fovy="{F.CAMERA_FOVY_DEG:.6g}"/>',
        "</body>", "</body>",
    ]


def _follow_camera() -> str:
    """A camera that keeps its offset from the robot's centre of mass, looking at it.

    MuJoCo's trackcom keeps the offset the camera has from the centre of mass in the model's
    initial configuration (straight legs, torso at STAND_HEIGHT_M), where the centre of mass is
    roughly COM_BELOW_TORSO_M below the torso origin.
    """
    offset = (0.55, -0.80, 0.18)
    n = math.sqrt(sum(c * c for c in offset))
    back = tuple(c / n for c in offset)                 # the camera's +z points away from the view
    rn = math.hypot(back[0], back[1])
    right = (-back[1] / rn, back[0] / rn, 0.0)
    up = (back[1] * right[2] - back[2] * right[1], back[2] * right[0] - back[0] * right[2],
          back[0] * right[1] - back[1] * right[0])
    pos = (offset[0], offset[1], STAND_HEIGHT_M - COM_BELOW_TORSO_M + offset[2])
    return (f'<camera name="{CAMERA_FOLLOW}" mode="trackcom" pos="{_v(pos)}" '
            f'xyaxes="{_xyaxes(right, up)}" fovy="45"/>')


def _ball(ball: Ball, scene: Scene) -> list[str]:
    x, y = ball.position
    z = scene.floor_height(x) + ball.radius / math.cos(math.radians(scene.slope_deg))
    return [f'<body name="ball" pos="{_v((x, y, z))}">', '<freejoint name="ball"/>',
            f'<geom name="ball" type="sphere" size="{ball.radius:.6g}" mass="{ball.mass:.6g}" '
            f'rgba="{_v(ball.rgb)} 1" contype="{WORLD}" conaffinity="{WORLD | ROBOT}" '
            f'condim="6" friction="{scene.friction:.6g} 0.005 0.0001"/>', "</body>"]


def build_mjcf(scene: Scene = Scene(), servo: ServoModel = ServoModel(),
               timestep: float = 0.001, contact: Contact = Contact()) -> str:
    """The MJCF of the robot in `scene`, servos at P = 32 with torque on, as an XML string."""
    kp = servo.kp(P_GAIN_DEFAULT)
    damping = servo.damping + servo.back_emf_damping
    solref = f"{contact.timeconst:.9g} {contact.dampratio:.9g}"
    slope = math.radians(scene.slope_deg)
    accel_x, accel_y = F.ACCEL_AXES
    gyro_x, gyro_y = F.GYRO_AXES
    body = [
        f'<body name="torso" pos="0 0 {STAND_HEIGHT_M:.6g}" childclass="robot">',
        '<freejoint name="root"/>',
        *_link_content(F.TORSO, False, ""),
        f'<site name="imu_accel" pos="{_v(F.ACCEL_POS)}" xyaxes="{_xyaxes(accel_x, accel_y)}" '
        'size="0.004"/>',
        f'<site name="imu_gyro" pos="{_v(F.GYRO_POS)}" xyaxes="{_xyaxes(gyro_x, gyro_y)}" '
        'size="0.004"/>',
        *_head(),
        *_arm("r_", True), *_arm("l_", False),
        *_leg("r_", "right", True), *_leg("l_", "left", False),
        "</body>",
    ]
    actuators = [f'<position name="{j.name}" joint="{j.name}" kp="{kp:.9g}" '
                 f'forcerange="{-servo.stall_torque:.6g} {servo.stall_torque:.6g}"/>'
                 for j in JOINTS]
    sensors = [f'<touch name="{fsr_site(side, k)}" site="{fsr_site(side, k)}"/>'
               for side in ("right", "left") for k in range(1, 5)]
    sensors += ['<accelerometer name="accel" site="imu_accel"/>',
                '<gyro name="gyro" site="imu_gyro"/>']
    world = [
        '<light name="sun" directional="true" pos="0 0 3" dir="-0.3 0.2 -1" '
        'diffuse="0.5 0.5 0.5" castshadow="false"/>',
        f'<geom name="floor" type="plane" size="20 20 0.05" euler="0 {-slope:.6g} 0" '
        f'material="floor" contype="{WORLD}" conaffinity="{WORLD | ROBOT}" '
        f'friction="{scene.friction:.6g} 0.005 0.0001" solref="{solref}"/>',
        _follow_camera(),
        *body,
        *(_ball(scene.ball, scene) if scene.ball is not None else []),
    ]
    return "\n".join([
        '<mujoco model="darwin-op">',
        '<compiler angle="radian" autolimits="true"/>',
        f'<option timestep="{timestep:.6g}" integrator="implicitfast" '
        f'gravity="0 0 {-GRAVITY:.6g}"/>',
        '<visual><global offwidth="1280" offheight="960"/>'
        '<quality shadowsize="0" offsamples="0"/>'
        '<headlight ambient="0.45 0.45 0.45" diffuse="0.55 0.55 0.55" specular="0 0 0"/>'
        '</visual>',
        '<asset>',
        '<texture name="checker" type="2d" builtin="checker" rgb1="0.25 0.55 0.25" '
        'rgb2="0.35 0.65 0.35" width="256" height="256"/>',
        '<material name="floor" texture="checker" texrepeat="80 80"/>',
        '<material name="robot" rgba="0.42 0.42 0.45 1"/>',
        '</asset>',
        '<default><default class="robot">',
        f'<geom contype="{ROBOT}" conaffinity="{WORLD}" material="robot" solref="{solref}"/>',
        f'<joint damping="{damping:.9g}" armature="{servo.armature:.9g}" '
        f'frictionloss="{servo.frictionloss:.9g}"/>',
        '</default></default>',
        '<worldbody>', *world, '</worldbody>',
        '<actuator>', *actuators, '</actuator>',
        '<sensor>', *sensors, '</sensor>',
        '</mujoco>',
    ])
