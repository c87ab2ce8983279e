"""Motion primitives as data: the default six against docs/cpg.md's table, and YAML that adds
one."""

from __future__ import annotations

import math
from importlib import resources

import pytest
from cpg_helpers import DT, open_loop, run
from hypothesis import given, settings
from hypothesis import strategies as st

from darwind.cpg import PARAMS, Cpg, ParamError, PrimitiveSet, load_primitives
from darwind.cpg.conventions import JOINTS, target_index
from darwind.cpg.primitives import bell, parse_angle

DEFAULT = load_primitives()
DEFAULT_TEXT = resources.files("darwind.cpg").joinpath("primitives.yaml").read_text("utf-8")


def b(x: float) -> float:
    """The flexion bell, sigma = pi/6."""
    return bell(x, math.pi / 6)


# docs/cpg.md "The primitives", as profiles, in our joint space (conventions.py): the
# turning sign makes + A_turn turn left, pelvis rotation is + on the left leg and - on the right.
DESIGN_TABLE = {
    "balancing": lambda p, A, s: {"hip_roll": A["A_balancing"] * math.cos(p),
                                  "ankle_roll": -A["A_balancing"] * math.cos(p)},
    "flexion": lambda p, A, s: {"hip_pitch": -A["A_hip"] * b(p), "knee": A["A_knee"] * b(p),
                                "ankle_pitch": (A["A_knee"] - A["A_hip"]) * b(p)},
    "compass": lambda p, A, s: {"hip_pitch": A["A_compass"] * math.cos(p + math.pi / 2),
                                "ankle_pitch": A["A_compass"] * math.cos(p + math.pi / 2)},
    "turning": lambda p, A, s: {"hip_yaw": -A["A_turn"] * math.cos(p + math.pi / 2)},
    "knee_yield": lambda p, A, s: {"hip_pitch": -A["A_yield"] * math.cos(p + math.pi),
                                   "knee": 2 * A["A_yield"] * math.cos(p + math.pi),
                                   "ankle_pitch": A["A_yield"] * math.cos(p + math.pi)},
    "pelvis_rotation": lambda p, A, s: {
        "hip_yaw": (1 if s == "L" else -1) * A["A_rotation"] * math.cos(p + math.pi / 2)},
}
AMPLITUDES = [n for n in PARAMS if n.startswith("A_")]
amplitude_values = st.fixed_dictionaries(
    {n: st.floats(PARAMS[n].min, PARAMS[n].max) for n in AMPLITUDES})


def total(phase: float, side: str, amplitudes: dict) -> dict[str, float]:
    """All default primitives' profiles summed per joint of one leg."""
    sums = dict.fromkeys(JOINTS, 0.0)
    for primitive in DEFAULT.enabled:
        for joint, value in primitive.profile(phase, side, amplitudes).items():
            sums[joint] += value
    return sums


def test_the_default_set_is_the_papers_six() -> None:
    assert DEFAULT.names == ("balancing", "flexion", "compass", "turning", "knee_yield",
                             "pelvis_rotation")
    assert DEFAULT.enabled == DEFAULT.primitives


@settings(max_examples=80, deadline=None)
@given(st.floats(-math.pi, math.pi), amplitude_values, st.sampled_from(["L", "R"]))
def test_default_primitives_are_designs_table(phase: float, amplitudes: dict, side: str) -> None:
    for name, expected in DESIGN_TABLE.items():
        got = DEFAULT.get(name).profile(phase, side, amplitudes)
        want = expected(phase, amplitudes, side)
        assert set(got) == set(want), name
        for joint in want:
            assert got[joint] == pytest.approx(want[joint], abs=1e-9), (name, joint)


@settings(max_examples=80, deadline=None)
@given(st.floats(-math.pi, math.pi), amplitude_values, st.sampled_from(["L", "R"]))
def test_soles_stay_parallel_to_the_pelvis(phase: float, amplitudes: dict, side: str) -> None:
    # ankle_pitch takes +(hip_pitch + knee) and ankle_roll takes -hip_roll of every primitive
    p = total(phase, side, amplitudes)
    assert p["ankle_pitch"] == pytest.approx(p["hip_pitch"] + p["knee"], abs=1e-9)
    assert p["ankle_roll"] == pytest.approx(-p["hip_roll"], abs=1e-9)


def slope(phase: float, side: str, joint: str, amplitudes: dict) -> float:
    """d(summed profile)/d(phase) of one joint, by central difference."""
    h = 1e-6
    return (total(phase + h, side, amplitudes)[joint]
            - total(phase - h, side, amplitudes)[joint]) / (2 * h)


def only(name: str, value: float) -> dict[str, float]:
    """Amplitudes with only name at value."""
    return {**dict.fromkeys(AMPLITUDES, 0.0), name: value}


def test_balancing_puts_the_body_over_the_stance_foot() -> None:
    # phi_L = 0: left mid-swing, right (phi = pi) standing. Left hip abducted, right adducted:
    # both legs lean their tops to the right, the pelvis is over the right foot.
    amplitudes = only("A_balancing", 10.0)
    assert total(0.0, "L", amplitudes)["hip_roll"] == pytest.approx(10.0)
    assert total(math.pi, "R", amplitudes)["hip_roll"] == pytest.approx(-10.0)


def test_positive_turning_turns_the_pelvis_left_during_stance() -> None:
    # In stance (phi = pi) hip yaw falls: the planted foot turns clockwise relative to the
    # pelvis, so the pelvis turns counter-clockwise, i.e. left (+ yaw is toes to the left).
    amplitudes = only("A_turn", 5.0)
    for side in ("L", "R"):
        assert slope(math.pi, side, "hip_yaw", amplitudes) == pytest.approx(-5.0, abs=1e-6)


def test_pelvis_rotation_moves_the_stance_hip_forward_and_keeps_the_swing_foot_straight() -> None:
    amplitudes = only("A_rotation", 10.0)
    for phase in (-1.0, 0.0, 0.7):  # the left leg swings, the right (phase + pi) stands
        stance = slope(phase + math.pi, "R", "hip_yaw", amplitudes)
        assert stance < 0.0  # pelvis turns counter-clockwise: the right (stance) hip forward
        # the swing foot's heading, pelvis yaw (-stance hip yaw) + swing hip yaw, is constant
        assert slope(phase, "L", "hip_yaw", amplitudes) - stance == pytest.approx(0.0, abs=1e-6)


TOE_OFF = """
amplitudes:
  A_toe: {min: -10, max: 10, default: 4, description: "push off with the toes at lift-off"}
primitives:
  toe_off:
    shape: bell
    amplitude: A_toe
    psi: pi/2
    sigma: pi/8
    joints: {ankle_pitch: -1}
"""


def steady_cycle(cpg: Cpg) -> list[tuple[list[float], list[float]]]:
    """(phases, targets) over one step cycle of steady open-loop walking."""
    cpg.start()
    run(cpg, 12.0)
    cycle = []
    for _ in range(round(2 * math.pi / cpg.get("omega") / DT)):
        out = cpg.step(DT, 0.0, 0.0)
        cycle.append((list(out.phases), list(out.targets)))
    return cycle


def test_a_primitive_added_from_yaml_shows_in_the_output() -> None:
    extended = DEFAULT.merged(PrimitiveSet.from_yaml(TOE_OFF, "toe_off.yaml"))
    assert extended.names[-1] == "toe_off"
    plain = steady_cycle(Cpg(open_loop()))
    toe = steady_cycle(Cpg(open_loop(), primitives=extended))
    ankles = {target_index(s, "ankle_pitch") for s in ("L", "R")}
    deepest = []
    for (phases, a), (_, b2) in zip(plain, toe):
        for i in range(12):
            if i not in ankles:
                assert b2[i] == pytest.approx(a[i], abs=1e-9)  # nothing else moves
        deepest.append((b2[target_index("L", "ankle_pitch")] - a[target_index("L", "ankle_pitch")],
                        phases[0]))
    dip, at = min(deepest)
    assert dip < -2.5  # 4 deg of bell, less its mean and alpha's high-pass
    assert abs(at + math.pi / 2) < 0.3  # centred on lift-off, phase -pi/2


def test_an_added_primitive_brings_its_amplitude_parameter() -> None:
    extended = DEFAULT.merged(PrimitiveSet.from_yaml(TOE_OFF, "toe_off.yaml"))
    cpg = Cpg(primitives=extended)
    assert "A_toe" in cpg.specs and "A_toe" not in PARAMS
    assert cpg.get("A_toe") == 4.0
    cpg.set("A_toe", -8)
    with pytest.raises(ParamError, match="-10 ... 10 deg"):
        cpg.set("A_toe", 12)


def test_switching_a_primitive_off_in_yaml_is_the_same_as_its_amplitude_at_zero() -> None:
    text = DEFAULT_TEXT.replace("  knee_yield:\n", "  knee_yield:\n    enabled: false\n")
    switched_off = PrimitiveSet.from_yaml(text, "edited.yaml")
    assert switched_off.get("knee_yield").enabled is False
    assert [p.name for p in switched_off.enabled] == [n for n in DEFAULT.names if n != "knee_yield"]
    reference = steady_cycle(Cpg(open_loop(A_yield=0.0)))
    for primitives in (switched_off, DEFAULT.without("knee_yield")):
        for (_, a), (_, b2) in zip(reference, steady_cycle(Cpg(open_loop(), primitives))):
            assert b2 == pytest.approx(a, abs=1e-9)


BAD = [  # (edit of a valid primitive's YAML, words the error must contain)
    ("shape: blob", ["toe_off.shape", "blob", "sinusoid, bell"]),
    ("sigma: 0", ["toe_off.sigma", "(0, pi]"]),
    ("sigma: pi/zero", ["toe_off.sigma", "not an angle"]),
    ("joints: {elbow: 1}", ["toe_off.joints.elbow", "unknown joint", "hip_yaw"]),
    ("joints: {ankle_pitch: heavy}", ["toe_off.joints.ankle_pitch", "not a number"]),
    ("amplitude: A_nowhere", ["A_nowhere", "neither in darwind.cpg.params.PARAMS"]),
    ("colour: red", ["toe_off", "unknown key", "colour"]),
    ("right_sign: 2", ["toe_off.right_sign", "1, -1"]),
    ("parallel_feet: yes please", ["toe_off.parallel_feet", "true or false"]),
]


@pytest.mark.parametrize(("edit", "words"), BAD)
def test_bad_primitive_yaml_is_refused_naming_key_and_allowed_values(edit: str,
                                                                    words: list[str]) -> None:
    key = edit.split(":")[0]
    lines = [line for line in TOE_OFF.splitlines() if not line.strip().startswith(f"{key}:")]
    text = "\n".join(lines) + f"\n    {edit}\n"
    with pytest.raises(ParamError) as caught:
        PrimitiveSet.from_yaml(text, "toe_off.yaml")
    for word in words:
        assert word in str(caught.value)
    assert "toe_off.yaml" in str(caught.value)


@pytest.mark.parametrize(("text", "words"), [
    ("primitives: {}", ["'primitives' must map"]),
    ("flexion: {}", ["a primitive set is a mapping"]),
    ("primitives:\n  x:\n    shape: sinusoid\n    joints: {knee: 1}\n",
     ["plain weight multiplies the primitive's 'amplitude'"]),
    ("primitives:\n  x:\n    shape: sinusoid\n    joints: {knee: {A_knee: 1}}\n"
     "    sigma: 1\n", ["only bells have a width"]),
    ("primitives:\n  x:\n    shape: bell\n    joints: {knee: {A_knee: 1}}\n", ["needs its width"]),
    ("primitives:\n  x:\n    shape: sinusoid\n    amplitude: A_hip\n"
     "    joints: {hip_pitch: 1, ankle_pitch: 1}\n    parallel_feet: true\n",
     ["parallel_feet derives the ankles", "ankle_pitch"]),
    ("amplitudes:\n  A_knee: {min: 0, max: 1}\nprimitives:\n  x:\n    shape: sinusoid\n"
     "    amplitude: A_knee\n    joints: {knee: 1}\n", ["A_knee", "already a parameter"]),
    ("amplitudes:\n  A_new: {min: 2, max: 1}\nprimitives:\n  x:\n    shape: sinusoid\n"
     "    amplitude: A_new\n    joints: {knee: 1}\n", ["min 2 must be below max 1"]),
    ("primitives: [", ["not valid YAML"]),
])
def test_bad_primitive_sets_are_refused_with_a_reason(text: str, words: list[str]) -> None:
    with pytest.raises(ParamError) as caught:
        PrimitiveSet.from_yaml(text, "set.yaml")
    for word in words:
        assert word in str(caught.value)


def test_merging_refuses_a_primitive_or_amplitude_name_twice() -> None:
    with pytest.raises(ParamError, match="primitive.*flexion"):
        DEFAULT.merged(DEFAULT)
    toe = DEFAULT.merged(PrimitiveSet.from_yaml(TOE_OFF, "toe_off.yaml"))
    again = PrimitiveSet.from_yaml(TOE_OFF.replace("toe_off:", "heel_off:"), "heel_off.yaml")
    with pytest.raises(ParamError, match="amplitude.*A_toe"):
        toe.merged(again)


@pytest.mark.parametrize(("text", "value"), [
    ("pi/2", math.pi / 2), ("-pi", -math.pi), ("2*pi/3", 2 * math.pi / 3),
    ("3pi/4", 0.75 * math.pi),
    (0.5, 0.5), (0, 0.0), ("pi", math.pi),
])
def test_angles_are_numbers_or_multiples_of_pi(text: object, value: float) -> None:
    assert parse_angle(text, "here") == pytest.approx(value)


def test_load_primitives_reads_a_file(tmp_path) -> None:
    path = tmp_path / "mine.yaml"
    path.write_text(TOE_OFF, encoding="utf-8")
    loaded = load_primitives(path)
    assert loaded.names == ("toe_off",) and str(path) in loaded.origin
