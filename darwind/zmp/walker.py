"""The ZMP walker as a pure step function: footsteps, ZMP reference, preview-controlled COM, IK.

``ZmpWalker(params).step(dt, load_left, load_right)`` advances by one cycle and returns a
``ZmpStep``: the twelve leg joint targets (degrees, darwind.cpg.conventions order and signs, the
same as the CPG's), a phase per leg in the CPG's convention, and what the walker planned (centre
of mass, ZMP reference, the pendulum's ZMP, the feet). No I/O, no clock, no logging; the same
calls give the same outputs. Open loop, as the paper's: the foot loads are taken, for the common
gait interface, and not used.

One cycle, in order:

1. the pendulum (darwind.zmp.preview): the preview servo reads the ZMP reference over the next
   ``preview_horizon`` seconds from a ring of samples and moves the centre of mass one sample;
2. the reference (darwind.zmp.plan): one new sample at the horizon's end, from the planned
   pieces; when the plan runs out there, it adds the next piece from the command as it stands
   then, the footholds from darwind.zmp.footsteps, so a command takes effect one horizon later
   (the price of preview);
3. the feet: the stance foot stays, the swing foot follows its trajectory (below);
4. the torso: over the centre of mass (offset com_ahead_of_torso), at body_height, pitched
   body_pitch, heading the mean of the feet's headings;
5. the legs: each sole's pose in the torso frame through darwind.robot.kinematics' closed-form
   IK; each leg that carries weight aimed against its servos' give (below); then the joint
   table's limits: a target past a limit is held at it and named in ``ZmpStep.clamped``; a foot
   beyond the leg's reach gets the leg straightened towards it (kinematics.reach_leg) and sets
   ``ZmpStep.unreachable``. Nothing outside the limits is ever returned; and no target moves
   further in a cycle than an MX-28 turns at its no-load speed (55 rpm: 2.64 deg in 8 ms), so
   that a step in the servos' give (the weight leaving a foot that lifts before the pendulum's
   ZMP has reached the other) is followed as fast as a servo can, not asked faster.

The servos' give: an MX-28 is a spring (servo_compliance deg per N m). A leg on the floor
carries its share of the weight (all of it in single support; in double support shared by where
the pendulum's ZMP lies between the feet's ZMP points), pushing up at the pendulum's ZMP; the
leg's Jacobian transposed turns that into joint torques (kinematics.leg_static_torques), and
the targets get compliance x torque the other way, so the joints end where the plan wants them.

Swing foot: over the single support, s from 0 to 1, the foot travels with the quintic
10s^3 - 15s^4 + 6s^5 (no speed or acceleration at either end) and lifts (1 - cos 2 pi s) / 2 of
step_height, sole flat, its heading turning with the same quintic.

Phases for telemetry, as the CPG's (darwind.cpg.conventions): a leg's phase runs from -pi/2 at
lift-off through 0 at mid-swing to pi/2 at touchdown, then through the stance at a constant rate
to -pi/2 at the next lift-off; standing, the phases hold.

Formulation (why this one): Kajita et al.'s (2003) preview control of the cart-table model, as
the NAO walkers the paper's ZMP generator follows use it (Strom, Slavov and Chown 2009;
Czarnetzki, Kerner and Urbann 2009's is the same controller with an observer). It needs only the
footprints' future ZMP, which the planner knows, tracks it with zero steady error (the integral
term) and costs one dot product per axis per cycle once its gains are computed. The analytic
alternatives (piecewise-closed-form LIPM solutions per step, as UPennalizers' ZMP walk) are
cheaper still but fix the ZMP's shape per step and re-plan only at step boundaries; preview
control takes any reference, which is what a footstep planner that changes per step needs.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from math import cos, pi, sin

import numpy as np

from darwind.cpg.conventions import JOINTS, N_JOINTS, SIDES
from darwind.cpg.params import ParamError, Value, check_param, check_params
from darwind.robot.joints import leg_joint
from darwind.robot.kinematics import Unreachable, leg_static_torques, reach_leg
from darwind.settings.keys import Key
from darwind.ticker import CYCLE_S
from darwind.robot.facts import MX28_NO_LOAD_RAD_S, TOTAL_MASS_KG
from darwind.zmp.footsteps import LEFT, RIGHT, standing_feet
from darwind.zmp.params import PARAMS, STANDING_ONLY
from darwind.zmp.plan import WALK, Plan, midpoint
from darwind.zmp.preview import GRAVITY, PreviewGains, preview_gains

HALF_PI = 0.5 * pi
_STOP_SPEED_M_S = 0.005              # and slower than this, for `stopped`
_HIP_ROLL = JOINTS.index("hip_roll")
_WEIGHT_N = TOTAL_MASS_KG * GRAVITY  # what the legs carry

# The walk command in the CPG's terms (darwind.gait): compass and turn are the CPG's A_compass
# and A_turn, degrees. Speed: the paper's matched condition has the CPG at A_compass 11 walking
# 0.085 m/s (section 4.5, Table 3), and its Fig. 7 finds speed linear in A_compass. Turn: a
# stance of the CPG sweeps the hip yaw through 2 A_turn; the ZMP walker turns its leading foot
# by that much per step at the default 0.64 s step, 2 A / (2 x 0.64 s) = 1.56 A deg/s.
COMPASS_M_S_PER_DEG = 0.085 / 11.0
TURN_DEG_S_PER_DEG = 1.5625


@dataclass(slots=True)
class ZmpStep:
    """What one step produced. The walker reuses this object: copy what you keep."""

    time: float                 # walker time after the step, s
    targets: list[float]        # 12 joint targets, deg, in conventions.TARGET_NAMES order
    phases: list[float]         # [phi_L, phi_R], rad in [-pi, pi), the CPG's convention
    support: str                # "L", "R" (single support on that foot) or "both"
    com: list[float]            # planned centre of mass (x, y), m, floor frame
    zmp: list[float]            # the pendulum's ZMP (x, y), m
    zmp_ref: list[float]        # the planned ZMP (x, y), m
    feet: list[list[float]]     # per leg: sole point x, y, z (m) and heading (deg), floor frame
    clamped: tuple[str, ...]    # joints held at a limit this step (names from the joint table)
    unreachable: bool           # a foot was out of reach: its leg straightened towards it
    step_held: bool             # the step planned last was held to max_step_* (command too big)


def _quintic(s: float) -> float:
    return s * s * s * (10.0 + s * (-15.0 + 6.0 * s))


class ZmpWalker:
    """Footstep planner, ZMP preview control and leg IK, stepped once per cycle.

    A new walker stands with its feet foot_spacing apart under a torso at body_height, its
    centre of mass between the feet. start() plans a weight shift and steps from the command
    (vx, vy, vyaw); stop() plans a closing step and the shift back; ``stopped`` turns true once
    the plan has run out and the centre of mass rests between the feet.
    """

    name = "zmp"   # the engine's name in telemetry (darwind.gait)

    __slots__ = ("_values", "_dt", "_gains", "_buf", "_head", "_n", "_ref_now", "_state",
                 "_err", "_k", "_plan", "_feet", "_walking", "_out", "_touchdown", "_stance_s",
                 "_lo", "_hi", "_gd", "_offset", "_pendulum", "_ref_x", "_ref_y", "_posture",
                 "_slew_deg")

    def __init__(self, params: Mapping[str, Value] | None = None, dt: float = CYCLE_S) -> None:
        """A walker standing still, for cycles of dt seconds; params default to PARAMS."""
        if not dt > 0.0:
            raise ValueError(f"dt must be a positive number of seconds, not {dt!r}")
        self._values: dict[str, Value] = check_params(params or {}, PARAMS, owner="ZMP")
        self._dt = dt
        self._slew_deg = math.degrees(MX28_NO_LOAD_RAD_S) * dt
        names = [leg_joint(side, name) for side in SIDES for name in JOINTS]
        self._lo = [j.min_deg for j in names]
        self._hi = [j.max_deg for j in names]
        self._out = ZmpStep(0.0, [0.0] * (2 * N_JOINTS), [0.0, 0.0], "both", [0.0, 0.0],
                            [0.0, 0.0], [0.0, 0.0], [[0.0] * 4, [0.0] * 4], (), False, False)
        self._plan = Plan(self._values)
        self._build_gains()
        self.reset()

    # ---------------------------------------------------------------- parameters

    @property
    def specs(self) -> Mapping[str, Key]:
        """Every settable parameter of the walker (darwind.zmp.params.PARAMS)."""
        return PARAMS

    def get(self, name: str) -> Value:
        """The value of a parameter."""
        if name not in self._values:
            check_param(PARAMS, name, None, owner="ZMP")
        return self._values[name]

    def params(self) -> dict[str, Value]:
        """A copy of every parameter's value."""
        return dict(self._values)

    def set(self, name: str, value: Value) -> None:
        """Change a parameter, validated against its spec. Footstep and timing parameters act
        from the next planned step; the pendulum and posture (STANDING_ONLY) only while stopped."""
        value = check_param(PARAMS, name, value, owner="ZMP")
        if self._values[name] == value:
            return
        if name in STANDING_ONLY:
            if not self.stopped:
                raise ParamError(f"{name}: can change only while the ZMP walker stands "
                                 f"(stop the walk and wait until it has stopped)")
            before = self._values[name]
            self._values[name] = value
            try:
                self._build_gains()
                self.reset()
            except ParamError:
                self._values[name] = before
                self._build_gains()
                self.reset()
                raise
        else:
            self._values[name] = value
            self._cache_posture()

    def set_walk(self, compass: float, turn: float, lateral: float = 0.0) -> None:
        """The common walk command (darwind.gait): compass and turn in the CPG's degrees,
        mapped to vx and vyaw; lateral is vy in m/s. Out of range is refused, naming the
        command and what it maps to; nothing is changed then. (The speeds are rounded to 1e-9,
        so that walk_command's values given back land on the same speeds, the limits too.)"""
        speeds = {}
        for word, value, name, scale in (("compass", compass, "vx", COMPASS_M_S_PER_DEG),
                                         ("turn", turn, "vyaw", TURN_DEG_S_PER_DEG),
                                         ("lateral", lateral, "vy", 1.0)):
            try:
                speeds[name] = check_param(PARAMS, name, round(value * scale, 9), owner="ZMP")
            except (ParamError, TypeError) as exc:
                maps = f" (the ZMP walker's {name} = {scale:g} x {word})" if scale != 1.0 else ""
                raise ParamError(f"{word} {value!r}{maps}: {exc}") from None
        self._values.update(speeds)

    def walk_command(self) -> tuple[float, float, float]:
        """(compass, turn, lateral) of the command in force, in set_walk's units."""
        v = self._values
        return (float(v["vx"]) / COMPASS_M_S_PER_DEG, float(v["vyaw"]) / TURN_DEG_S_PER_DEG,
                float(v["vy"]))

    def _build_gains(self) -> None:
        """Preview gains and the reference ring for the current pendulum and dt."""
        v = self._values
        height = float(v["body_height"]) - float(v["com_below_torso"])
        if height <= 0.0:
            raise ParamError(f"body_height {v['body_height']} m minus com_below_torso "
                             f"{v['com_below_torso']} m leaves no pendulum; raise body_height")
        self._gains: PreviewGains = preview_gains(self._dt, height, float(v["preview_horizon"]))
        g = self._gains
        self._cache_posture()
        self._n = g.samples
        self._gd = g.gd
        self._buf = np.zeros((2, 2 * self._n))
        self._ref_x = [0.0] * self._n      # the same samples as plain floats, read one a cycle
        self._ref_y = [0.0] * self._n
        self._pendulum = (self._dt, self._dt * self._dt / 2.0, *(float(v) for v in g.b),
                          float(g.c[2]), g.gi, *(float(v) for v in g.gx))

    def _cache_posture(self) -> None:
        """The posture's numbers as floats for the cycle: body height, cos and sin of the pitch,
        the centre of mass ahead of the torso, the servos' compliance."""
        v = self._values
        pitch = math.radians(float(v["body_pitch"]))
        self._posture = (float(v["body_height"]), cos(pitch), sin(pitch),
                         float(v["com_ahead_of_torso"]), float(v["servo_compliance"]))

    # ---------------------------------------------------------------- walking state

    def reset(self) -> None:
        """Stand still between the feet, nothing planned, the phases at (-pi/2, pi/2)."""
        spacing = float(self._values["foot_spacing"])
        self._feet = list(standing_feet(spacing))
        self._plan.reset(self._feet)
        self._state = [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]   # per axis: c, c', c''
        self._err = [0.0, 0.0]
        self._buf[:] = 0.0
        self._ref_x[:] = self._ref_y[:] = [0.0] * self._n
        self._head = 0
        self._ref_now = (0.0, 0.0)
        self._k = 0
        self._walking = False
        self._touchdown = [-math.inf, 0.0]
        self._stance_s = sum(self._plan.timing())
        out = self._out
        out.time = 0.0
        out.phases[:] = [-HALF_PI, HALF_PI]
        out.clamped, out.unreachable, out.step_held = (), False, False
        self._offset = self._pose_targets(0.0, 0.0)
        out.targets[:] = self._offset
        self._report(0.0, 0.0, (0.0, 0.0))

    def start(self) -> None:
        """Start walking: the weight shift and the first steps enter the plan at once."""
        self._walking = True

    def stop(self) -> None:
        """Stop walking: after the steps already planned, a closing step and the shift back."""
        self._walking = False

    @property
    def walking(self) -> bool:
        """True from start() until stop()."""
        return self._walking

    @property
    def stopped(self) -> bool:
        """True when not walking, nothing is planned and the centre of mass rests between the
        feet (within stop_tolerance, slower than 5 mm/s)."""
        if self._walking or not self._plan.idle:
            return False
        mx, my = midpoint(self._feet)
        tol = float(self._values["stop_tolerance"])
        return (math.hypot(self._state[0][0] - mx, self._state[1][0] - my) <= tol
                and math.hypot(self._state[0][1], self._state[1][1]) <= _STOP_SPEED_M_S)

    @property
    def time(self) -> float:
        """Walker time: the cycles stepped since the last reset times dt, s."""
        return self._k * self._dt

    @property
    def phases(self) -> tuple[float, float]:
        """(phi_L, phi_R), rad in [-pi, pi), in the CPG's convention."""
        return self._out.phases[0], self._out.phases[1]

    @property
    def targets(self) -> list[float]:
        """A copy of the current 12 joint targets, deg."""
        return list(self._out.targets)

    def offset_posture(self) -> list[float]:
        """The 12 joint targets of the standing posture, where a stopped walker rests."""
        return list(self._offset)

    # ---------------------------------------------------------------- the step

    def step(self, dt: float, load_left: float = math.nan,
             load_right: float = math.nan) -> ZmpStep:
        """Advance one cycle of dt seconds (the dt the walker was built for); loads unused."""
        if abs(dt - self._dt) > 1e-9:
            raise ValueError(f"this ZMP walker was built for {self._dt} s cycles, not {dt!r}: "
                             f"its preview gains depend on the cycle; build one for {dt!r}")
        n, head = self._n, self._head
        window = self._buf[:, head:head + n]
        preview = (window @ self._gd).tolist()
        dt1, dt2, b0, b1, b2, c2, gi, gx0, gx1, gx2 = self._pendulum
        ref_now, err = self._ref_now, self._err
        for axis in (0, 1):
            x = self._state[axis]
            c, v, acc = x
            err[axis] += c + c2 * acc - ref_now[axis]
            u = -gi * err[axis] - gx0 * c - gx1 * v - gx2 * acc - preview[axis]
            x[0] = c + dt1 * v + dt2 * acc + b0 * u
            x[1] = v + dt1 * acc + b1 * u
            x[2] = acc + b2 * u
        self._ref_now = (self._ref_x[head], self._ref_y[head])
        self._k += 1
        t = self._k * dt
        rx, ry = self._plan.reference(t + n * dt, self._walking)
        buf = self._buf
        buf[0, head] = buf[0, head + n] = rx
        buf[1, head] = buf[1, head + n] = ry
        self._ref_x[head], self._ref_y[head] = rx, ry
        self._head = (head + 1) % n
        return self._move(t)

    def _move(self, t: float) -> ZmpStep:
        """Feet, torso and joints at time t."""
        steps, feet = self._plan.pieces, self._feet
        while steps and steps[0].t1 <= t:
            done = steps.popleft()
            if done.kind == WALK:
                feet[done.swing] = done.target  # type: ignore[assignment]
                self._touchdown[done.swing] = done.t_ss
        piece = steps[0] if steps and steps[0].t0 <= t else None
        out = self._out
        swing_pose = None
        support = "both"
        roll_boost = 0.0
        if piece is not None and piece.kind == WALK:
            step_time, double = self._plan.timing()
            self._stance_s = step_time + double
            if t < piece.t_ss:
                s = (t - piece.t0) / (piece.t_ss - piece.t0)
                f = _quintic(s)
                a, z = piece.start, piece.target
                dyaw = math.remainder(z.yaw - a.yaw, 2.0 * pi)  # type: ignore[union-attr]
                swing_pose = (a.x + (z.x - a.x) * f, a.y + (z.y - a.y) * f,  # type: ignore
                              piece.height * 0.5 * (1.0 - cos(2.0 * pi * s)),
                              a.yaw + dyaw * f)  # type: ignore[union-attr]
                support = SIDES[piece.stance]
                roll_boost = float(self._values["support_hip_roll"]) * sin(pi * s)
                out.phases[piece.swing] = -HALF_PI + pi * s
            else:                                       # landed: double support
                feet[piece.swing] = piece.target  # type: ignore[assignment]
                self._touchdown[piece.swing] = piece.t_ss
                out.phases[piece.swing] = self._stance_phase(piece.swing, t, piece.t_ss)
            landed = self._touchdown[piece.stance]
            if landed < piece.t0 - self._stance_s:     # the first step: stance since the shift
                landed = self._touchdown[piece.stance] = piece.t0 - double
            out.phases[piece.stance] = self._stance_phase(piece.stance, t, landed)
        cx, cy = self._state[0][0], self._state[1][0]
        c2 = self._pendulum[5]
        targets = self._legs(cx, cy, swing_pose, piece.swing if swing_pose and piece else -1,
                             cx + c2 * self._state[0][2], cy + c2 * self._state[1][2])
        if roll_boost:
            targets[N_JOINTS * piece.stance + _HIP_ROLL] += roll_boost  # type: ignore[union-attr]
        self._slew(targets)
        self._limit(targets)
        out.time = t
        out.support = support
        self._report(cx, cy, piece.zmp_at(t) if piece is not None
                     else midpoint(self._feet), swing_pose)
        return out

    def _stance_phase(self, leg: int, t: float, touchdown: float) -> float:
        f = (t - touchdown) / self._stance_s if touchdown > -math.inf else 1.0
        return HALF_PI + pi * min(f, 1.0) - (2.0 * pi if f >= 0.5 else 0.0)

    def _loads(self, swing_leg: int, zx: float, zy: float) -> tuple[tuple[float, float, float],
                                                                     tuple[float, float, float]]:
        """Per leg (share of the weight, centre of pressure x, y): in single support the stance
        foot carries all of it at the pendulum's ZMP; in double support the ZMP's place between
        the feet's ZMP points shares it, each foot pressing at its own point."""
        if swing_leg >= 0:
            stance = (1.0, zx, zy)
            none = (0.0, zx, zy)
            return (none, stance) if swing_leg == LEFT else (stance, none)
        ax, ay = self._plan.zmp_point(self._feet[LEFT], LEFT)
        bx, by = self._plan.zmp_point(self._feet[RIGHT], RIGHT)
        ux, uy = bx - ax, by - ay
        right = min(1.0, max(0.0, ((zx - ax) * ux + (zy - ay) * uy) / (ux * ux + uy * uy)))
        return (1.0 - right, ax, ay), (right, bx, by)

    def _legs(self, cx: float, cy: float, swing_pose: tuple[float, float, float, float] | None,
              swing_leg: int, zx: float, zy: float) -> list[float]:
        """The 12 joint targets with the torso over (cx, cy) and the feet where they are now,
        each loaded leg aimed against its servos' give under its share of the weight (the
        pendulum's ZMP at (zx, zy) says where the floor pushes)."""
        oz, cp, sp, ahead, compliance = self._posture
        poses = []
        for leg in (LEFT, RIGHT):
            if leg == swing_leg and swing_pose is not None:
                poses.append(swing_pose)
            else:
                f = self._feet[leg]
                poses.append((f.x, f.y, 0.0, f.yaw))
        yaw_l, yaw_r = poses[0][3], poses[1][3]
        yaw = yaw_l + 0.5 * math.remainder(yaw_r - yaw_l, 2.0 * pi)
        cyw, syw = cos(yaw), sin(yaw)
        ox, oy = cx - cyw * ahead, cy - syw * ahead
        result = list(self._out.targets)
        unreachable = False
        loads = self._loads(swing_leg, zx, zy)
        for leg in (LEFT, RIGHT):
            fx, fy, fz, fyaw = poses[leg]
            dx, dy, dz = fx - ox, fy - oy, fz - oz
            hx, hy = cyw * dx + syw * dy, -syw * dx + cyw * dy      # Rz(-yaw)
            px, pz = cp * hx - sp * dz, sp * hx + cp * dz            # Ry(-pitch)
            d = fyaw - yaw
            cd, sd = cos(d), sin(d)
            rot = ((cp * cd, -cp * sd, -sp), (sd, cd, 0.0), (sp * cd, -sp * sd, cp))
            try:
                angles, stretched = reach_leg(SIDES[leg], px, hy, pz, rot)
            except Unreachable:          # folded back: never planned; hold the leg
                unreachable = True
                continue
            unreachable |= stretched
            share, copx, copy = loads[leg]
            if share > 0.0 and compliance > 0.0:
                dx, dy = copx - ox, copy - oy
                hx, hy = cyw * dx + syw * dy, -syw * dx + cyw * dy
                weight = share * _WEIGHT_N
                tau = leg_static_torques(SIDES[leg], angles, (cp * hx + sp * oz, hy,
                                                              sp * hx - cp * oz),
                                         (-sp * weight, 0.0, cp * weight))
                angles = [a - compliance * t for a, t in zip(angles, tau)]  # type: ignore
            result[N_JOINTS * leg:N_JOINTS * (leg + 1)] = angles
        self._out.unreachable = unreachable
        return result

    def _pose_targets(self, cx: float, cy: float) -> list[float]:
        """Targets of the standing stance with the centre of mass at (cx, cy); refuses a
        posture the legs cannot take or one past a joint limit, naming it."""
        targets = self._legs(cx, cy, None, -1, cx, cy)
        if self._out.unreachable:
            raise ParamError(f"the legs cannot reach the standing posture at body_height "
                             f"{self._values['body_height']} m, body_pitch "
                             f"{self._values['body_pitch']} deg; lower body_height")
        self._limit(targets)
        if self._out.clamped:
            raise ParamError(f"the standing posture puts {', '.join(self._out.clamped)} past "
                             f"its limit; change body_height, body_pitch or foot_spacing")
        return targets

    def _slew(self, targets: list[float]) -> None:
        """Hold every target within an MX-28's no-load turn of this cycle from the last one."""
        most = self._slew_deg
        for i, (value, last) in enumerate(zip(targets, self._out.targets)):
            if value - last > most:
                targets[i] = last + most
            elif last - value > most:
                targets[i] = last - most

    def _limit(self, targets: list[float]) -> None:
        """Hold every target within its joint's limits, name the ones held, and publish them."""
        lo, hi = self._lo, self._hi
        clamped: tuple[str, ...] = ()
        for i, value in enumerate(targets):
            if value < lo[i] or value > hi[i]:
                targets[i] = lo[i] if value < lo[i] else hi[i]
                joint = leg_joint(SIDES[i // N_JOINTS], JOINTS[i % N_JOINTS])
                clamped += (joint.name,)
        self._out.clamped = clamped
        self._out.targets[:] = targets

    def _report(self, cx: float, cy: float, ref: tuple[float, float],
                swing_pose: tuple[float, float, float, float] | None = None) -> None:
        out = self._out
        out.com[0], out.com[1] = cx, cy
        c2 = self._pendulum[5]
        out.zmp[0] = cx + c2 * self._state[0][2]
        out.zmp[1] = cy + c2 * self._state[1][2]
        out.zmp_ref[0], out.zmp_ref[1] = ref
        out.step_held = self._plan.held
        for leg in (LEFT, RIGHT):
            f = self._feet[leg]
            pose = out.feet[leg]
            if swing_pose is not None and out.support == SIDES[1 - leg]:
                pose[0], pose[1], pose[2] = swing_pose[0], swing_pose[1], swing_pose[2]
                pose[3] = math.degrees(swing_pose[3])
            else:
                pose[0], pose[1], pose[2], pose[3] = f.x, f.y, 0.0, math.degrees(f.yaw)

