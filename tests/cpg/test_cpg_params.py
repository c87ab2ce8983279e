"""The parameter table and the paper's presets."""

from __future__ import annotations

import pytest

from darwind.cpg import PARAMS, Cpg, ParamError, load_preset, preset_names
from darwind.cpg.params import parse_preset

# The paper's Tables 1-3 (docs/cpg.md); roll offsets angled inward (see presets/)
TABLES = {
    "table1": dict(A_balancing=11, A_hip=15, A_knee=30, A_yield=2, A_rotation=0, A_compass=8,
                   omega=4.9, k=1, O_hip_yaw=0, O_hip_roll=-1.5, O_hip_pitch=-25, O_knee=40,
                   O_ankle_roll=1.5, O_ankle_pitch=20),
    "table2": dict(A_balancing=10, A_hip=20, A_knee=40, A_yield=2, A_rotation=10, A_compass=9,
                   omega=5.236, k=1, O_hip_yaw=0, O_hip_roll=-1, O_hip_pitch=-30, O_knee=40,
                   O_ankle_roll=1, O_ankle_pitch=20),
    "table3": dict(A_balancing=14, A_hip=15, A_knee=30, A_yield=0, A_rotation=0, A_compass=11,
                   omega=4.9, k=1, O_hip_yaw=0, O_hip_roll=-1.5, O_hip_pitch=-25, O_knee=40,
                   O_ankle_roll=1.5, O_ankle_pitch=20),
}


def test_the_three_tables_ship_as_presets() -> None:
    assert preset_names() == ("table1", "table2", "table3")


@pytest.mark.parametrize("name", TABLES)
def test_presets_hold_the_papers_values(name: str) -> None:
    values = load_preset(name)
    for key, value in TABLES[name].items():
        assert values[key] == value, key
    assert values["A_turn"] == 0
    assert set(values) == set(PARAMS)  # every other parameter at its default


@pytest.mark.parametrize("name", TABLES)
def test_preset_postures_angle_the_legs_inward_on_flat_soles(name: str) -> None:
    v = load_preset(name)
    assert v["O_hip_roll"] < 0                        # inward (prose and Fig. 4)
    assert v["O_ankle_roll"] == -v["O_hip_roll"]      # sole parallel to the pelvis
    lean = -(v["O_hip_pitch"] + v["O_knee"] - v["O_ankle_pitch"])  # trunk pitch over flat feet
    assert lean == (10 if name == "table2" else 5)   # forward, as the paper describes


def test_the_defaults_are_table_2() -> None:
    assert {n: s.default for n, s in PARAMS.items()} == load_preset("table2")
    assert Cpg().params() == Cpg.from_preset("table2").params()


def test_every_spec_is_complete_and_its_default_allowed() -> None:
    for name, spec in PARAMS.items():
        assert spec.name == name and spec.doc
        assert spec.type in (float, bool)
        if spec.type is bool:
            assert spec.default in (True, False), name
        else:
            assert spec.min < spec.max
            assert spec.min <= spec.default <= spec.max
            assert spec.unit or name == "tau_del", name
    assert PARAMS["k"].min == 0.0  # a negative coupling would lock the legs in phase


def test_an_unknown_preset_names_the_ones_there_are() -> None:
    with pytest.raises(ParamError, match="table1, table2, table3"):
        load_preset("table4")


def test_a_preset_file_is_validated_key_by_key(tmp_path) -> None:
    path = tmp_path / "mine.yaml"
    path.write_text("params:\n  A_compass: 12\n  omega: 5\n", encoding="utf-8")
    values = load_preset(path)
    assert values["A_compass"] == 12 and values["omega"] == 5 and values["A_knee"] == 40
    path.write_text("params:\n  A_knee: 90\n", encoding="utf-8")
    with pytest.raises(ParamError) as caught:
        load_preset(path)
    message = str(caught.value)
    for word in (str(path), "params.A_knee", "90", "0 ... 80 deg"):
        assert word in message


@pytest.mark.parametrize(("data", "words"), [
    ({"params": {"omgea": 5}}, ["omgea", "did you mean omega"]),
    ({"params": [1, 2]}, ["'params' must be a mapping"]),
    ({"param": {}}, ["a preset is a mapping with 'params'"]),
    ({"params": {"regulation": "on"}}, ["regulation", "true or false"]),
])
def test_bad_presets_are_refused_with_a_reason(data: object, words: list[str]) -> None:
    with pytest.raises(ParamError) as caught:
        parse_preset(data, "here.yaml")
    for word in words:
        assert word in str(caught.value)
