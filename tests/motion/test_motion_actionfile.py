"""ROBOTIS action files: files these tests write to Action.h's layout (with struct, not with
darwind's writer), imported, exported and imported again; corrupt and truncated files."""

from __future__ import annotations

import dataclasses
import struct

import pytest
import yaml

from darwind.cli import main
from darwind.motion import actionfile, robotis
from darwind.motion.actionfile import ActionFileError
from darwind.motion.library import load_motions
from darwind.motion.model import Motion, Pose
from darwind.robot.convert import ServoMap
from darwind.robot.joints import BY_ID, JOINTS

INVALID = 0x4000
STAND = {1: 1498, 2: 2518, 3: 1845, 4: 2248, 5: 2381, 6: 1712, 7: 2048, 8: 2048, 9: 2052,
         10: 2044, 11: 1637, 12: 2459, 13: 2653, 14: 1443, 15: 2389, 16: 1707, 17: 2057,
         18: 2039, 19: 2048, 20: 2161}     # ROBOTIS's walk-ready pose (page 9), raw words


def page_bytes(name: bytes, steps, *, repeat=1, schedule=0x0A, speed=32, accel=32, nxt=0,
               exit_=0, slopes=None) -> bytes:
    """One 512-byte page, laid out as Framework/include/Action.h's PAGE, checksum set."""
    header = bytearray(64)
    header[:len(name)] = name
    header[15], header[16], header[20] = repeat, schedule, len(steps)
    header[22], header[24], header[25], header[26] = speed, accel, nxt, exit_
    for i in range(21):
        header[32 + i] = (slopes or {}).get(i, 0x55)
    body = b""
    for words, pause, time in steps:
        positions = [INVALID] * 31
        for servo_id, word in words.items():
            positions[servo_id] = word
        body += struct.pack("<31HBB", *positions, pause, time)
    body += struct.pack("<31HBB", *[INVALID] * 31, 0, 0) * (7 - len(steps))
    page = bytearray(header + body)
    page[31] = (0xFF - sum(page)) & 0xFF
    return bytes(page)


def action_file(pages: dict[int, bytes]) -> bytes:
    """256 pages: the given ones, the rest as the framework's empty (all-zero page 0 too)."""
    empty = page_bytes(b"", [])
    return b"".join(pages.get(i, bytes(512) if i == 0 else empty) for i in range(256))


WAVE = page_bytes(b"wave hi", [({**STAND, 3: 2248, 5: 2048}, 0, 50),
                               ({3: 2548}, 25, 25),         # one joint; the rest hold
                               ({3: 2248}, 0, 25)],
                  speed=64, accel=16, nxt=7, exit_=9, slopes={3: 0x44, 5: 0x77})
BOW = page_bytes(b"bow", [({**STAND, 11: 1437, 12: 2659}, 0, 125)], repeat=2)
READY = page_bytes(b"walkready", [(STAND, 0, 125)])


@pytest.fixture
def stock(tmp_path):
    path = tmp_path / "motion_4096.bin"
    path.write_bytes(action_file({4: WAVE, 7: BOW, 9: READY}))
    return path


def imported(data: bytes, offsets=None) -> robotis.Imported:
    return robotis.import_pages(actionfile.parse(data, "motion_4096.bin"), "motion_4096.bin",
                                offsets)


def degrees(servo_id: int, word: int) -> float:
    j = BY_ID[servo_id]
    return (word - 2048) * j.direction * 360 / 4096


def test_pages_become_motions_field_by_field(stock):
    found = imported(stock.read_bytes())
    assert set(found.motions) == {"wave_hi", "bow", "walkready"}
    wave = found.motions["wave_hi"]
    assert (wave.page, wave.next, wave.exit) == (4, "bow", "walkready")
    assert wave.accel_s == pytest.approx(16 * 0.008)
    # speed 64: a step moves time*64/32 ticks of 8 ms and pauses pause*32/64 ticks
    assert [p.play_s for p in wave.poses] == pytest.approx([0.8, 0.4, 0.4])
    assert [p.pause_s for p in wave.poses] == pytest.approx([0.0, 0.096, 0.0])   # 800 // 64 = 12
    assert wave.stiffness == {"r_shoulder_roll": 64, "r_elbow": 8}     # slopes 0x44, 0x77
    assert set(wave.poses[1].joints) == {"r_shoulder_roll"}          # 0x4000: holds
    assert wave.poses[1].joints["r_shoulder_roll"] == pytest.approx(degrees(3, 2548), abs=5e-4)
    assert wave.poses[0].joints["l_hip_pitch"] == pytest.approx(degrees(12, 2459), abs=5e-4)
    assert found.motions["bow"].repeat == 2


def test_slope_sets_p_as_action_does():
    assert [robotis.slope_gain(s) for s in (0x33, 0x44, 0x55, 0x66, 0x77)] == [128, 64, 32, 16, 8]
    assert robotis.gain_slope(64) == 0x44 and robotis.gain_slope(40) is None


def test_with_offsets_the_servos_get_the_goals_robotis_sends(stock):
    offsets = {"r_shoulder_roll": 30, "l_hip_pitch": -25, "head_tilt": 12}
    pose = imported(stock.read_bytes(), offsets).motions["wave_hi"].poses[0]
    servo = ServoMap(JOINTS, offsets)
    servo.encode([pose.joints[j.name] for j in JOINTS])
    words = {**STAND, 3: 2248, 5: 2048}
    # MotionManager::Process writes word + offset; darwind's goal for the imported angle is it
    assert servo.goals == [words[j.id] + offsets.get(j.name, 0) for j in JOINTS]


def test_import_export_import_gives_the_same_motions(stock, tmp_path):
    first = imported(stock.read_bytes())
    pages, notes = robotis.export_motions(first.motions)
    assert notes == []
    again = imported(actionfile.write(pages))

    def essence(motions):
        return {name: dataclasses.replace(m, doc="") for name, m in motions.items()}
    assert essence(again.motions) == essence(first.motions)


def test_the_exported_file_is_laid_out_as_action_h_says(stock):
    pages, _ = robotis.export_motions(imported(stock.read_bytes()).motions)
    data = actionfile.write(pages)
    assert len(data) == 131072
    for i in range(256):
        assert sum(data[i * 512:(i + 1) * 512]) & 0xFF == 0xFF, i    # every page's checksum
    wave = data[4 * 512:5 * 512]
    assert wave[:8] == b"wave_hi\0"
    assert (wave[15], wave[16], wave[20], wave[24], wave[25], wave[26]) == (1, 0x0A, 3, 16, 7, 9)
    speed = wave[22]
    steps = [struct.unpack_from("<31HBB", wave, 64 + 64 * k) for k in range(3)]
    assert [max(1, s[32] * speed >> 5) for s in steps] == [100, 50, 50]     # ticks, as before
    assert [(s[31] << 5) // speed for s in steps] == [0, 12, 0]
    assert steps[1][3] == 2548 and steps[1][5] == INVALID and steps[0][0] == INVALID
    assert (wave[32 + 3], wave[32 + 5], wave[32 + 1]) == (0x44, 0x77, 0x55)


def test_a_corrupt_checksum_names_the_page_and_the_field(stock):
    data = bytearray(stock.read_bytes())
    data[7 * 512 + 64 + 2 * 11] ^= 0x10           # page 7, step 1, position[11]
    with pytest.raises(ActionFileError) as err:
        actionfile.parse(bytes(data), "motion_4096.bin")
    assert "page 7 'bow': checksum (byte 31) is 0x" in str(err.value)
    assert "not 0xff: the page is corrupt" in str(err.value)


def test_a_truncated_file_names_where_it_ends(stock):
    data = stock.read_bytes()[:4 * 512 + 64 + 64 + 2 * 17]    # cut inside page 4
    with pytest.raises(ActionFileError) as err:
        actionfile.parse(data, "motion_4096.bin")
    assert "truncated: 2210 bytes, an action file has 131072 (256 pages of 512); it ends in " \
           "page 4, at byte 162 of the page (step 2 position[17]), and pages 4 to 255 are " \
           "missing" in str(err.value)


@pytest.mark.parametrize("page, expected", [
    (page_bytes(b"old", [(STAND, 0, 100)], schedule=0),
     "page 5 'old': schedule (byte 16) is 0x00, a speed-based page"),
    (page_bytes(b"limp", [({**STAND, 9: 0x2000}, 0, 100)]),
     "page 5 'limp': step 1 position[9] (r_hip_roll) is 8192: the action editor's torque-off"),
    (page_bytes(b"soft", [(STAND, 0, 100)], slopes={13: 0x22}),
     "page 5 'soft': slope[13] (byte 45, r_knee) is 0x22: P gain 256, which CM730::SyncWrite "
     "truncates to 0"),
    (page_bytes(b"slow", [(STAND, 0, 100)], speed=0), "page 5 'slow': speed (byte 22) is 0"),
])
def test_pages_darwind_cannot_read_name_the_page_and_field(page, expected):
    with pytest.raises(ActionFileError) as err:
        imported(action_file({5: page}))
    assert expected in str(err.value)


def test_pages_beyond_the_joint_limits_or_too_fast_are_skipped_and_named():
    deep = page_bytes(b"deep", [(STAND, 0, 100), ({**STAND, 13: 3533}, 0, 100)])  # knee 130.5
    fast = page_bytes(b"fast", [(STAND, 0, 100), ({**STAND, 1: 2298}, 0, 20)])   # 70 deg in .16 s
    links = page_bytes(b"then", [(STAND, 0, 100)], nxt=5)
    found = imported(action_file({5: deep, 6: fast, 8: links}))
    assert found.motions == {}
    assert "page 5 (deep), step 2: r_knee at 130.5 deg is outside its safe range -0.8 .. 128.7 " \
           "deg" in found.skipped
    assert any(s.startswith("page 6 (fast), step 2: r_shoulder_pitch would turn at") for s in
               found.skipped)
    assert "page 8 (then): links to deep, skipped" in found.skipped


def test_a_long_motion_exports_as_a_chain_of_pages():
    poses = tuple(Pose(play_s=0.4, joints={"head_pan": 10.0 * (k % 2)}) for k in range(9))
    long = Motion(poses=poses, name="nod", next="rest")
    rest = Motion(poses=(Pose(play_s=0.5, joints={"head_pan": 0.0}),), name="rest", page=20)
    pages, _ = robotis.export_motions({"nod": long, "rest": rest})
    first, second = pages[1], pages[2]
    assert (first.stepnum, first.next, second.stepnum, second.next) == (7, 2, 2, 20)
    assert pages[20].stepnum == 1


def test_motions_a_page_cannot_hold_are_refused_by_name():
    pose = Pose(play_s=0.4, joints={"head_pan": 0.0})
    odd = Motion(poses=(pose,), name="odd", stiffness={"r_knee": 40})
    twice = Motion(poses=(pose,), name="twice", page=3)
    again = Motion(poses=(pose,), name="again", page=3)
    with pytest.raises(ActionFileError) as err:
        robotis.export_motions({"odd": odd, "twice": twice, "again": again})
    assert "odd, poses 0..0: r_knee stiffness 40 cannot be written: a page's slope gives " \
           "P = 128, 64, 32, 16, 8" in str(err.value)
    assert "again: page 3 is also twice's" in str(err.value)


def test_the_command_line_round_trip(stock, tmp_path, capsys):
    out = tmp_path / "motions.yaml"
    assert main(["motion", "import", str(stock), "-o", str(out)]) == 0
    assert "imported 3 pages" in capsys.readouterr().err
    text = out.read_text()
    assert text.endswith("\n") and yaml.safe_load(text)["wave_hi"]["page"] == 4
    assert set(load_motions([out])) == {"wave_hi", "bow", "walkready"}
    binary = tmp_path / "out.bin"
    assert main(["motion", "export", str(out), "-o", str(binary)]) == 0
    assert main(["motion", "import", str(binary)]) == 0
    printed = yaml.safe_load(capsys.readouterr().out)
    assert printed["wave_hi"]["poses"] == yaml.safe_load(text)["wave_hi"]["poses"]


def test_export_onto_a_base_keeps_its_other_pages(stock, tmp_path):
    mine = tmp_path / "mine.yaml"
    mine.write_text("mine:\n  page: 9\n  poses:\n"
                    "    - play_s: 1.0\n      joints: {head_pan: 20.0}\n")
    binary = tmp_path / "out.bin"
    assert main(["motion", "export", str(mine), "--base", str(stock), "-o", str(binary)]) == 0
    found = imported(binary.read_bytes())
    assert set(found.motions) == {"wave_hi", "bow", "mine"}     # page 9 replaced, 4 and 7 kept


def test_command_line_errors_are_one_line_each(stock, tmp_path, capsys):
    assert main(["motion", "import", str(tmp_path / "none.bin")]) == 1
    assert "cannot read" in capsys.readouterr().err
    short = tmp_path / "short.bin"
    short.write_bytes(stock.read_bytes()[:1000])
    assert main(["motion", "import", str(short)]) == 1
    assert "truncated: 1000 bytes" in capsys.readouterr().err
