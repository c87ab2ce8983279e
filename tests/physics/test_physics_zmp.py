"""The ZMP walker on the physics robot through the daemon as shipped (daemon.yaml gait.engine
zmp; darwind.experiments.rig.Rig): it stands as it plans, and walks forward, backward, sideways
and turning without falling, under the paper's matched conditions (docs/zmp.md). The default
suite walks a few seconds of each; the 20 s walks are marked slow (`pytest -m slow`)."""

from __future__ import annotations

import math

import pytest

pytest.importorskip("mujoco")

from darwind.experiments.compare_measure import Meter, summarise  # noqa: E402
from darwind.experiments.harness import Options, Walk, fallen, walk  # noqa: E402
from darwind.experiments.rig import Rig  # noqa: E402
from darwind.robot.kinematics import ANKLE_TO_SOLE_M  # noqa: E402
from darwind.telemetry.record import FAULT_BITS  # noqa: E402
from darwind.zmp import PARAMS  # noqa: E402

pytestmark = pytest.mark.physics

LEAD_S = 1.4    # the preview horizon and the weight shift before the first foot lifts
SHORT_S = 4.0   # stepping in the default suite: three step cycles
ZMP = Options(engine="zmp")


def test_the_default_posture_stands_as_planned() -> None:
    """Stood up by the daemon in the walker's posture: the trunk pitched the asked 7 deg within
    1 deg, the torso at body_height within 2 mm, the centre of mass over the soles' midpoint
    within 5 mm (what com_ahead_of_torso and com_below_torso claim, with the servos' give
    compensated)."""
    rig = Rig(engine="zmp")
    try:
        rig.standing()
        body = rig.truth
        _, pitch = body.truth_roll_pitch()
        _, _, z = body.truth_torso_position()
        assert math.degrees(pitch) == pytest.approx(PARAMS["body_pitch"].default, abs=1.0)
        assert z == pytest.approx(PARAMS["body_height"].default, abs=0.002)
        model, data = body.model, body.data
        soles = []
        for name in ("l_foot", "r_foot"):
            i = model.body(name).id
            soles.append(data.xpos[i] - data.xmat[i].reshape(3, 3)[:, 2] * ANKLE_TO_SOLE_M)
        mid = (soles[0] + soles[1]) / 2
        com = data.subtree_com[0]
        assert math.hypot(com[0] - mid[0], com[1] - mid[1]) < 0.005
        assert z - com[2] == pytest.approx(PARAMS["com_below_torso"].default, abs=0.005)
    finally:
        rig.close()


# command, and what a walk of it must show for `seconds` of stepping (metres forward, metres
# left, degrees turned): at least 70 % of the commanded distance, the other directions small.
WALKS = {
    "forward": ({}, lambda w, s: w.forward_m > 0.7 * 0.089 * s and abs(w.sideways_m) < 0.1),
    "backward": ({"vx": -0.05}, lambda w, s: w.forward_m < -0.7 * 0.05 * s
                 and abs(w.sideways_m) < 0.1),
    "sideways": ({"vx": 0.0, "vy": 0.03}, lambda w, s: w.sideways_m > 0.7 * 0.03 * s
                 and abs(w.forward_m) < 0.1),
    "sideways right": ({"vx": 0.0, "vy": -0.03}, lambda w, s: w.sideways_m < -0.7 * 0.03 * s
                       and abs(w.forward_m) < 0.1),
    "turning": ({"vx": 0.0, "vyaw": 15.0}, lambda w, s: _turned(w) > 0.7 * 15 * s),
    "turning right": ({"vx": 0.0, "vyaw": -15.0}, lambda w, s: _turned(w) < -0.7 * 15 * s),
    "forward, turning": ({"vyaw": 10.0}, lambda w, s: _turned(w) > 0.7 * 10 * s),
}


def _turned(w: Walk) -> float:
    return w.yaw_rate_deg_s * w.seconds


class Upright:
    """A walk hook: the smallest cosine of the trunk's tilt seen."""

    def __init__(self) -> None:
        self.least = 1.0

    def __call__(self, rig: Rig, t: float) -> bool:
        self.least = min(self.least, rig.truth.truth_upright())
        return False


def _walks(name: str, seconds: float) -> None:
    command, moved_as_asked = WALKS[name]
    upright = Upright()
    w = walk(ZMP, LEAD_S + seconds, command, hooks=[upright])
    assert w.fell_at_s is None and w.safe_at_s is None, f"{name}: {w.outcome()}"
    assert upright.least > 0.95                        # never tilted past 18 deg
    assert moved_as_asked(w, seconds), (name, w.forward_m, w.sideways_m, _turned(w))


@pytest.mark.parametrize("name", list(WALKS))
def test_the_zmp_walker_walks_through_the_daemon_without_falling(name: str) -> None:
    _walks(name, SHORT_S)


@pytest.mark.slow
@pytest.mark.parametrize("name", list(WALKS))
def test_the_zmp_walker_walks_20_s_through_the_daemon_without_falling(name: str) -> None:
    _walks(name, 20.0)


@pytest.mark.parametrize("engine", ["cpg", "zmp"])
def test_the_leg_work_measure_counts_walking_not_standing(engine: str) -> None:
    """Eq. 24's sum |tau * omega| dt over the leg servos, as the comparison measures it: 3 s of
    standing in the engine's posture costs a small fraction of 3 s of walking."""
    work = {}
    for walking in (False, True):
        meter = Meter(LEAD_S, 3.0)
        options = Options(preset="table3", engine=engine)
        try:
            if walking:
                w = walk(options, LEAD_S + 3.0, {} if engine == "zmp" else {"regulation": False},
                         hooks=[meter], on_rig=meter.attach)
            else:
                w = walk(options, LEAD_S + 3.0, {}, hooks=[meter], mode="idle",
                         on_rig=meter.attach)
        finally:
            meter.detach()
        assert w.fell_at_s is None
        work[walking] = meter.trace.work_j
    assert 0.0 < work[False] < 0.1 * work[True]


def test_the_measured_centre_of_pressure_is_under_the_resting_centre_of_mass() -> None:
    """The comparison's centre of pressure (Fig. 16's COP, from the floor contacts): at rest it
    is the centre of mass's ground projection (statics), and it sits on the stance sole in
    single support."""
    meter = Meter(0.0, 0.2)
    try:
        walk(ZMP, 0.2, {}, hooks=[meter], mode="idle", on_rig=meter.attach)
    finally:
        meter.detach()
    (cx, cy), cop = meter.trace.com[-1], meter.trace.cop[-1]
    assert cop is not None and math.hypot(cop[0] - cx, cop[1] - cy) < 0.002
    meter = Meter(0.0, LEAD_S + 2.0)
    try:
        walk(ZMP, LEAD_S + 2.0, {}, hooks=[meter], on_rig=meter.attach)
    finally:
        meter.detach()
    trace = meter.trace
    on_left = [(cop, soles[0]) for cop, soles, (left, right) in
               zip(trace.cop, trace.soles, trace.loads) if right == 0.0 and left > 20.0]
    assert on_left
    for (x, y), (lx, ly) in on_left:                  # on the left sole, not between feet
        assert math.hypot(x - lx, y - ly) < 0.06
    steps = summarise(trace)
    assert steps.steps >= 3 and steps.touchdown_period_s == pytest.approx(1.28, abs=0.05)


def test_a_pushed_over_zmp_walker_is_caught_by_the_daemons_fall_detector() -> None:
    """The fall detector and the safe state work with the ZMP walker: a shove that topples the
    walking robot puts the daemon in its safe state with the fall fault, the walker stopped."""
    rig = Rig(engine="zmp")
    try:
        rig.standing()
        loop = rig.loop
        loop.walk_start()
        rig.run(LEAD_S + 1.0)
        rig.truth.push((0.0, 40.0, 0.0), 0.25)          # 10 N s to the left
        rig.run(4.0, until=lambda: loop.mode == "safe")
        assert loop.mode == "safe" and loop.faults & FAULT_BITS["fall"]
        rig.run(1.0)
        assert fallen(rig), "the daemon went safe, and the robot did fall"
        assert not loop.gait.walking and loop.gait.name == "zmp"
    finally:
        rig.close()
