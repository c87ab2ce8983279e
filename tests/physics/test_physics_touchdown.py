"""Where the swing foot lands, link by link (darwind experiment touchdown, docs/experiments.md).

Phase regulation's early touchdown (a_adv) fires at every step of the regulated walk, and its
steps are less than half the open-loop ones. These tests hold the chain that explains it, each
link measured on its own:

1. the CPG's own targets, rigid: Table 1 puts the swing sole back on the stance sole's plane at
   phi ~ 0.8, before pi/2 (the knee yield extends the swing knee, the high-pass leads the bell);
   Table 2 hovers it under 1 mm above the plane through late swing;
2. the body at P 32: the swing sole rises 0.7 mm at mid-swing where the targets lift it 12 mm.
   The servos' measured positions account for it (their kinematics give the height ground truth
   measures, within 1 mm: no contact or foot geometry effect), and most of the loss is the stance
   leg's: its hip roll carries the rest of the body and gives way by that torque over the
   MX-28's P term;
3. with the sag taken away (servos 10 times stronger, same time constant: a diagnostic outside
   every stated range), the open-loop foot lands where the rigid targets put it, and regulation
   switched on acts as the paper describes: an early touchdown late in the swing, matched by
   the other foot's early unload, the legs kept in anti-phase. At P 32 the first touchdown comes
   as late, but the other foot stays loaded (no b_adv), the legs drift out of anti-phase and the
   touchdowns move down to the start of the a_adv window, where the walk stays.
"""

from __future__ import annotations

import math

import pytest

import darwind.sim.physics  # noqa: F401  (chooses MUJOCO_GL before mujoco is imported)

pytest.importorskip("mujoco")

from darwind.experiments.harness import Options  # noqa: E402
from darwind.experiments.swing_measure import (GROUPS, budget, rigid_curve,  # noqa: E402
                                               rigid_touchdown)
from darwind.experiments.touchdown import Plan, landing, stiffer  # noqa: E402
from darwind.sim.physics.model import ServoModel  # noqa: E402

pytestmark = pytest.mark.physics

PLAN = Plan(("table1",), 10.0, 4.0, 10.0)
OPTIONS = Options()


def _landing(preset: str, regulation: str, stiff: bool = False):
    curve = rigid_curve(preset)
    variant = stiffer(PLAN.stiff) if stiff else None
    row, samples = landing(PLAN, OPTIONS, preset, "stiff" if stiff else "P 32", variant,
                           regulation, curve)
    print(row)
    return row, samples


def test_the_cpg_targets_themselves_put_table1s_swing_foot_down_before_pi_over_2():
    table1 = rigid_curve("table1")
    touchdown = rigid_touchdown(table1)
    assert touchdown is not None and 0.7 < touchdown < 0.9          # 0.80
    without_yield = rigid_touchdown(rigid_curve("table1", A_yield=0.0))
    assert without_yield is not None and without_yield > touchdown + 0.1   # 0.97
    table2 = rigid_curve("table2")
    assert rigid_touchdown(table2) is None
    assert max(h for p, h in table2 if p > 1.0) < 0.001     # hovers 0.35-0.75 mm above


def test_at_p32_the_servos_sag_takes_the_swing_foots_clearance():
    row, samples = _landing("table1", "off")
    assert row.rigid_midswing_mm > 10.0                     # 12.4 mm asked
    assert row.midswing_mm < row.rigid_midswing_mm / 4      # 0.7 mm measured
    start, losses, measured, truth = budget(samples, -0.2, 0.2)
    assert abs(measured - truth) < 0.001     # the joints' positions explain the height
    stance = sum(loss for loss, (_, leg, _) in zip(losses, GROUPS) if leg == "stance")
    assert stance > 0.6 * (start - measured)                # the stance leg's sag: 9.2 of 11.3
    kp = ServoModel().stiffness_at_p32
    # the stance hip roll: its servo holds 80 % of gravity's torque (the sway's acceleration
    # the rest) and gives way by its torque over the P term
    assert 0.6 < row.stance_roll_torque_nm / row.stance_roll_gravity_nm < 1.1
    assert abs(-math.degrees(row.stance_roll_torque_nm / kp) - row.stance_roll_sag_deg) < 0.5


def test_without_the_sag_the_foot_lands_late_and_regulation_keeps_the_legs_in_anti_phase():
    rigid = rigid_touchdown(rigid_curve("table1"))
    assert rigid is not None
    stiff_off, _ = _landing("table1", "off", stiff=True)
    assert stiff_off.back_down_rad is not None and abs(stiff_off.back_down_rad - rigid) < 0.15
    stiff_on, _ = _landing("table1", "on at 4 s", stiff=True)
    assert stiff_on.a_adv_rad is not None and stiff_on.a_adv_rad > 0.6      # 0.85
    assert stiff_on.b_adv_per_step > 0.8 and stiff_on.phase_gap_rad < 0.1
    soft_on, _ = _landing("table1", "on at 4 s")
    first = [float(p) for p in soft_on.a_adv_first.split()]
    assert first[0] > 0.6 and max(first[-2:]) < 0.2      # 0.79, 0.39, 0.27, 0.13, 0.02, 0.02
    assert soft_on.b_adv_per_step < 0.1 and soft_on.phase_gap_rad > 0.4
    assert soft_on.step_length_cm < 0.8 * stiff_on.step_length_cm     # the short steps
