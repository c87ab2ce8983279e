"""How high the swing foot is, and why: the touchdown experiment's measurements, link by link.

- ``rigid_curve``: the CPG's own joint targets (no body) through the leg kinematics
  (darwind.robot.kinematics.leg_fk): the swing sole's lowest corner above the plane of the
  stance sole, over one step cycle of a settled walk. Rigid joints on a rigid stance leg: where
  this comes back to 0 is where the primitives themselves put the foot down.
- ``clearance``: the same height for any pair of leg poses (targets, or the servos' measured
  positions), so the clearance the targets ask for can be split into what each joint's
  tracking error takes away (``budget``).
- ``SwingRecorder``: a walk hook (darwind.experiments.harness) that keeps, every cycle, what the
  daemon's telemetry recorded (phases, targets, measured positions, foot loads, regulation
  events) beside ground truth (each sole's lowest corner above the floor, the stance hip roll's
  torque and the torque gravity puts on it).

Heights in metres, phases in radians (the swing leg's: lift-off at -pi/2, touchdown at pi/2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Sequence

import numpy as np

from darwind.cpg import Cpg, load_preset
from darwind.cpg.conventions import JOINTS, SIDES
from darwind.robot import facts as F
from darwind.robot.joints import CPG_TARGET_JOINTS, LEFT, RIGHT
from darwind.robot.kinematics import leg_fk
from darwind.telemetry.record import EVENT_BITS, names_of

if TYPE_CHECKING:
    from darwind.experiments.rig import Rig

HALF_PI = math.pi / 2
CYCLE_S = 0.008
SETTLE_S = 20.0             # rigid_curve: the CPG's amplitudes ramp up and its high-pass settles
SOLE_UP_M = 0.002           # a sole this high has left the floor
SOLE_DOWN_M = 0.0005        # and this low is back on it (the contact sinks it ~0.1 mm)
FIRST_LOAD_N = 1.0          # the floor's first push on a landing sole
LEG = 6                     # joints per leg in the CPG's target order
ROLL, PITCH_JOINTS = (JOINTS.index("hip_roll"), JOINTS.index("ankle_roll")), (
    JOINTS.index("knee"), JOINTS.index("hip_pitch"), JOINTS.index("ankle_pitch"))
_SERVO_INDEX = tuple(j.id - 1 for j in CPG_TARGET_JOINTS)   # telemetry arrays are by servo ID
_BODY_SIDE = {"L": LEFT, "R": RIGHT}

Pose = Sequence[float]      # one leg's six joint-space angles, deg, in JOINTS order

# The clearance budget's groups, taken in this order: (name, leg, joint indices).
GROUPS: tuple[tuple[str, str, tuple[int, ...]], ...] = (
    ("stance leg's rolls (hip, ankle)", "stance", ROLL),
    ("stance knee", "stance", (JOINTS.index("knee"),)),
    ("stance hip and ankle pitch, hip yaw", "stance",
     (JOINTS.index("hip_pitch"), JOINTS.index("ankle_pitch"), JOINTS.index("hip_yaw"))),
    ("swing knee", "swing", (JOINTS.index("knee"),)),
    ("swing hip and ankle pitch", "swing",
     (JOINTS.index("hip_pitch"), JOINTS.index("ankle_pitch"))),
    ("swing leg's rolls, hip yaw", "swing", ROLL + (JOINTS.index("hip_yaw"),)),
)


def _rotation(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Rz(yaw) Ry(pitch) Rx(roll), degrees: a FootPose's orientation as a matrix."""
    r, p, y = (math.radians(a) for a in (roll, pitch, yaw))
    rz = np.array([[math.cos(y), -math.sin(y), 0.0], [math.sin(y), math.cos(y), 0.0],
                   [0.0, 0.0, 1.0]])
    ry = np.array([[math.cos(p), 0.0, math.sin(p)], [0.0, 1.0, 0.0],
                   [-math.sin(p), 0.0, math.cos(p)]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, math.cos(r), -math.sin(r)],
                   [0.0, math.sin(r), math.cos(r)]])
    return rz @ ry @ rx


def _sole(side: str, angles: Pose) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """A sole's point, orientation and four bottom corners in the torso frame (m)."""
    pose = leg_fk(side, angles)
    rot = _rotation(pose.roll, pose.pitch, pose.yaw)
    point = np.array([pose.x, pose.y, pose.z])
    (cx, cy, _), (sx, sy, _) = F.SOLE.centre, F.SOLE.size   # the left foot's; mirrored on R
    cy = cy if side == "L" else -cy
    corners = [point + rot @ np.array([cx + fx * sx / 2, cy + fy * sy / 2, 0.0])
               for fx in (-1, 1) for fy in (-1, 1)]
    return point, rot, corners


def clearance(swing_side: str, swing: Pose, stance: Pose) -> float:
    """How far the swing sole's lowest corner is above the stance sole's plane (m)."""
    stance_side = "R" if swing_side == "L" else "L"
    point, rot, _ = _sole(stance_side, stance)
    up = rot[:, 2]
    return min(float(np.dot(c - point, up)) for c in _sole(swing_side, swing)[2])


def rigid_curve(preset: str, **values: Any) -> list[tuple[float, float]]:
    """(phase, clearance) of the left swing over one step cycle of the CPG's settled walk."""
    params = dict(load_preset(preset), regulation=False, **values)
    cpg = Cpg(params)
    cpg.start()
    cycle = 2 * math.pi / float(params["omega"])
    points = []
    for k in range(round((SETTLE_S + cycle) / CYCLE_S)):
        out = cpg.step(CYCLE_S, 0.0, 0.0)
        phase = out.phases[0]
        if out.time > SETTLE_S and -HALF_PI <= phase <= HALF_PI:
            points.append((phase, clearance("L", out.targets[:LEG], out.targets[LEG:])))
    return sorted(points)


def rigid_touchdown(curve: Sequence[tuple[float, float]]) -> float | None:
    """The first phase after mid-swing at which the rigid swing sole is back on the plane."""
    return next((p for p, h in curve if p > 0.0 and h <= 0.0), None)


def at_phase(curve: Sequence[tuple[float, float]], phase: float) -> float:
    """The curve's value nearest `phase`."""
    return min(curve, key=lambda ph: abs(ph[0] - phase))[1]


@dataclass(frozen=True, slots=True)
class Sample:
    """One cycle of a walk: what the daemon recorded and what ground truth says."""

    t: float                               # s into the walk
    x: float                               # the torso's forward position, m (truth)
    phase: tuple[float, float]             # L, R
    target: tuple[float, ...]              # 12 leg targets, CPG order (L then R), deg
    measured: tuple[float, ...]            # 12 present positions, the same order, deg
    load: tuple[float, float]              # the daemon's decoded foot loads, N
    events: tuple[str, ...]                # regulation events, "a_adv_L" ...
    sole: tuple[float, float]              # lowest corner above the floor, m (truth)
    force: tuple[float, float]             # noiseless normal force on each sole, N (truth)
    roll_torque: tuple[float, float]       # each hip roll servo's torque, N m, + abducts
    roll_gravity: tuple[float, float]      # gravity's torque on what each hip roll carries


class SwingRecorder:
    """A walk hook: keeps a Sample per cycle from `after_s` into the walk on."""

    def __init__(self, after_s: float) -> None:
        self.after_s = after_s
        self.samples: list[Sample] = []
        self.midswings: list[float] = []    # when the left leg crossed mid-swing, s
        self._rolls: list[tuple[int, int, set[int]]] | None = None

    def __call__(self, rig: Rig, t: float) -> bool:
        record = rig.daemon.ring.latest()
        if record is None:                  # nothing published yet
            return False
        body = rig.truth
        if self._rolls is None:
            self._rolls = [self._roll(body, side) for side in SIDES]
        if t < self.after_s:
            return False
        target, measured = record["target"], record["measured"]
        phase = (float(record["phase"][0]), float(record["phase"][1]))
        if self.samples and self.samples[-1].phase[0] < 0.0 <= phase[0] < HALF_PI:
            self.midswings.append(t)
        d = body.data
        torque, gravity = [], []
        for joint, actuator, carried in self._rolls:
            torque.append(float(d.actuator_force[actuator]))
            axis, anchor = d.xaxis[joint], d.xanchor[joint]
            g = 0.0
            for b in carried:
                arm = d.xipos[b] - anchor
                g += float(np.dot(np.cross(arm, body.model.body_mass[b] * body.model.opt.gravity),
                                  axis))
            gravity.append(g)
        self.samples.append(Sample(
            t, body.truth_torso_position()[0], phase, tuple(float(target[i]) for i in _SERVO_INDEX),
            tuple(float(measured[i]) for i in _SERVO_INDEX),
            (float(record["load"][0]), float(record["load"][1])),
            tuple(names_of(int(record["events"]), EVENT_BITS)),
            (body.truth_sole_height(LEFT), body.truth_sole_height(RIGHT)),
            (body.truth_foot_force(LEFT), body.truth_foot_force(RIGHT)),
            (torque[0], torque[1]), (gravity[0], gravity[1])))
        return False

    @staticmethod
    def _roll(body: Any, side: str) -> tuple[int, int, set[int]]:
        """A hip roll joint's id, its actuator's, and the bodies it holds up on a standing
        leg: all but its own subtree (the leg below it, which the floor carries)."""
        m = body.model
        name = next(j.name for j in CPG_TARGET_JOINTS
                    if j.name.endswith("hip_roll") and j.side == _BODY_SIDE[side])
        joint = m.joint(name).id
        below = {int(m.jnt_bodyid[joint])}
        for b in range(m.nbody):
            if int(m.body_parentid[b]) in below:
                below.add(b)
        return joint, m.actuator(name).id, set(range(1, m.nbody)) - below


def gait(recorder: SwingRecorder) -> tuple[float, float]:
    """Forward speed (m/s) and step period (s, between left mid-swings) over what `recorder`
    kept; NaN without two samples (two mid-swings)."""
    s, m = recorder.samples, recorder.midswings
    speed = (s[-1].x - s[0].x) / (s[-1].t - s[0].t) if len(s) > 1 else math.nan
    period = (m[-1] - m[0]) / (len(m) - 1) if len(m) > 1 else math.nan
    return speed, period


def legs(sample: Sample, leg: int, measured: bool) -> tuple[Pose, Pose]:
    """(swing leg, stance leg) poses of a sample, its targets or its measured positions."""
    angles = sample.measured if measured else sample.target
    other = 1 - leg
    return angles[LEG * leg:LEG * leg + LEG], angles[LEG * other:LEG * other + LEG]


def budget(samples: Sequence[Sample], low: float, high: float) -> tuple[float, list[float],
                                                                         float, float]:
    """The clearance the targets give over swing phases [low, high), what each of GROUPS takes
    from it (the targets replaced by the measured positions group by group, in order), the
    clearance of the measured positions and ground truth's: means over both legs' swings, m."""
    start: list[float] = []
    end: list[float] = []
    truth: list[float] = []
    losses: list[list[float]] = [[] for _ in GROUPS]
    for s in samples:
        for leg, side in enumerate(SIDES):
            if not low <= s.phase[leg] < high:
                continue
            swing, stance = (list(p) for p in legs(s, leg, measured=False))
            m_swing, m_stance = legs(s, leg, measured=True)
            h = clearance(side, swing, stance)
            start.append(h)
            for k, (_, which, joints) in enumerate(GROUPS):
                for j in joints:
                    if which == "stance":
                        stance[j] = m_stance[j]
                    else:
                        swing[j] = m_swing[j]
                after = clearance(side, swing, stance)
                losses[k].append(h - after)
                h = after
            end.append(h)
            truth.append(s.sole[leg])
    return (float(np.mean(start)), [float(np.mean(x)) for x in losses], float(np.mean(end)),
            float(np.mean(truth)))
