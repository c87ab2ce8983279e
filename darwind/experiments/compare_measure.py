"""What the CPG-versus-ZMP comparison (the paper's section 4.5) measures on the physics robot.

``Meter`` is a walk's hook (darwind.experiments.harness): over a window of the walk it keeps,
cycle by cycle, what the daemon did (from its telemetry record: the 12 leg targets, both feet's
FSR loads, the CPU time of the gait engine's step) and what the body did (ground truth: the
centre of mass, the centre of pressure of the floor's push on the soles, the soles' places, the
heading), and it integrates the legs' mechanical work at every physics timestep. ``summarise``
turns a window into the comparison's figures (``Gait``).

Mechanical work (the paper's Eq. 24, W = sum over the 12 leg servos of the integral of
|tau * omega| dt) is integrated at the body's 1 ms timestep, not sampled at the loop's 8 ms (a
sample per cycle falls at the same point of every cycle, just before the new goals, and reads
the ZMP walk's work 10 % low). tau is the torque the servo's motor puts on its joint: the P
term's drive (the model's position actuator) together with the motor's back-EMF damping, which
in a DC motor is part of the same torque (k_t * i, with i = (V - k_e * omega) / R). The P term
alone (``work_drive_j``) counts the energy the back-EMF takes back as work done: it is 3 to 4
times the motor's. Dry gear friction is a loss after the motor and is not counted.

Footsteps: a foot's stances are the spans its FSR load stays above CONTACT_N, without the
scuffs (shorter than SCUFF_S) and joined across bounces (lifts shorter than LIFTED_S); each
begins with a touchdown. A scuff is the foot striking the floor and bouncing off it, or
dragging on it, before it settles. The height and pitch are the torso frame's, above the floor
and from the vertical. At each touchdown: the sagittal step, the landing sole ahead of the other
sole along the robot's heading; the lateral foot placement, half their distance across it
(the paper's 0.032 m is each foot's distance from the midline); the lateral step, how far the
landing foot moved sideways since its last touchdown (a side step); the impact, the highest
load from the foot's lift-off to IMPACT_S after its touchdown (its scuffs' strikes included);
the scuffs it made in between. Duty factor: the share of the window each foot carries
more than CONTACT_N.

COM path: how far the centre of mass moves backward (against the heading) per step, summed
over every cycle it does (the paper: the CPG's COM "briefly moves back in double support"), and
its sway, the 5-95 % range of its offset across the heading from the soles' midpoint.
"""

from __future__ import annotations

import math
import statistics
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from darwind.robot.joints import CPG_TARGET_JOINTS
from darwind.robot.kinematics import ANKLE_TO_SOLE_M

if TYPE_CHECKING:
    from darwind.experiments.rig import Rig

CONTACT_N = 3.0      # a foot carrying more than this is on the ground (the robot weighs 28.7 N)
SCUFF_S = 0.1        # contact shorter than this is a scuff, not a stance
LIFTED_S = 0.1       # and a lift shorter than this between two contacts is a bounce
IMPACT_S = 0.05      # the impact: the highest load this long after touchdown, before the weight
#                      comes onto the foot (the double support takes 0.128 s at the 1.28 s cycle)
PER_METRE_M = 0.1    # work per metre only for a walk this far along its path
LEG_SLOTS = [j.id - 1 for j in CPG_TARGET_JOINTS]   # the legs in the record's 20 servo slots

Point = tuple[float, float]


@dataclass
class Trace:
    """One window of a walk, cycle by cycle (world frame, m, rad, N, deg, us)."""

    t: list[float] = field(default_factory=list)
    targets: list[list[float]] = field(default_factory=list)   # 12 legs, CPG order
    loads: list[tuple[float, float]] = field(default_factory=list)
    gait_us: list[float] = field(default_factory=list)
    com: list[Point] = field(default_factory=list)
    cop: list[Point | None] = field(default_factory=list)
    soles: list[tuple[Point, Point]] = field(default_factory=list)
    yaw: list[float] = field(default_factory=list)
    height: list[float] = field(default_factory=list)
    pitch: list[float] = field(default_factory=list)
    work_j: float = 0.0          # Eq. 24, the motor's torque (drive and back-EMF)
    work_drive_j: float = 0.0    # the same with the P term's drive alone


class Meter:
    """A walk hook (harness.Hook) that records a Trace from `start_s` for `seconds` of the walk.

    ``attach`` (the walk's on_rig) starts the work integration, a MuJoCo control callback run at
    every physics timestep; ``detach`` must follow (a try/finally): the callback is global to
    the process."""

    def __init__(self, start_s: float, seconds: float) -> None:
        self.start_s, self.end_s = start_s, start_s + seconds
        self.trace = Trace()
        self._on = False
        self._model: Any = None

    def attach(self, rig: Rig) -> None:
        """Find the leg servos' joints and actuators in the rig's body; install the callback."""
        import mujoco
        body = rig.truth
        model, data = body.model, body.data
        self._data = data
        self._model = model
        self._dof = np.array([model.joint(j.name).dofadr[0] for j in CPG_TARGET_JOINTS])
        self._act = np.array([model.actuator(j.name).id for j in CPG_TARGET_JOINTS])
        self._soles = {model.geom(f"{p}foot_0").id for p in ("l_", "r_")}
        self._feet = [model.body(f"{p}foot").id for p in ("l_", "r_")]
        self._force = np.zeros(6)
        mujoco.set_mjcb_control(self._timestep)

    def detach(self) -> None:
        """Remove the callback (safe to call twice, or without attach)."""
        if self._model is not None:
            import mujoco
            mujoco.set_mjcb_control(None)
            self._model = None

    def _timestep(self, model: Any, data: Any) -> None:
        """The work of this physics timestep, while the window is open."""
        if not self._on or model is not self._model:
            return
        omega = data.qvel[self._dof]
        drive = data.actuator_force[self._act]
        dt = model.opt.timestep
        trace = self.trace
        trace.work_j += float(np.sum(np.abs((drive + data.qfrc_damper[self._dof]) * omega))) * dt
        trace.work_drive_j += float(np.sum(np.abs(drive * omega))) * dt

    def __call__(self, rig: Rig, t: float) -> bool:
        """After each cycle of the walk (t s since it started): record within the window."""
        self._on = self.start_s <= t < self.end_s - 1e-9
        if not self._on:
            return False
        record = rig.loop.ring.latest()
        if record is None:        # no cycle recorded yet: nothing to measure
            return False
        trace = self.trace
        trace.t.append(t)
        target = record["target"]
        trace.targets.append([float(target[s]) for s in LEG_SLOTS])
        load = record["load"]
        trace.loads.append((float(load[0]), float(load[1])))
        trace.gait_us.append(float(record["gait_us"]))
        com = self._data.subtree_com[0]
        trace.com.append((float(com[0]), float(com[1])))
        trace.cop.append(self._cop())
        trace.soles.append(self._sole_points())
        body = rig.truth
        trace.yaw.append(body.truth_yaw())
        trace.height.append(body.truth_torso_position()[2])
        trace.pitch.append(body.truth_roll_pitch()[1])
        return False

    def _cop(self) -> Point | None:
        """Where the floor pushes on the robot: the centre of pressure of every sole contact
        (the measured ZMP), world x, y; None when no sole touches."""
        import mujoco
        model, data, force = self._model, self._data, self._force
        total = moment_x = moment_y = 0.0
        for i in range(data.ncon):
            contact = data.contact[i]
            if contact.geom1 not in self._soles and contact.geom2 not in self._soles:
                continue
            mujoco.mj_contactForce(model, data, i, force)
            normal = abs(force[0] * contact.frame[2])     # its vertical part
            total += normal
            moment_x += normal * contact.pos[0]
            moment_y += normal * contact.pos[1]
        return (moment_x / total, moment_y / total) if total > 1e-6 else None

    def _sole_points(self) -> tuple[Point, Point]:
        """(left, right) sole points, under the ankles, world x, y."""
        data = self._data
        points = []
        for foot in self._feet:
            p = data.xpos[foot] - data.xmat[foot].reshape(3, 3)[:, 2] * ANKLE_TO_SOLE_M
            points.append((float(p[0]), float(p[1])))
        return points[0], points[1]


@dataclass(frozen=True, slots=True)
class Footstep:
    """One touchdown: when, which foot (0 left, 1 right), the sagittal step and the lateral
    foot placement against the other sole, the lateral step since the foot's last touchdown,
    the impact, the scuffs before it (m, N)."""

    t: float
    foot: int
    sagittal_m: float
    placement_m: float
    lateral_step_m: float
    impact_n: float
    scuffs: int


def _along(yaw: float, a: Point, b: Point) -> tuple[float, float]:
    """b - a in the frame of heading `yaw`: (ahead, to the left)."""
    dx, dy = b[0] - a[0], b[1] - a[1]
    c, s = math.cos(yaw), math.sin(yaw)
    return c * dx + s * dy, -s * dx + c * dy


def contacts(loads: list[float]) -> list[tuple[int, int]]:
    """A foot's spans above CONTACT_N as (first, past-last) cycle indices."""
    spans: list[tuple[int, int]] = []
    start = None
    for k, load in enumerate(loads + [0.0]):
        if load > CONTACT_N and start is None:
            start = k
        elif load <= CONTACT_N and start is not None:
            spans.append((start, k))
            start = None
    return spans


def stances(loads: list[float], dt: float) -> list[tuple[int, int]]:
    """A foot's stances as (first, past-last) cycle indices, from its loads: the spans above
    CONTACT_N, scuffs dropped, bounces joined (see the module docstring)."""
    spans = [(a, b) for a, b in contacts(loads) if (b - a) * dt >= SCUFF_S]
    joined: list[tuple[int, int]] = []
    for a, b in spans:
        if joined and (a - joined[-1][1]) * dt < LIFTED_S:
            joined[-1] = (joined[-1][0], b)
        else:
            joined.append((a, b))
    return joined


def footsteps(trace: Trace) -> list[Footstep]:
    """Every touchdown in the window (see the module docstring); a stance the window opens in
    is not one, but places the foot for the next one's lateral step."""
    out: list[Footstep] = []
    dt = trace.t[1] - trace.t[0] if len(trace.t) > 1 else 0.008
    impact_cycles = round(IMPACT_S / dt)
    for foot in (0, 1):
        loads = [pair[foot] for pair in trace.loads]
        last: Point | None = None
        lifted = 0                         # where the foot's last stance ended
        for a, b in stances(loads, dt):
            here, other = trace.soles[a][foot], trace.soles[a][1 - foot]
            if a > 0:
                yaw = trace.yaw[a]
                ahead, left = _along(yaw, other, here)
                side = _along(yaw, last, here)[1] if last is not None else 0.0
                out.append(Footstep(trace.t[a], foot, ahead, abs(left) / 2.0, abs(side),
                                    max(loads[lifted:a + impact_cycles]),
                                    len(contacts(loads[lifted:a]))))
            last, lifted = here, b
    return sorted(out, key=lambda s: s.t)


@dataclass(frozen=True, slots=True)
class Gait:
    """A window's figures (see the module docstring): the step cycle (the mean time between a
    foot's touchdowns), the footsteps, the speed along the path (the sagittal steps summed over
    the window's time: a curving walk's too), the work, the gait engine's CPU per cycle, the
    impacts and the COM path."""

    steps: int
    height_m: float
    pitch_deg: float
    touchdown_period_s: float
    duty_factor: float
    step_m: float
    largest_step_m: float
    placement_m: float
    lateral_step_m: float
    path_speed_m_s: float
    work_j: float
    work_drive_j: float
    work_j_per_m: float
    steps_timed: int
    gait_us_median: float
    gait_us_mean: float
    gait_us_std: float
    gait_us_p99: float
    impact_n: float
    impact_left_n: float
    impact_right_n: float
    impact_max_n: float
    scuffs_per_step: float
    com_back_mm_per_step: float
    com_sway_mm: float


def summarise(trace: Trace) -> Gait:
    """The figures of a recorded window."""
    steps = footsteps(trace)
    span = trace.t[-1] - trace.t[0] + (trace.t[1] - trace.t[0]) if len(trace.t) > 1 else 0.0
    by_foot = [[s.t for s in steps if s.foot == f] for f in (0, 1)]
    periods = [b - a for times in by_foot for a, b in zip(times, times[1:])]
    walked = sum(s.sagittal_m for s in steps)
    gait_us = trace.gait_us or [0.0]
    return Gait(
        steps=len(steps),
        height_m=statistics.fmean(trace.height) if trace.height else math.nan,
        pitch_deg=math.degrees(statistics.fmean(trace.pitch)) if trace.pitch else math.nan,
        touchdown_period_s=statistics.fmean(periods) if periods else math.nan,
        duty_factor=_duty(trace),
        step_m=statistics.fmean(s.sagittal_m for s in steps) if steps else math.nan,
        largest_step_m=max((s.sagittal_m for s in steps), default=math.nan),
        placement_m=statistics.fmean(s.placement_m for s in steps) if steps else math.nan,
        lateral_step_m=statistics.fmean(s.lateral_step_m for s in steps) if steps else math.nan,
        path_speed_m_s=walked / span if span else math.nan,
        work_j=trace.work_j,
        work_drive_j=trace.work_drive_j,
        work_j_per_m=trace.work_j / walked if walked >= PER_METRE_M else math.nan,
        steps_timed=len(trace.gait_us),
        gait_us_median=statistics.median(gait_us),
        gait_us_mean=statistics.fmean(gait_us),
        gait_us_std=statistics.pstdev(gait_us),
        gait_us_p99=float(np.percentile(gait_us, 99)),
        impact_n=statistics.fmean(s.impact_n for s in steps) if steps else math.nan,
        impact_left_n=_mean(s.impact_n for s in steps if s.foot == 0),
        impact_right_n=_mean(s.impact_n for s in steps if s.foot == 1),
        impact_max_n=max((s.impact_n for s in steps), default=math.nan),
        scuffs_per_step=statistics.fmean(s.scuffs for s in steps) if steps else math.nan,
        com_back_mm_per_step=1000.0 * _com_backward(trace) / max(len(steps), 1),
        com_sway_mm=1000.0 * _com_sway(trace),
    )


def _mean(values: Any) -> float:
    values = list(values)
    return statistics.fmean(values) if values else math.nan


def _duty(trace: Trace) -> float:
    """The share of the window the feet stand, on average over both (scuffs not counted)."""
    if len(trace.t) < 2:
        return math.nan
    dt = trace.t[1] - trace.t[0]
    standing = [sum(b - a for a, b in stances([pair[foot] for pair in trace.loads], dt))
                for foot in (0, 1)]
    return sum(standing) / (2.0 * len(trace.t))


def _com_backward(trace: Trace) -> float:
    """Metres the centre of mass moved against the heading, summed over the window."""
    back = 0.0
    for k in range(1, len(trace.com)):
        ahead, _ = _along(trace.yaw[k], trace.com[k - 1], trace.com[k])
        back += max(0.0, -ahead)
    return back


def _com_sway(trace: Trace) -> float:
    """The 5-95 % range of the centre of mass's offset across the heading from the soles'
    midpoint, m."""
    offsets = []
    for com, (left, right), yaw in zip(trace.com, trace.soles, trace.yaw):
        mid = ((left[0] + right[0]) / 2.0, (left[1] + right[1]) / 2.0)
        offsets.append(_along(yaw, mid, com)[1])
    if not offsets:
        return math.nan
    low, high = np.percentile(offsets, [5, 95])
    return float(high - low)
