"""Foot pressure (FSR) board: four cells in mN and a centre of pressure, per foot.

IDs: 111 right, 112 left (factory ID 100 at 57,600 baud must be changed). The centre-of-pressure
bytes read 255 when the foot carries no load.
"""

from __future__ import annotations

from protocol.tables import ControlTable, Register

RIGHT_ID = 111
LEFT_ID = 112
MODEL_NUMBER = 0x0154
NO_LOAD = 255

_R, _RW = "R", "RW"
FSR = ControlTable("FSR", MODEL_NUMBER, (
    Register("model_number", 0, 2, _R, MODEL_NUMBER, eeprom=True),
    Register("firmware_version", 2, 1, _R, 17, eeprom=True),
    Register("id", 3, 1, _RW, 100, max=253, eeprom=True),
    Register("baud_rate", 4, 1, _RW, 34, max=254, eeprom=True),
    Register("return_delay_time", 5, 1, _RW, 250, max=254, unit="us", scale=2.0, eeprom=True),
    Register("status_return_level", 16, 1, _RW, 2, max=2, eeprom=True),
    Register("led", 25, 1, _RW, 0, max=1),
    Register("fsr1", 26, 2, _R, 0, unit="N", scale=0.001),
    Register("fsr2", 28, 2, _R, 0, unit="N", scale=0.001),
    Register("fsr3", 30, 2, _R, 0, unit="N", scale=0.001),
    Register("fsr4", 32, 2, _R, 0, unit="N", scale=0.001),
    Register("fsr_x", 34, 1, _R, NO_LOAD, doc="0..254 centre of pressure; 255 = no load"),
    Register("fsr_y", 35, 1, _R, NO_LOAD, doc="0..254 centre of pressure; 255 = no load"),
    Register("present_voltage", 42, 1, _R, 120, unit="V", scale=0.1),
    Register("registered", 44, 1, _R, 0),
    Register("lock", 47, 1, _RW, 0, max=1),
), 48)

# The block the loop bulk-reads every cycle: fsr1 (26) through fsr_y (35).
SENSOR_BLOCK_START = FSR["fsr1"].address
SENSOR_BLOCK_LENGTH = FSR["fsr_y"].address + 1 - SENSOR_BLOCK_START
