"""Motion files: the schema's errors, and the refusals before anything moves (joint limits over
the whole move, servo speed, links), each with file, line, motion, pose and joint."""

from __future__ import annotations

import pytest

from darwind.motion.library import MotionError, dump_motions, load_motions, shipped_paths

GOOD = """\
reach:
  doc: the right arm forward and back
  next: back
  poses:
    - play_s: 1.0
      joints: {r_shoulder_pitch: 0.0, r_elbow: 10.0}
    - play_s: 0.8
      pause_s: 0.2
      joints: {r_shoulder_pitch: 60.0}
back:
  poses:
    - play_s: 1.0
      joints: {r_shoulder_pitch: 0.0}
"""


def write(tmp_path, text, name="motions.yaml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def refusal(tmp_path, text) -> str:
    with pytest.raises(MotionError) as err:
        load_motions([write(tmp_path, text)])
    return str(err.value)


def test_a_good_file_loads_with_its_defaults(tmp_path):
    lib = load_motions([write(tmp_path, GOOD)])
    reach = lib.get("reach")
    assert [p.play_s for p in reach.poses] == [1.0, 0.8]
    assert reach.poses[1].pause_s == 0.2 and reach.poses[0].pause_s == 0.0
    assert (reach.accel_s, reach.repeat, reach.next, reach.exit) == (0.256, 1, "back", None)
    assert reach.poses[0].joints == {"r_shoulder_pitch": 0.0, "r_elbow": 10.0}
    with pytest.raises(KeyError, match="no motion 'wave'; known: back, reach"):
        lib.get("wave")


@pytest.mark.parametrize("change, expected", [
    (("play_s: 0.8", "play_s: 0"), "motions.yaml:7: reach.poses.1.play_s: 0 is out of range "
                                   "0.008 .. 60.0 s"),
    (("pause_s: 0.2", "pasue_s: 0.2"), "motions.yaml:8: reach.poses.1.pasue_s: unknown key "
                                       "'pasue_s'; did you mean 'pause_s'?"),
    (("r_elbow: 10.0", "r_elbw: 10.0"), "motions.yaml:6: reach.poses.0.joints.r_elbw: unknown "
                                        "key 'r_elbw'; did you mean 'r_elbow'?"),
    (("next: back", "next: Back Up"), "motions.yaml:3: reach.next: 'Back Up' is not a motion "
                                      "name"),
    (("back:\n", "Back:\n"), "motions.yaml:10: Back: 'Back' is not a motion name"),
])
def test_schema_errors_name_file_line_key_value_and_range(tmp_path, change, expected):
    assert expected in refusal(tmp_path, GOOD.replace(*change))


def test_a_pose_beyond_a_joint_limit_is_refused_with_motion_pose_and_joint(tmp_path):
    text = GOOD.replace("r_shoulder_pitch: 60.0", "r_elbow: 80.0")
    assert ("motions.yaml:9: reach.poses.1.joints.r_elbow: r_elbow at 80.0 deg "
            "is outside its safe range -94.7 .. 66.4 deg") in refusal(tmp_path, text)


def test_a_pose_too_fast_for_the_servos_is_refused_with_the_time_that_would_do(tmp_path):
    text = GOOD.replace("play_s: 0.8", "play_s: 0.16")       # 60 deg in 0.16 s
    message = refusal(tmp_path, text)
    assert "motions.yaml:7: reach.poses.1.play_s: r_shoulder_pitch would turn " \
           "at 750 deg/s, faster than the MX-28's 330 deg/s; play_s 0.36 s or more" in message
    fixed = GOOD.replace("play_s: 0.8", "play_s: 0.4")
    load_motions([write(tmp_path, fixed)])


def test_an_overshoot_between_keyframes_is_refused(tmp_path):
    # passing 62 deg at speed on the way to 64.5, with little time left: it overshoots past the
    # elbow's 66.4 deg limit although every keyframe is inside it
    text = """\
flick:
  accel_s: 0.3
  poses:
    - play_s: 0.6
      joints: {r_elbow: -60.0}
    - play_s: 0.6
      joints: {r_elbow: 62.0}
    - play_s: 0.6
      joints: {r_elbow: 64.5}
"""
    message = refusal(tmp_path, text)
    assert "motions.yaml:9: flick.poses.2.joints.r_elbow: r_elbow at " in message
    assert "deg on the way (it passes the pose before at speed) is outside its safe range " \
           "-94.7 .. 66.4 deg" in message
    slower = text.replace("    - play_s: 0.6\n      joints: {r_elbow: 62.0}",
                          "    - play_s: 0.8\n      pause_s: 0.1\n      joints: {r_elbow: 62.0}")
    load_motions([write(tmp_path, slower)])        # stopping at 62 first, it stays inside


def test_links_must_exist_and_the_first_pose_must_set_every_joint_moved(tmp_path):
    message = refusal(tmp_path, GOOD.replace("next: back", "next: bakc"))
    assert "motions.yaml:3: reach.next: links to 'bakc', which is not a motion here" in message
    text = GOOD.replace("      joints: {r_shoulder_pitch: 60.0}",
                        "      joints: {r_shoulder_pitch: 60.0, r_knee: 10.0}")
    assert "motions.yaml:6: reach.poses.0.joints.r_knee: the first pose must set every joint " \
           "the motion moves; r_knee is first set in pose 1" in refusal(tmp_path, text)


def test_a_linked_motion_that_moves_a_joint_nothing_set_is_refused(tmp_path):
    text = GOOD.replace("      joints: {r_shoulder_pitch: 0.0}\n",
                        "      joints: {r_shoulder_pitch: 0.0, l_knee: 10.0}\n")
    assert ("back.poses.0.joints.l_knee: moves l_knee from wherever it was"
            in refusal(tmp_path, text))


def test_speed_carried_through_a_link_is_checked(tmp_path):
    # each motion alone is fine; played one into the other, the arm passes 'a's last pose at
    # speed and 'b' then has too little time to go on to 100 deg
    text = """\
a:
  next: b
  poses:
    - play_s: 0.6
      joints: {r_shoulder_pitch: -60.0}
    - play_s: 0.6
      joints: {r_shoulder_pitch: 20.0}
b:
  poses:
    - play_s: 0.304
      joints: {r_shoulder_pitch: 100.0}
"""
    message = refusal(tmp_path, text)
    assert "b.poses.0.play_s: r_shoulder_pitch would turn at" in message
    assert "motions.yaml:10: b.poses.0.play_s" in message     # b's play_s
    assert "a.poses" not in message                           # a alone is fine


def test_a_loop_is_checked_to_its_end(tmp_path):
    text = """\
sway:
  next: sway
  exit: still
  poses:
    - play_s: 0.4
      joints: {head_pan: 20.0}
    - play_s: 0.4
      joints: {head_pan: -20.0}
still:
  poses:
    - play_s: 0.5
      joints: {head_pan: 0.0}
"""
    assert set(load_motions([write(tmp_path, text)])) == {"sway", "still"}


def test_a_later_file_changes_one_motion_key_by_key(tmp_path):
    base = write(tmp_path, GOOD, "a.yaml")
    over = write(tmp_path, "reach:\n  accel_s: 0.1\n  repeat: 2\n", "b.yaml")
    reach = load_motions([base, over]).get("reach")
    assert (reach.accel_s, reach.repeat, len(reach.poses)) == (0.1, 2, 2)
    assert "b.yaml:2: reach.accel_s: 0.0 is out of range" in str(
        pytest.raises(MotionError, load_motions,
                      [base, write(tmp_path, "reach:\n  accel_s: 0.0\n", "b.yaml")]).value)


def test_a_library_written_back_loads_to_the_same_motions(tmp_path):
    lib = load_motions([write(tmp_path, GOOD)])
    text = dump_motions(lib.motions, header="written by a test")
    assert text.startswith("# written by a test\n") and text.endswith("\n")
    again = load_motions([write(tmp_path, text, "again.yaml")])
    assert again.motions == lib.motions


def test_a_first_pose_beyond_a_limit_is_refused(tmp_path):
    text = GOOD.replace("r_elbow: 10.0", "r_elbow: 70.0")
    assert "motions.yaml:6: reach.poses.0.joints.r_elbow: r_elbow at 70.0 deg " \
           "is outside its safe range -94.7 .. 66.4 deg" in refusal(tmp_path, text)


def test_the_shipped_motions_load_and_pass_the_check():
    assert shipped_paths(), "darwind/motion/library/ holds the shipped motions"
    lib = load_motions()
    assert {"getup_front", "getup_back"} <= set(lib)
