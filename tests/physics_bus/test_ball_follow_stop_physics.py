"""Ball following stops the walk without toppling the robot, at whatever step phase it stops.

The daemon as shipped on the physics robot in lockstep (darwind.experiments.rig), in ball_follow
mode, its vision mailbox fed as the vision process would: the ball ahead at the image centre
(follow), then low in the image (the head goes down to its lowest tilt: the ball is at the
feet, the walk stops). The moment the ball drops in the image moves through one step cycle in
16 steps. Ball following used to ramp A_compass to 0 before it stopped the walk, which left the
feet lifting at full height with the stride gone: on `darwind run --sim` the robot fell over
sideways 2 s after it reached the ball, and here 2 of these 16 stops did. Now the CPG's stop
ramps every amplitude together.
"""

from __future__ import annotations

import pytest

import darwind.sim.physics  # noqa: F401  (chooses MUJOCO_GL before mujoco is imported)

pytest.importorskip("mujoco")

from darwind.experiments.rig import Rig  # noqa: E402
from darwind.vision.observation import Detection, Observation, Status  # noqa: E402

pytestmark = pytest.mark.physics

FRAME_CYCLES = 4          # 30 frames/s against the loop's 125 Hz
STEP_PHASES = 16          # arrivals spread over one step cycle (0.96 s at Table 2)
FALLEN_UPRIGHT = 0.5
# The default run stops at two phases half a step apart, one on each foot; the other 14 of the
# sweep are `slow` tests (CI runs them; `pytest -m slow`).
DEFAULT_PHASES = (0, STEP_PHASES // 2)


def _ball(angle_y_deg: float, index: int) -> Observation:
    return Observation(0.0, Status.BALL,
                       Detection((160.0, 120.0), 10.0, 0.0, angle_y_deg, 300, 0.9), index)


@pytest.mark.parametrize("k", [k if k in DEFAULT_PHASES
                               else pytest.param(k, marks=pytest.mark.slow)
                               for k in range(STEP_PHASES)])
def test_arriving_at_the_ball_stops_the_walk_upright(k: int) -> None:
    rig = Rig("table2").standing()
    try:
        loop = rig.loop
        loop.set_mode("ball_follow")
        frames = [0]

        def camera(r: Rig, angle_y_deg: float) -> None:
            frames[0] += 1
            if frames[0] % FRAME_CYCLES == 0:
                r.daemon.vision.put(_ball(angle_y_deg, frames[0]))

        rig.run(3.0 + 0.06 * k, each=lambda r: camera(r, 0.0))     # following, walking
        assert loop.cpg.walking and not loop.follower.arrived
        low = [1.0]

        def at_the_feet(r: Rig) -> None:
            camera(r, -10.0)
            low[0] = min(low[0], r.truth.truth_upright())

        rig.run(8.0, each=at_the_feet)
        assert loop.follower.arrived and loop.cpg.stopped          # it stopped there
        assert low[0] > FALLEN_UPRIGHT and loop.mode == "ball_follow", loop.fault_text
    finally:
        rig.close()


# When SIGTERM comes, in seconds from the arrival (the ball dropping to the feet in the image):
# before it, while the robot still walks towards the ball; in the cycle that arrives (the CPG's
# stop has just begun); and half a step later, while the stop ramps the amplitudes down.
SIGTERM_FROM_ARRIVAL_S = {"walking": -1.0, "arriving": 0.0, "stopping": 0.5}


@pytest.mark.parametrize("when", list(SIGTERM_FROM_ARRIVAL_S))
def test_sigterm_near_the_ball_crouches_the_robot_upright(when: str) -> None:
    """A new user's session: `darwind run --sim`, `darwinctl mode ball_follow`, then Ctrl-C
    near the ball. Whatever the walk is doing then, the shutdown lets the CPG's stop finish,
    crouches the robot and returns; the robot does not fall on the way."""
    rig = Rig("table2").standing()
    try:
        loop = rig.loop
        loop.set_mode("ball_follow")
        frames = [0]
        low = [1.0]

        def camera(r: Rig, angle_y_deg: float) -> None:
            frames[0] += 1
            if frames[0] % FRAME_CYCLES == 0:
                r.daemon.vision.put(_ball(angle_y_deg, frames[0]))
            low[0] = min(low[0], r.truth.truth_upright())

        offset = SIGTERM_FROM_ARRIVAL_S[when]
        rig.run(3.0 + min(offset, 0.0), each=lambda r: camera(r, 0.0))   # following, walking
        assert loop.cpg.walking and not loop.follower.arrived
        if offset >= 0.0:        # the ball drops to the feet: arrived within the arrival frames
            rig.run(8.0, until=lambda: loop.follower.arrived, each=lambda r: camera(r, -10.0))
            assert loop.follower.arrived and not loop.cpg.stopped    # the stop has just begun
            rig.run(offset, each=lambda r: camera(r, -10.0))
        rig.daemon.request_stop("SIGTERM")
        answer = rig.run(10.0, each=lambda r: camera(r, -10.0))
        assert answer == "stopped" and loop.mode == "safe", loop.fault_text
        assert low[0] > FALLEN_UPRIGHT and not loop.faults, (low[0], loop.fault_text)
        crouch = rig.truth.truth_upright()
        assert crouch > 0.9                                          # crouched, upright
    finally:
        rig.close()
