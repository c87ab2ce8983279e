"""CM-730 and FSR blocks into units, with register addresses taken from protocol.tables."""

import dataclasses

import pytest

from darwind.robot.calibration import Vec3, load_calibration
from darwind.robot.sensors import (FSR_HALF_SPAN_X_MM, FSR_HALF_SPAN_Y_MM, Cm730Decoder,
                                   FootDecoder, block_struct)
from protocol.tables.cm730 import CM730, SENSOR_BLOCK_START
from protocol.tables.fsr import FSR

CAL = load_calibration()


def block(table, start, length, **values):
    """The bytes a device would return from `start`, with registers set by name."""
    image = table.defaults()
    for name, value in values.items():
        reg = table[name]
        image[reg.address:reg.address + reg.size] = reg.encode(value)
    return bytes(image[start:start + length])


def cm730(start=SENSOR_BLOCK_START, length=21, **values):
    return block(CM730, start, length, **values)


def fsr(**values):
    return block(FSR, 26, 10, **values)


def test_the_default_block_is_the_loop_s_button_to_voltage_read():
    d = Cm730Decoder(CAL.imu)
    assert d.length == 21
    r = d.decode(cm730())
    assert (r.gyro_x_dps, r.gyro_y_dps, r.gyro_z_dps) == (0.0, 0.0, 0.0)
    assert (r.accel_x_g, r.accel_y_g, r.accel_z_g) == (0.0, 0.0, 0.0)


def test_gyro_in_degrees_per_second_with_the_bias_removed():
    imu = dataclasses.replace(CAL.imu, gyro_bias_counts=Vec3(510.0, 512.0, 515.5),
                              gyro_dps_per_count=3.125)
    r = Cm730Decoder(imu).decode(cm730(gyro_x=610, gyro_y=412, gyro_z=515))
    assert r.gyro_x_dps == pytest.approx(100 * 3.125)
    assert r.gyro_y_dps == pytest.approx(-100 * 3.125)
    assert r.gyro_z_dps == pytest.approx(-0.5 * 3.125)


def test_accelerometer_in_g_with_zero_and_gain():
    imu = dataclasses.replace(CAL.imu, accel_zero_counts=Vec3(512.0, 500.0, 512.0),
                              accel_gain=Vec3(1.0, 1.0, 1.1))
    r = Cm730Decoder(imu).decode(cm730(accel_x=384, accel_y=500, accel_z=640))
    assert r.accel_x_g == pytest.approx(-1.0)
    assert r.accel_y_g == pytest.approx(0.0)
    assert r.accel_z_g == pytest.approx(1.1)


def test_battery_and_buttons():
    d = Cm730Decoder(CAL.imu)
    r = d.decode(cm730(present_voltage=121, button=0b10))
    assert r.battery_v == pytest.approx(12.1)
    assert (r.button_mode, r.button_start) == (False, True)
    r = d.decode(cm730(button=0b01))
    assert (r.button_mode, r.button_start) == (True, False)


def test_any_start_address_that_covers_the_block_reads_the_same():
    values = dict(gyro_x=600, accel_y=390, present_voltage=115, button=3)
    wide = Cm730Decoder(CAL.imu, start=24).decode(cm730(start=24, length=30, **values))
    narrow = Cm730Decoder(CAL.imu).decode(cm730(**values))
    assert wide == narrow


def test_raw_counts_for_calibration():
    counts = Cm730Decoder(CAL.imu).counts(cm730(gyro_x=1, gyro_y=2, gyro_z=3, accel_x=4,
                                                accel_y=5, accel_z=6))
    assert dataclasses.astuple(counts) == (1, 2, 3, 4, 5, 6)


def test_short_or_misplaced_blocks_are_refused():
    with pytest.raises(ValueError, match="20 bytes, needs 21"):
        Cm730Decoder(CAL.imu).decode(cm730()[:20])
    with pytest.raises(ValueError, match="misses button"):
        Cm730Decoder(CAL.imu, start=31)
    with pytest.raises(ValueError, match="address order"):
        block_struct(FSR, ("fsr2", "fsr1"), 26)


def test_cells_in_newtons_zero_removed_never_negative():
    foot = dataclasses.replace(CAL.fsr.right, zero_n=(0.5, 0.0, 1.0, 0.2))
    load = FootDecoder(foot).decode(fsr(fsr1=2500, fsr2=9800, fsr3=400, fsr4=0))
    assert load.cells_n == pytest.approx((2.0, 9.8, 0.0, 0.0))
    assert load.total_n == pytest.approx(11.8)


def test_no_load_gives_no_centre_of_pressure():
    load = FootDecoder(CAL.fsr.left).decode(fsr(fsr_x=255, fsr_y=255))
    assert load.cop_x_mm is None and load.cop_y_mm is None
    assert load.total_n == 0.0


def test_centre_of_pressure_in_the_foot_frame_with_each_foot_s_signs():
    right = FootDecoder(CAL.fsr.right)   # default: X grows to the toes, Y to the right
    left = FootDecoder(CAL.fsr.left)     # default: X grows to the heel, Y to the left
    middle = right.decode(fsr(fsr_x=127, fsr_y=127))
    assert (middle.cop_x_mm, middle.cop_y_mm) == (0.0, 0.0)
    edge = right.decode(fsr(fsr_x=254, fsr_y=0))
    assert edge.cop_x_mm == pytest.approx(FSR_HALF_SPAN_X_MM)
    assert edge.cop_y_mm == pytest.approx(FSR_HALF_SPAN_Y_MM)
    edge = left.decode(fsr(fsr_x=254, fsr_y=0))
    assert edge.cop_x_mm == pytest.approx(-FSR_HALF_SPAN_X_MM)
    assert edge.cop_y_mm == pytest.approx(-FSR_HALF_SPAN_Y_MM)


def test_raw_cells_for_calibration():
    assert FootDecoder(CAL.fsr.right).cells(fsr(fsr1=1, fsr2=2, fsr3=3, fsr4=65535)) == \
        (1, 2, 3, 65535)
    with pytest.raises(ValueError, match="FSR sensor block is 9 bytes"):
        FootDecoder(CAL.fsr.right).decode(fsr()[:9])
