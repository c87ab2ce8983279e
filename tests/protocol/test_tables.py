"""protocol.tables: the register facts the daemon and the simulator share."""

import pytest

from protocol.tables import ControlTable, Register, cm730, fsr
from protocol.tables.mx28 import GAIN_SWAP_FIRMWARE, MIN_FIRMWARE, MX28, mx28_table

TABLES = [mx28_table(fw) for fw in range(MIN_FIRMWARE, 41)] + [cm730.CM730, fsr.FSR]


def test_mx28_p_and_d_gains_swap_at_firmware_30():
    old, new = mx28_table(29), mx28_table(30)
    assert GAIN_SWAP_FIRMWARE == 30
    assert (old["p_gain"].address, old["d_gain"].address) == (26, 28)
    assert (new["p_gain"].address, new["d_gain"].address) == (28, 26)
    assert old["i_gain"].address == new["i_gain"].address == 27
    assert mx28_table(36)["p_gain"].address == 28
    assert MX28 is mx28_table(30)


def test_mx28_firmware_before_4096_steps_is_refused():
    with pytest.raises(ValueError, match="predates 4096-step resolution"):
        mx28_table(MIN_FIRMWARE - 1)


@pytest.mark.parametrize("table", TABLES, ids=lambda t: t.name)
def test_no_register_overlaps_another_or_leaves_the_table(table):
    regs = sorted(table, key=lambda r: r.address)
    for a, b in zip(regs, regs[1:]):
        assert a.address + a.size <= b.address, f"{a.name} overlaps {b.name}"
    assert regs[-1].address + regs[-1].size <= table.size


@pytest.mark.parametrize("table", TABLES, ids=lambda t: t.name)
def test_every_register_is_consistent(table):
    for r in table:
        assert r.access in ("R", "RW"), r.name
        assert r.size in (1, 2), r.name
        assert r.limit < 1 << (8 * r.size), r.name
        if r.default is not None:
            assert r.min <= r.default <= r.limit, r.name
        assert table.at(r.address) is r and table[r.name] is r
        assert all(table.covering(a) is r for a in range(r.address, r.address + r.size))


def test_documented_addresses():
    for table in (MX28, cm730.CM730, fsr.FSR):
        assert table["status_return_level"].address == 16
        assert table["id"].address == 3 and table["baud_rate"].address == 4
    assert (MX28["goal_position"].address, MX28["present_position"].address) == (30, 36)
    assert MX28["torque_enable"].address == 24 and cm730.CM730["dxl_power"].address == 24
    assert (MX28.model_number, cm730.CM730.model_number, fsr.FSR.model_number) == (29, 0x7300,
                                                                                   0x0154)
    assert (cm730.ID, fsr.RIGHT_ID, fsr.LEFT_ID) == (200, 111, 112)


def test_per_cycle_sensor_blocks():
    assert (cm730.SENSOR_BLOCK_START, cm730.SENSOR_BLOCK_LENGTH) == (30, 21)   # button..voltage
    assert (fsr.SENSOR_BLOCK_START, fsr.SENSOR_BLOCK_LENGTH) == (26, 10)       # fsr1..fsr_y
    end = cm730.SENSOR_BLOCK_START + cm730.SENSOR_BLOCK_LENGTH
    assert cm730.CM730.covering(end - 1).name == "present_voltage"
    assert fsr.FSR.covering(fsr.SENSOR_BLOCK_START + fsr.SENSOR_BLOCK_LENGTH - 1).name == "fsr_y"


def test_defaults_image_and_encoding_are_little_endian():
    image = MX28.defaults()
    assert len(image) == MX28.size
    assert image[0:2] == (29).to_bytes(2, "little")
    assert image[30:32] == (2048).to_bytes(2, "little")
    assert MX28["goal_position"].encode(0x0A0B) == b"\x0b\x0a"


def test_control_table_refuses_duplicates_and_overruns():
    a = Register("a", 0, 2, "R")
    with pytest.raises(ValueError, match="duplicate"):
        ControlTable("t", 1, (a, Register("b", 0, 1, "R")), 4)
    with pytest.raises(ValueError, match="runs past the table end"):
        ControlTable("t", 1, (Register("c", 3, 2, "R"),), 4)
    with pytest.raises(KeyError, match="has no register 'nope'"):
        MX28["nope"]
