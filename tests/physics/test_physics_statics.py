"""Statics first: where the offset posture must tip on a slope, and where the simulation tips.

For Table 1's and Table 2's offset postures, uphill (over the heels) and downhill (over the
toes), three slopes come out of darwind.sim.physics.statics: rigid (the CoM over the sole polygon
with the joints exactly at target), sagged (each joint deflected by its static torque over the
MX-28's P stiffness) and simulated (the MuJoCo body under slowly turning gravity). The tests
assert what makes the body trustworthy: the simulation tips where statics says (contact and
dynamics add less than 0.5 deg), and with the servos made rigid it tips where the CoM and the
soles alone say (the geometry is what the facts say). The gap between rigid and sagged is the
MX-28's real compliance at P 32, printed with the joints that cause it (pytest -s).
"""

from __future__ import annotations

import math

import pytest

import darwind.sim.physics  # noqa: F401  (chooses MUJOCO_GL before mujoco is imported)

mujoco = pytest.importorskip("mujoco")

import numpy as np  # noqa: E402

from darwind.cpg import Cpg, load_preset  # noqa: E402
from darwind.robot.joints import CPG_TARGET_JOINTS, JOINTS  # noqa: E402
from darwind.robot import facts as F  # noqa: E402
from darwind.sim.physics.body import PhysicsBody, standing_pose  # noqa: E402
from darwind.sim.physics.model import ServoModel  # noqa: E402
from darwind.sim.physics.ranges import Variant  # noqa: E402
from darwind.sim.physics.statics import Statics, simulated_tip_slope  # noqa: E402

pytestmark = pytest.mark.physics

AGREE_DEG = 0.5
RIGID = Variant(servo=ServoModel(stiffness_at_p32=ServoModel().stiffness_at_p32 * 100.0))
START_BELOW_DEG = 1.5      # the simulated tilt turns fast to this far below statics' answer


def _pose(preset: str) -> dict[str, float]:
    return standing_pose(Cpg.from_preset(preset))


@pytest.fixture(scope="module", params=["table1", "table2"])
def posture(request) -> tuple[str, dict[str, float]]:
    return request.param, _pose(request.param)


def test_the_simulated_robot_tips_where_statics_says(posture):
    """Sagged statics and the MuJoCo body agree within 0.5 deg, uphill and downhill."""
    preset, pose = posture
    statics = Statics(pose)
    tips = statics.tip_slopes()
    body = PhysicsBody(pose=pose)
    up = simulated_tip_slope(body, pose, +1, tips.sagged_up_deg - START_BELOW_DEG)
    down = simulated_tip_slope(body, pose, -1, tips.sagged_down_deg - START_BELOW_DEG)
    sag = {j.name: round(s, 2) for j, s in zip(JOINTS, tips.at_up_tip.sag_deg)
           if j.name.startswith("l_") and abs(s) > 0.2}
    print(f"\n{preset}: uphill rigid {tips.rigid_up_deg:.2f} sagged {tips.sagged_up_deg:.2f} "
          f"simulated {up:.2f} deg; downhill rigid {tips.rigid_down_deg:.2f} sagged "
          f"{tips.sagged_down_deg:.2f} simulated {down:.2f} deg; sag at the uphill tip {sag}")
    assert up == pytest.approx(tips.sagged_up_deg, abs=AGREE_DEG)
    assert down == pytest.approx(tips.sagged_down_deg, abs=AGREE_DEG)
    # what the real robot stood on (section 5.3: walked up 4 and down 2.5 deg) it stands on here
    assert tips.sagged_up_deg > 4.0 and tips.sagged_down_deg > 2.5


def test_with_rigid_servos_it_tips_where_the_com_and_the_soles_say(posture):
    """Servos 100x stiffer: statics' sag vanishes and the simulation tips at the rigid slope."""
    preset, pose = posture
    tips = Statics(pose, RIGID).tip_slopes()
    assert tips.sagged_up_deg == pytest.approx(tips.rigid_up_deg, abs=0.1)
    body = PhysicsBody(pose=pose, servo=RIGID.servo)
    up = simulated_tip_slope(body, pose, +1, tips.rigid_up_deg - START_BELOW_DEG)
    assert up == pytest.approx(tips.rigid_up_deg, abs=AGREE_DEG)


def test_the_rigid_tip_is_the_com_over_the_heel_edge():
    """On the flat, the rigid uphill tip is atan(CoM-to-heel / CoM height): the bisection under
    tilted gravity finds what the flat stance's geometry says."""
    statics = Statics(_pose("table1"))
    flat = statics.stance(0.0, rigid=True)
    expected = math.degrees(math.atan(flat.heel_margin_m / flat.com_height_m))
    # tilting gravity leaves the rigid posture and its CoM where they were
    assert statics.tip_slopes().rigid_up_deg == pytest.approx(expected, abs=0.05)


def test_static_torques_balance_the_whole_body():
    """The feet's reactions carry the weight exactly: the free joint needs no actuator."""
    statics = Statics(_pose("table2"))
    statics.stance(4.0)
    m, d = statics.model, statics.data
    # the free joint's row of gravity less the feet's reactions: what an actuator there would need
    reaction = -0.5 * float(sum(m.body_mass)) * m.opt.gravity
    residual = d.qfrc_bias.copy()
    jacp = np.zeros((3, m.nv))
    for point, prefix in zip(statics.reaction_points(), ("r_", "l_")):
        mujoco.mj_jac(m, d, jacp, None, point, m.body(f"{prefix}foot").id)
        residual -= jacp.T @ reaction
    assert np.max(np.abs(residual[:6])) < 1e-9


def test_the_sole_sits_under_the_ankle_as_published():
    """Webots' foot box is centred 1 mm behind the ankle axis; NUbots measured the DARwIn-OP's
    heel 45.1 mm behind and its toe 47.2 mm ahead of it: a sole within 2 mm of centred, so the
    heel is no closer to the ankle than the toes (no backward-tipping bias from the feet)."""
    half = F.SOLE.size[0] / 2.0
    heel, toe = half - F.SOLE.centre[0], half + F.SOLE.centre[0]
    assert abs(F.SOLE.centre[0]) <= 0.002
    assert heel >= 0.0451 and toe >= 0.0472


@pytest.mark.parametrize("preset, changes", [
    ("table1", {"A_compass": 8.0}),
    ("table1", {"A_compass": 8.0, "A_turn": 6.0}),
    ("table1", {"A_compass": 8.0, "A_turn": -6.0}),
    ("table2", {}),
    ("table2", {"A_compass": -9.0}),
    ("table2", {"A_compass": 14.0}),
])
def test_the_gaits_stay_inside_the_joint_limits(preset, changes):
    """The CPG's targets for the paper's gaits (forward, turning, backward) stay inside the
    joint table's limits, so no simulated joint runs into a stop the real one would not."""
    params = dict(load_preset(preset), regulation=False, **changes)
    cpg = Cpg(params)
    cpg.start()
    lo = np.array([j.min_deg for j in CPG_TARGET_JOINTS])
    hi = np.array([j.max_deg for j in CPG_TARGET_JOINTS])
    worst = np.inf
    for _ in range(round(6.0 / 0.008)):
        targets = np.array(cpg.step(0.008, 14.0, 14.0).targets)
        worst = min(worst, float(np.min(np.minimum(targets - lo, hi - targets))))
    assert worst > 2.0, f"a target comes within {worst:.1f} deg of its joint's limit"


def test_the_torso_com_is_the_cad_one():
    """The torso's CoM is the CAD value (HumaRobotics URDF), 19.3 mm behind and 38.7 mm below
    the shoulder axis, not Webots' unreachable (-50, -80) mm; it stays inside the torso."""
    assert F.TORSO.com == pytest.approx((-0.0193, 0.0, -0.0387))
    lows = [b.centre[i] - b.size[i] / 2 for b in F.TORSO.collision for i in (0, 2)]
    highs = [b.centre[i] + b.size[i] / 2 for b in F.TORSO.collision for i in (0, 2)]
    assert min(lows[0::2]) < F.TORSO.com[0] < max(highs[0::2])
    assert min(lows[1::2]) < F.TORSO.com[2] < max(highs[1::2])
