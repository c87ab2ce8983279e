"""The DARwIn-OP's physical facts, each with its source: the one table the MJCF is built from.

Frames. Every position is in metres in a link's own frame, Z up, X forward, Y to the robot's left,
with the robot in its zero pose (all servos at 2048), the frame of the torso being the ROBOTIS /
Webots / URDF body origin (on the centre line, roughly at shoulder-axis height, 5 mm in front of
the hip axes). Each leg link's frame sits on the joint that moves it and is parallel to the
torso's at zero; facts are given for the LEFT side and mirrored (y -> -y) for the right.

Sources (facts only: no file of theirs is used; docs/physics-model.md lists them with the checks):

- FW: ROBOTIS framework, ``darwinop-ens/darwin-op:Framework/src/motion/Kinematics.cpp@3e0a6d13``
  (THIGH_LENGTH, CALF_LENGTH, ANKLE_LENGTH, LEG_SIDE_OFFSET, CAMERA_DISTANCE,
  EYE_TILT_OFFSET_ANGLE).
- WB: Webots DARwIn-OP proto, ``cyberbotics/webots:projects/robots/robotis/darwin-op/protos/
  Darwin-op.proto@d71446ee`` (R2023b, Z-up torso frame; its link frames are Y-up: x left,
  y up, z forward, converted here by hand), and the Webots 8.3 copy
  ``rm32/Darwin:protos/Darwin-op.proto@b862f621`` (same masses and centres of mass).
- HR: HumaRobotics-lineage URDF ``bit-bots/robotis_op_common:darwin_description/urdf/
  darwin.urdf@fdf3088d`` (kinematic offsets only; its inertias are in the wrong units).
- EM: ROBOTIS e-Manual, MX-28 specifications (emanual.robotis.com/docs/en/dxl/mx/mx-28-2,
  the same servo under protocol 2.0) and the DARwIn-OP references.
- NU: NUbots' DARwIn-OP kinematics configuration (heel 45.1 mm, toe 47.2 mm from the ankle,
  measured), for the sole's extent.

Inertias are NOT taken from any source: each link's is computed here as that of a uniform solid
primitive (``inertia_shape``: a box or a sphere) of the link's mass, centred on its centre of
mass, axes along the link frame. The primitives are the Webots collision boxes where those span
the link, else boxes spanning the link's length (said per link). The reflected rotor inertia
(armature, darwind.sim.physics.model.ServoModel) dominates every joint's effective inertia, so
this simplification barely shows in the dynamics.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

Vec3 = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class Box:
    """A box primitive: full extents along x (forward), y (left), z (up) and its centre."""

    size: Vec3
    centre: Vec3

    def inertia(self, mass: float) -> Vec3:
        """Principal moments (kg m^2) of a uniform solid box of `mass` about its centre."""
        x, y, z = self.size
        return (mass * (y * y + z * z) / 12.0, mass * (x * x + z * z) / 12.0,
                mass * (x * x + y * y) / 12.0)


@dataclass(frozen=True, slots=True)
class Sphere:
    """A sphere primitive: radius and centre."""

    radius: float
    centre: Vec3

    def inertia(self, mass: float) -> Vec3:
        """Principal moments (kg m^2) of a uniform solid sphere of `mass`."""
        i = 0.4 * mass * self.radius * self.radius
        return (i, i, i)


@dataclass(frozen=True, slots=True)
class Link:
    """One rigid link: mass, centre of mass, collision primitives and the inertia primitive."""

    name: str
    mass: float                          # kg
    com: Vec3                            # centre of mass in the link frame
    collision: tuple[Box | Sphere, ...]  # what touches the floor and the ball
    inertia_shape: Box | Sphere          # uniform solid whose inertia the link gets
    source: str

    def inertia(self) -> Vec3:
        """Principal moments of inertia about the centre of mass (kg m^2), from inertia_shape."""
        return self.inertia_shape.inertia(self.mass)


def _at_com(size: Vec3, com: Vec3) -> Box:
    return Box(size, com)


# --- kinematics -------------------------------------------------------------------------------

THIGH_M = 0.093            # hip pitch -> knee. FW THIGH_LENGTH 93.0; WB knee anchor; HR LKnee
CALF_M = 0.093             # knee -> ankle pitch. FW CALF_LENGTH 93.0; WB ankle anchor; HR
ANKLE_TO_SOLE_M = 0.0335   # ankle axis -> sole. FW ANKLE_LENGTH 33.5; WB foot box 27 + 6.5 mm
LEG_LENGTH_M = THIGH_M + CALF_M + ANKLE_TO_SOLE_M   # 0.2195: FW LEG_LENGTH 219.5
HIP_OFFSET_Y_M = 0.037     # each hip from the centre line (74 mm apart). FW LEG_SIDE_OFFSET 37.0;
#                            WB PelvYL/R anchor x = +/-0.037; HR LHipYaw y = +/-0.037
HIP_POINT: Vec3 = (-0.005, HIP_OFFSET_Y_M, -0.1222)  # where the hip yaw, roll and pitch axes
#                            meet, left. WB PelvY anchor (+/-0.037, -0.1222, -0.005) (8.3, Y-up);
#                            HR: yaw at z -0.09355 plus 0.028652 to roll/pitch = -0.1222
NECK_AXIS: Vec3 = (0.0, 0.0, 0.051)  # pan axis vertical through it, tilt axis lateral through
#                            it. WB Neck anchor (0, 0, 0.051); HR HeadPan 0.0235 + HeadTilt 0.02715
SHOULDER_AXIS: Vec3 = (0.0, 0.082, 0.0)  # shoulder pitch axis, left. WB ShoulderL anchor
#                            (0, 0.082, 0); HR 0.06035 + 0.02165
SHOULDER_ROLL_BELOW_M = 0.016   # roll axis below the pitch axis. WB ArmUpper anchor -0.016; HR
ELBOW_IN_UPPER_ARM: Vec3 = (0.016, 0.0, -0.060)  # elbow axis in the upper-arm frame (arm along
#                            -z): 60 mm along, 16 mm forward. WB ArmLower anchor (0, -0.06, 0.016)

# Servo zero is not "straight arm" (WB joint positions against their endPoint rotations; also
# HR's 0.785/1.571 rad origins): at shoulder roll 0 the upper arm is abducted 45 deg, at elbow 0
# the forearm is flexed 90 deg (points forward with the upper arm down).
UPPER_ARM_ZERO_ABDUCTION_DEG = 45.0
FOREARM_ZERO_FLEXION_DEG = 90.0

# --- camera (head frame = tilt axis, level at tilt 0) --------------------------------------------
CAMERA_POS: Vec3 = (0.0487, 0.0, -0.0022)  # WB Camera (0, 0.0329, 0.0360) in the head frame, which
#                            WB pitches 45 deg down at tilt zero: 48.7 mm ahead, 2.2 mm below
CAMERA_DOWN_AT_ZERO_DEG = 40.0   # optical axis below horizontal at tilt 0: FW
#                            EYE_TILT_OFFSET_ANGLE (Head.cpp: top limit = 40 looks level), the
#                            reading darwind.behaviour.ball_follow uses (tilt 40 = horizon).
#                            WB's frame would give 45: the two disagree; check on the robot.
CAMERA_FOVY_DEG = 46.0           # vertical. FW Camera.cpp 58 x 46 deg
CAMERA_SIZE = (320, 240)         # width, height: FW Camera.cpp capture mode

# --- IMU (CM-730 on the torso's centre line) ----------------------------------------------------
ACCEL_POS: Vec3 = (-0.010, 0.0, -0.068)  # WB Accelerometer translation (R2023b)
GYRO_POS: Vec3 = (0.010, 0.0, -0.068)    # WB Gyro translation (R2023b)
# Sensor axes in the torso frame, as (x axis, y axis); z = x cross y is up for both. The real
# board's orientation is not published (UNCONFIRMED); this is Webots': accelerometer rotated
# -90 deg about z (X to the robot's right, Y forward: pitched forward, Y reads low, as the
# framework's fall check expects), gyro rotated 180 deg (X backward, Y to the right: gyro Y is the
# pitch rate and gyro X the roll rate, the framework's FB_GYRO and RL_GYRO).
ACCEL_AXES: tuple[Vec3, Vec3] = ((0.0, -1.0, 0.0), (1.0, 0.0, 0.0))
GYRO_AXES: tuple[Vec3, Vec3] = ((-1.0, 0.0, 0.0), (0.0, -1.0, 0.0))

# --- feet and FSR cells ---------------------------------------------------------------------------
SOLE = Box((0.105, 0.066, 0.013), (-0.001, 0.011, -0.027))  # left foot, in the ankle frame:
#                            WB FootL/R boundingObject 66 x 13 x 105 mm (Y-up) at 11 mm outboard,
#                            27 mm down, 1 mm back; sole at 27 + 6.5 = 33.5 mm (FW ANKLE_LENGTH)
# The FSR board's four cells have no published coordinates. This model
# feels each cell as the load on one quadrant of the sole box, which stands on its four corners
# (MuJoCo's box-plane contacts, +/-52.5 x +/-33 mm about the sole centre); darwind.robot.sensors
# assumes a +/-40 x +/-21 mm cell rectangle when it turns the board's bytes into millimetres, so
# the daemon reads this model's centre of pressure about 0.76 x / 0.64 x of its true offset.
# Cell order FSR1..FSR4 and each board's X/Y sense are the simulated board's, defined once in
# darwind/sim/feet.py (CELL_CORNERS, BOARD_AXES) for the kinematic and the physics robot alike.

# --- links (left side; masses: WB physics nodes, identical in R2023b and 8.3) --------------------

WB = "WB physics (mass, centerOfMass)"

# The torso's centre of mass is HR's CAD value, not WB's. WB's (-0.05, 0, -0.08) is a pair of
# round numbers that the torso's contents cannot produce: 0.36 kg of its 0.976 kg are five MX-28s
# near the neck, shoulder and hip-yaw axes (about (-0.002, -0.024) m on average), so the other
# 0.616 kg (PC board, battery, CM-730, frame) would have to be centred at (-0.078, -0.113) m, behind
# the back plate (x >= -0.076) and 25 mm below the lowest collision box (z >= -0.088). HR's
# (-0.0193, -0.0387) puts them at (-0.029, -0.047) m, inside the envelope near its middle
# (docs/physics-model.md, "Torso centre of mass"). HR's triple is in a Y-up frame (x lateral,
# y up, z forward: its y = -0.0387 is the height, as its 0.97559947 kg and inertia products are
# WB's); its 3 mm lateral offset is dropped, as WB's frame sense for it is not known.
TORSO_COM: Vec3 = (-0.0193, 0.0, -0.0387)
TORSO = Link(
    "torso", 0.975599, TORSO_COM,
    # WB boundingObject: four boxes (Y-up sizes converted to x fwd, y lat, z up); the third is
    # tilted 0.1 rad about the lateral axis in WB, kept axis-aligned here.
    (Box((0.091, 0.100, 0.058), (-0.025, 0.0, -0.059)),
     Box((0.076, 0.114, 0.045), (-0.038, 0.0, -0.029)),
     Box((0.076, 0.114, 0.058), (-0.027, 0.0, -0.006)),
     Box((0.016, 0.114, 0.046), (0.028, 0.0, -0.042))),
    _at_com((0.112, 0.114, 0.111), TORSO_COM),   # the four boxes' envelope
    "mass: WB 0.975599 (HR 0.97559947); COM: HR MP_BODY inertial origin (-0.003053, -0.038651, "
    "-0.019268) read as (lateral, up, forward), i.e. 19.3 mm back and 38.7 mm down; WB's "
    "(-0.05, 0, -0.08) is not physically reachable (above)")
NECK = Link(
    "neck", 0.0243577, (-0.0007, 0.0, -0.0166),
    (Box((0.022, 0.044, 0.043), (0.0, 0.0, -0.009)),),
    _at_com((0.022, 0.044, 0.043), (-0.0007, 0.0, -0.0166)),
    f"{WB}: 8.3 COM (0.0014, -0.0166, -0.0007) (Y-up; lateral 1.4 mm dropped); box 44x43x22 mm")
HEAD = Link(
    "head", 0.158042, (0.0186, 0.0, 0.0077),
    (Sphere(0.044, (0.007, 0.0, 0.024)),),
    Sphere(0.044, (0.0186, 0.0, 0.0077)),
    f"{WB}: COM (0.0001, 0.0186, 0.0077) in the 45-deg-pitched head frame, levelled here; "
    "collision: WB capsule r 42 mm (HR sphere r 44 mm) at (0, 0.022, -0.012), levelled")
SHOULDER = Link(
    "shoulder", 0.025913, (0.0, 0.0, -0.008),
    (Box((0.044, 0.027, 0.022), (0.0, 0.0, -0.008)),),
    Box((0.044, 0.027, 0.022), (0.0, 0.0, -0.008)),
    f"{WB}: mass; WB box 27x22x44 mm, placed between the pitch and roll axes (approximate; WB's "
    "COM, 14 mm off, is in a frame this model does not reproduce)")
UPPER_ARM = Link(  # frame: on the roll axis, arm along -z, carrying the 45 deg zero abduction
    "upper_arm", 0.168377, (0.0007, 0.0, -0.0362),
    (Box((0.040, 0.036, 0.044), (0.0, 0.0, -0.019)),
     Box((0.051, 0.036, 0.036), (0.003, 0.0, -0.060))),
    _at_com((0.051, 0.036, 0.080), (0.0007, 0.0, -0.0362)),   # spans both WB boxes
    f"{WB}: COM (-0.0007, -0.0362, 0.0007) (Y-up); WB boxes 36x44x40 and 36x36x51 mm")
FOREARM = Link(  # frame: on the elbow axis, forearm along -z, carrying the 90 deg zero flexion
    "forearm", 0.0592885, (-0.0135, -0.0067, -0.0458),
    (Box((0.036, 0.027, 0.113), (-0.016, -0.0075, -0.073)),),
    Box((0.036, 0.027, 0.113), (-0.0135, -0.0067, -0.0458)),
    f"{WB}: COM (-0.0067, -0.0458, -0.0135), box 27x113x36 mm at (-0.0075, -0.073, -0.016) "
    "(Y-up forearm frame: x lateral, -y along the forearm, z its 'up')")
PELVIS_YAW = Link(
    "pelvis_yaw", 0.0270692, (0.0005, 0.0, 0.0184),
    (Box((0.050, 0.022, 0.028), (0.001, 0.0, 0.017)),),
    Box((0.050, 0.022, 0.028), (0.0005, 0.0, 0.0184)),
    f"{WB}: COM (0, 0.0184, 0.0005) (8.3 Y-up), box 22x28x50 mm 17 mm above the hip point")
HIP = Link(
    "hip", 0.167108, (-0.0182, 0.0001, -0.0139),
    (Box((0.077, 0.036, 0.043), (-0.023, 0.0, -0.0105)),),
    Box((0.077, 0.036, 0.043), (-0.0182, 0.0001, -0.0139)),
    f"{WB}: hip roll/pitch servo block, COM (0.0001, -0.0139, -0.0182), box 36x43x77 mm")
THIGH = Link(
    "thigh", 0.119043, (0.0007, -0.0003, -0.0630),
    (Box((0.042, 0.053, 0.035), (0.006, 0.0, -0.058)),),
    _at_com((0.042, 0.053, THIGH_M), (0.0007, -0.0003, -0.0630)),  # WB box spread hip -> knee
    f"{WB}: COM (-0.0003, -0.0630, 0.0007), box 53x35x42 mm at 58 mm down")
SHIN = Link(
    "shin", 0.0703098, (0.0065, -0.0006, -0.0540),
    (Box((0.041, 0.064, 0.034), (-0.001, 0.0, -0.058)),
     Box((0.027, 0.062, 0.073), (0.016, 0.0, -0.020))),
    _at_com((0.041, 0.064, CALF_M), (0.0065, -0.0006, -0.0540)),   # spread knee -> ankle
    f"{WB}: COM (-0.0006, -0.0540, 0.0065), boxes 64x34x41 and 62x73x27 mm (0.04 rad tilt dropped)")
ANKLE = Link(
    "ankle", 0.167108, (-0.0185, -0.0002, 0.0139),
    (Box((0.083, 0.036, 0.045), (-0.0205, 0.0, 0.010)),),
    Box((0.083, 0.036, 0.045), (-0.0185, -0.0002, 0.0139)),
    f"{WB}: ankle pitch/roll servo block, COM (-0.0002, 0.0139, -0.0185), box 36x45x83 mm")
FOOT = Link(
    "foot", 0.0794462, (-0.0005, 0.0095, -0.0260),
    (SOLE,),
    Box(SOLE.size, (-0.0005, 0.0095, -0.0260)),
    f"{WB}: COM (0.0095, -0.0260, -0.0005), sole box 66x13x105 mm")

ARM_LINKS = (SHOULDER, UPPER_ARM, FOREARM)
LEG_LINKS = (PELVIS_YAW, HIP, THIGH, SHIN, ANKLE, FOOT)
ALL_LINKS = (TORSO, NECK, HEAD) + ARM_LINKS + ARM_LINKS + LEG_LINKS + LEG_LINKS
TOTAL_MASS_KG = sum(link.mass for link in ALL_LINKS)   # 2.925 (WB sum; e-Manual 2.9 kg)

# --- joint axes in joint space (darwind/cpg/conventions.py, darwind/robot/joints.py) ----------
# The axis of each joint in its link frame for the LEFT side, and whether the right side's axis is
# the mirror image (y -> -y of a rotation axis flips its x and z components, keeps y). With these,
# a positive joint-space angle means what conventions.py and joints.py say, on both sides:
#   hip_yaw + toes to the left; hip_roll + abduction; hip_pitch + thigh backward; knee + bend;
#   ankle_pitch + toes up; ankle_roll + the sole's outer edge up (same sense as hip roll);
#   shoulder_pitch + arm forward; shoulder_roll + abduction; elbow + more flexion;
#   head_pan + left; head_tilt + up.
# Cross-checks against WB axes (WB's controller maps its joint angle to the servo value 1:1):
# LegUpperR axis +left and joints.py r_hip_pitch direction +1 (both: servo + = thigh back);
# PelvR axis -forward and r_hip_roll +1 (servo + = right foot outward); ShoulderL axis +left and
# l_shoulder_pitch -1 (servo + = arm back, so joint + = forward); ArmUpperL axis -forward and
# l_shoulder_roll -1 (joint + = abduction); Head axis -left and head_tilt +1 (servo + = up).
JOINT_AXES: dict[str, Vec3] = {
    "hip_yaw": (0.0, 0.0, 1.0),
    "hip_roll": (1.0, 0.0, 0.0),
    "hip_pitch": (0.0, 1.0, 0.0),
    "knee": (0.0, 1.0, 0.0),
    "ankle_pitch": (0.0, -1.0, 0.0),
    "ankle_roll": (1.0, 0.0, 0.0),
    "shoulder_pitch": (0.0, -1.0, 0.0),
    "shoulder_roll": (1.0, 0.0, 0.0),
    "elbow": (0.0, -1.0, 0.0),
    "head_pan": (0.0, 0.0, 1.0),
    "head_tilt": (0.0, -1.0, 0.0),
}


# Joints whose positive sense is NOT mirrored between the sides (joints.py: hip yaw + turns the
# toes left on both legs); every other side joint's right axis is mirrored_axis(left axis).
UNMIRRORED_JOINTS = frozenset({"hip_yaw"})


def mirrored_axis(axis: Vec3) -> Vec3:
    """A rotation axis reflected through the sagittal plane (an axial vector: x and z flip)."""
    return (-axis[0], axis[1], -axis[2])


def mirrored(point: Vec3) -> Vec3:
    """A point reflected through the sagittal plane (y -> -y)."""
    return (point[0], -point[1], point[2])


# --- the MX-28 (EM; http://support.robotis.com/en/product/dynamixel/mx_series/mx-28.htm) --------
MX28_STALL_TORQUE_NM = 2.5        # at 12 V (2.3 at 11.1 V, 3.1 at 14.8 V); WB maxTorque 2.5
MX28_NO_LOAD_RAD_S = 55.0 * 2.0 * math.pi / 60.0   # 55 rpm at 12 V = 5.76 rad/s. WB's maxVelocity
#                            12.26 is about twice the datasheet's: the datasheet is taken
MX28_GEAR_RATIO = 193.0
