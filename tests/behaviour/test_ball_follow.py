"""Ball following: the tilt/pan mappings, smoothing, stopping when lost, resuming when found,
the approach's floor and the arrival at the feet."""

from __future__ import annotations

import dataclasses

import pytest

from darwind.behaviour.ball_follow import BallFollower, FollowCommand
from darwind.config import load_config
from darwind.vision.observation import Detection, Observation, Status

DT = 0.008
FOLLOW = load_config().loop_config.ball_follow   # the daemon's: tilt 40 -> 12, -20 -> 0
BALL = Observation(0.0, Status.BALL, Detection((160.0, 120.0), 10.0, 0.0, 0.0, 300, 0.9))
NO_BALL = Observation(0.0, Status.NO_BALL)
LOST = Observation(0.0, Status.LOST, reason="camera unplugged")


def run(follower: BallFollower, seconds: float, pan: float, tilt: float,
        observation: Observation | None = BALL, every: int = 4) -> list[FollowCommand]:
    """Step for some seconds, with an observation every `every` cycles and None in between."""
    return [follower.step(observation if i % every == 0 else None, pan, tilt, DT)
            for i in range(int(seconds / DT))]


@pytest.mark.parametrize("tilt, compass", [(40.0, 12.0), (-20.0, 0.0), (10.0, 6.0), (60.0, 12.0),
                                           (-25.0, 0.0)])
def test_compass_from_tilt(tilt: float, compass: float) -> None:
    assert BallFollower(FOLLOW).targets(0.0, tilt)[0] == pytest.approx(compass)


@pytest.mark.parametrize("pan, turn", [(90.0, 15.0), (-90.0, -15.0), (45.0, 7.5), (0.0, 0.0),
                                       (120.0, 15.0)])
def test_turn_from_pan_left_is_positive(pan: float, turn: float) -> None:
    assert BallFollower(FOLLOW).targets(pan, 10.0)[1] == pytest.approx(turn)


def test_mapping_is_configurable() -> None:
    cfg = dataclasses.replace(FOLLOW, compass_horizon=8.0, tilt_horizon_deg=30.0,
                              tilt_feet_deg=-10.0, turn_full=10.0, pan_full_deg=60.0,
                              turn_max=5.0)
    follower = BallFollower(cfg)
    assert follower.targets(45.0, 10.0) == pytest.approx((4.0, 5.0))  # turn clamped from 7.5
    assert follower.targets(-60.0, 30.0) == pytest.approx((8.0, -5.0))  # clamped from -10


def test_no_walking_before_the_first_sighting() -> None:
    follower = BallFollower(FOLLOW)
    for command in run(follower, 1.0, 30.0, 30.0, NO_BALL):
        assert command == FollowCommand(0.0, 0.0, False, False)


def test_amplitudes_are_smoothed_and_rate_limited_towards_the_targets() -> None:
    cfg = FOLLOW
    follower = BallFollower(cfg)
    trace = run(follower, 4.0, 45.0, 40.0)
    assert all(c.walk and c.following for c in trace)
    compass = [c.a_compass for c in trace]
    turn = [c.a_turn for c in trace]
    assert compass[-1] == pytest.approx(12.0, abs=0.05) and turn[-1] == pytest.approx(7.5, abs=0.05)
    assert all(b >= a for a, b in zip(compass, compass[1:]))  # no overshoot, monotone
    assert max(b - a for a, b in zip(compass, compass[1:])) <= cfg.compass_rate_per_s * DT + 1e-9
    assert max(b - a for a, b in zip(turn, turn[1:])) <= cfg.turn_rate_per_s * DT + 1e-9
    assert compass[int(0.5 / DT)] < 6.0  # it takes time: not a jump


def test_stops_after_n_lost_frames_and_resumes_when_found() -> None:
    cfg = dataclasses.replace(FOLLOW, lost_frames=10)
    follower = BallFollower(cfg)
    run(follower, 3.0, -30.0, 30.0)
    for _ in range(10):  # up to N frames missing: keep following
        command = follower.step(NO_BALL, -30.0, 30.0, DT)
        assert command.following and command.a_compass > 9.0
    held = (command.a_compass, command.a_turn)
    command = follower.step(NO_BALL, -30.0, 30.0, DT)
    # the walk stops at once; the amplitudes stay as they were, for the CPG's stop to ramp
    # every one of them down together
    assert command == FollowCommand(*held, False, False)
    assert run(follower, 1.0, -30.0, 30.0, NO_BALL)[-1] == FollowCommand(*held, False, False)
    resumed = follower.step(BALL, -30.0, 30.0, DT)
    assert resumed.following and resumed.walk and resumed.a_turn < 0.0  # ball to the right


def test_camera_lost_stops_at_once_without_counting_frames() -> None:
    follower = BallFollower(dataclasses.replace(FOLLOW, lost_frames=10))
    run(follower, 2.0, 0.0, 40.0)
    command = follower.step(LOST, 0.0, 40.0, DT)
    assert not command.following
    assert run(follower, 1.0, 0.0, 40.0, None)[-1].walk is False


def test_silent_vision_stops_following() -> None:
    follower = BallFollower(dataclasses.replace(FOLLOW, max_silence_s=0.5))
    run(follower, 2.0, 0.0, 40.0)
    trace = run(follower, 0.4, 0.0, 40.0, None)
    assert trace[-1].following
    trace = run(follower, 0.2, 0.0, 40.0, None)
    assert not trace[-1].following


def test_bad_config_names_the_key() -> None:
    with pytest.raises(ValueError, match="tilt_horizon_deg and tilt_feet_deg"):
        dataclasses.replace(FOLLOW, tilt_horizon_deg=0.0, tilt_feet_deg=0.0)
    with pytest.raises(ValueError, match="ball_follow.turn_rate_per_s"):
        dataclasses.replace(FOLLOW, turn_rate_per_s=0.0)
    with pytest.raises(ValueError, match="ball_follow.lost_frames"):
        dataclasses.replace(FOLLOW, lost_frames=-1)
    with pytest.raises(ValueError, match="ball_follow.compass_min"):
        dataclasses.replace(FOLLOW, compass_min=13.0)
    with pytest.raises(ValueError, match="ball_follow.arrive_frames"):
        dataclasses.replace(FOLLOW, arrive_frames=0)


def _ball(angle_y_deg: float) -> Observation:
    """A frame with the ball `angle_y_deg` above (+) or below (-) the image centre."""
    return Observation(0.0, Status.BALL,
                       Detection((160.0, 120.0), 10.0, 0.0, angle_y_deg, 300, 0.9))


FEET = FOLLOW.tilt_feet_deg     # the head's lowest tilt


def test_the_approach_keeps_a_floor_of_a_compass_until_the_ball_is_at_the_feet() -> None:
    cfg = FOLLOW
    follower = BallFollower(cfg)
    trace = run(follower, 4.0, 0.0, FEET + 0.5, _ball(0.0))   # gaze near the feet, ball centred
    assert all(c.walk and not c.arrived for c in trace)
    assert trace[-1].a_compass == pytest.approx(cfg.compass_min, abs=0.05)
    assert follower.targets(0.0, FEET + 0.5)[0] < 0.2        # the mapping alone: a creep


def test_arrives_and_stops_once_the_ball_is_low_in_the_image_at_the_lowest_tilt() -> None:
    cfg = FOLLOW
    follower = BallFollower(cfg)
    run(follower, 3.0, 0.0, FEET, _ball(0.0))
    low = _ball(cfg.arrive_below_deg - 1.0)
    commands = [follower.step(low, 5.0, FEET, DT) for _ in range(cfg.arrive_frames)]
    assert not any(c.arrived for c in commands[:-1]) and commands[-1].arrived
    trace = run(follower, 1.0, 5.0, FEET, low)
    assert all(not c.walk and c.following and c.arrived for c in trace)   # stopped, at the ball
    assert trace[-1].a_compass == pytest.approx(commands[-1].a_compass)   # held for the CPG


@pytest.mark.parametrize("pan, tilt, angle_y", [
    (0.0, FEET + 3.0, -8.0),     # the head is not down yet: walk on, the tracker lowers it
    (45.0, FEET, -8.0),          # the ball far to the side: turn to it first
    (0.0, FEET, -2.0),           # at the lowest tilt but the ball not yet low in the image
])
def test_no_arrival_unless_head_down_ahead_and_the_ball_low(pan, tilt, angle_y) -> None:
    follower = BallFollower(FOLLOW)
    trace = run(follower, 2.0, pan, tilt, _ball(angle_y))
    assert all(c.walk and not c.arrived for c in trace)


def test_follows_again_once_the_ball_has_moved_away() -> None:
    cfg = FOLLOW
    follower = BallFollower(cfg)
    run(follower, 1.0, 0.0, FEET, _ball(-10.0))
    assert follower.arrived
    run(follower, 1.0, 0.0, FEET + cfg.depart_tilt_deg - 1.0, _ball(0.0))   # still close
    assert follower.arrived
    command = run(follower, 1.0, 0.0, FEET + cfg.depart_tilt_deg + 1.0, _ball(0.0))[-1]
    assert not command.arrived and command.walk and command.a_compass > cfg.compass_min / 2


def test_losing_the_ball_at_the_feet_forgets_the_arrival() -> None:
    cfg = dataclasses.replace(FOLLOW, lost_frames=10)
    follower = BallFollower(cfg)
    run(follower, 1.0, 0.0, FEET, _ball(-10.0))
    command = run(follower, 1.0, 0.0, FEET, NO_BALL, every=1)[-1]
    assert not (command.walk or command.following or command.arrived)


def test_the_daemon_config_sets_the_floor_the_arrival_and_the_feet_from_the_head(tmp_path) -> None:
    from darwind.config import load_config
    path = tmp_path / "local.yaml"
    path.write_text("head:\n  tilt_limits_deg: [-15.0, 40.0]\n"
                    "ball_follow:\n  compass_min: 3.0\n  arrive_below_deg: -8.0\n")
    cfg = load_config(path).loop_config.ball_follow
    assert (cfg.compass_min, cfg.arrive_below_deg, cfg.tilt_feet_deg) == (3.0, -8.0, -15.0)
    assert load_config().loop_config.ball_follow.tilt_feet_deg == FEET   # the stock head


def test_a_floor_outside_the_mapping_stops_the_daemon_before_anything_moves(tmp_path, capsys):
    from darwind.cli import main
    path = tmp_path / "local.yaml"
    path.write_text("ball_follow:\n  compass_min: 15.0\n")     # above compass_horizon 12
    assert main(["run", "--sim", "--kinematic", "--no-socket", "--config", str(path)]) == 2
    assert "ball_follow.compass_min" in capsys.readouterr().err
