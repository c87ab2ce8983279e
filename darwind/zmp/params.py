"""The ZMP walker's parameters: one table of names, units, ranges and meanings, as the CPG's.

``PARAMS`` is what a caller's values are validated against (darwind.settings.keys.Key, the
same record and checks as the CPG's, so the command socket can treat both engines alike).
Parameters marked in ``STANDING_ONLY`` shape the pendulum, the preview gains or the posture
the robot stands in; they are refused while the walker walks and take effect at once when it
stands (the gains are recomputed then, never in a walking cycle). The others take effect at the
next planned footstep, so a change never moves a foot that is already on its way.

Defaults are the paper's matched conditions (section 4.5, Table 3) where it gives them, checked
against this body (darwind/sim/physics), and otherwise chosen as said next to each:

cycle_period = 1.28 s, duty_factor = 0.6
    The paper's step period and duty factor: each foot on the ground 60 % of a 1.28 s cycle, so
    a step (one foot's swing and the double support after it) takes 0.64 s, the swing 0.512 s
    and each double support 0.128 s.
vx = 0.089 m/s
    Steps of 0.057 m, the paper's matched sagittal step, at 0.64 s per step.
foot_spacing = 0.064 m
    The paper's lateral foot placement, 0.032 m either side of the midline (the hips are 0.074
    m apart, so the legs stand angled 1.5 deg inward as the CPG's Table 3 offsets put them).
body_height = 0.29 m, body_pitch = 7 deg
    The paper's matched posture, read as the torso frame's origin above the floor (the only
    reading the leg allows: straight legs put it at 0.342 m). It bends the knees to 86 deg.
com_below_torso = 0.1005 m, com_ahead_of_torso = -0.017 m
    Where the whole robot's centre of mass sits relative to the torso frame in that posture,
    from the physics model's masses (tests/physics/test_physics_zmp.py checks that the robot
    then stands with its centre of mass within 5 mm of the soles' midpoint); the pendulum's
    height is body_height - com_below_torso, 0.1895 m.
preview_horizon = 1.0 s
    For that pendulum the preview gains fall below 1 % of the first within 0.76 s and below
    0.1 % within 1.07 s; 1.0 s keeps what matters. A command takes effect one horizon later.
servo_compliance = 4.36 deg/(N m)
    1 / (13.1 N m/rad): the physics model's MX-28 at P = 32 (darwind.sim.physics.model, from
    Rhoban's BAM measurement of the MX firmware's P term; measure yours). Standing, the knees alone
    carry 0.7 N m each and would sag 3.1 deg; in single support about twice that. Without this the
    physics robot stood 6 deg less pitched than asked with its centre of mass 13 mm behind the
    soles' midpoint, and its swing feet met the floor early (docs/zmp.md).
support_hip_roll = 0 deg
    ROBOTIS's Walking module adds a fixed hip roll to the stance leg against the hip's sag (its
    "pelvis offset"); here the compliance feedforward does that job, so it is 0 by default,
    kept for a body whose hips give more than the model says.
"""

from __future__ import annotations

from collections.abc import Mapping

from darwind.settings.keys import Key

_SPECS: tuple[Key, ...] = (
    # the command
    Key("vx", float, -0.08, 0.14, "m/s", 0.089,
        "forward speed (+ forward); each step advances vx * step time"),
    Key("vy", float, -0.08, 0.08, "m/s", 0.0,
        "sideways speed (+ to the left); the leading foot steps out, the other closes"),
    Key("vyaw", float, -40.0, 40.0, "deg/s", 0.0, "turning rate (+ turns left)"),
    # timing
    Key("cycle_period", float, 0.6, 3.0, "s", 1.28,
        "one step cycle, a left and a right step (the paper's step period)"),
    Key("duty_factor", float, 0.5, 0.9, "fraction", 0.6,
        "share of the cycle each foot is on the ground; the excess over 0.5 is double "
        "support"),
    Key("start_shift", float, 0.1, 2.0, "s", 0.4,
        "time to move the weight onto the first stance foot, and back between the feet "
        "at the end"),
    # footsteps
    Key("foot_spacing", float, 0.05, 0.12, "m", 0.064, "lateral distance between the ankles"),
    Key("step_height", float, 0.0, 0.06, "m", 0.03, "swing foot clearance at mid-swing"),
    Key("max_step_x", float, 0.0, 0.1, "m", 0.08,
        "longest step forward or back; a faster vx is held to it (and reported)"),
    Key("max_step_y", float, 0.0, 0.06, "m", 0.04,
        "widest sideways step of the leading foot beyond foot_spacing"),
    Key("max_step_yaw", float, 0.0, 30.0, "deg", 20.0,
        "largest turn of the leading foot in one step"),
    Key("zmp_offset_x", float, -0.03, 0.03, "m", 0.0,
        "planned ZMP ahead of the ankle, in the stance foot's frame"),
    Key("zmp_offset_y", float, -0.02, 0.03, "m", 0.0,
        "planned ZMP outward of the ankle, in the stance foot's frame"),
    # posture and pendulum
    Key("body_height", float, 0.22, 0.335, "m", 0.29,
        "torso frame origin above the floor (the legs' crouch)"),
    Key("body_pitch", float, -5.0, 20.0, "deg", 7.0, "forward pitch of the torso"),
    Key("com_below_torso", float, 0.0, 0.2, "m", 0.1005,
        "centre of mass below the torso origin; the pendulum is body_height minus this"),
    Key("com_ahead_of_torso", float, -0.06, 0.06, "m", -0.017,
        "centre of mass ahead of the torso origin (negative: behind it)"),
    Key("preview_horizon", float, 0.3, 2.0, "s", 1.0,
        "how far ahead the preview controller reads the planned ZMP"),
    Key("support_hip_roll", float, 0.0, 10.0, "deg", 0.0,
        "extra abduction of the stance hip in single support, for the servos' give"),
    Key("servo_compliance", float, 0.0, 20.0, "deg/(N m)", 4.36,
        "how far a servo gives per N m of load; the stance legs aim that much against "
        "their share of the weight (0: off)"),
    Key("stop_tolerance", float, 0.0005, 0.02, "m", 0.002,
        "stopped once the centre of mass is this close to the feet's midpoint"),
)

PARAMS: Mapping[str, Key] = {spec.name: spec for spec in _SPECS}
"""Every parameter of the ZMP walker, by name."""

STANDING_ONLY = frozenset({"body_height", "body_pitch", "com_below_torso", "com_ahead_of_torso",
                           "preview_horizon", "foot_spacing"})
"""Parameters refused while walking: they change the pendulum, the gains or the stance the
robot stands in (foot_spacing: the standing feet)."""
