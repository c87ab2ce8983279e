"""Simulated bus devices: a control-table memory each, executing protocol 1.0 instructions.

Every device's memory is built from `protocol.tables` (the daemon's own tables, so the register
facts cannot drift apart) and set to the robot's state: the right ID and 1 Mbps (EEPROM, so they
survive power cycles), other registers at their documented defaults, return delay included
(MX-28 and FSR 250 = 500 µs, CM-730 0; the daemon writes 0). RESET restores the factory image:
ID 1 / FSR 100 at 57,600 baud, so a reset device leaves the 1 Mbps bus, as on the robot.

Instruction semantics (the e-Manual's Protocol 1.0 page, status error bits):

- WRITE / REG_WRITE are checked as a whole before anything is stored: a write to a read-only
  register, a value outside a register's range, a write past the end of the memory, or an EEPROM
  write while Lock = 1 sets RANGE ("the instruction is out of range") and stores nothing.
  Protocol 1.0 has no access-error bit and INSTRUCTION is documented only for undefined
  instructions and ACTION without REG_WRITE, so read-only writes get RANGE. Addresses inside the
  memory that no register names (the MX-28's reserved 29, which the framework writes in every
  sync write) are stored as they come.
- A goal position outside the CW/CCW angle limits is clamped to the nearer limit and answered
  with ANGLE_LIMIT (both limits 0, wheel mode, means no limit).
- A status packet shows the device after the instruction: a WRITE of the ID answers from the new
  ID, a WRITE of Status Return Level 0 is not answered. RESET answers first, then resets.
- READ past the end of the memory, or of length 0, answers RANGE with no data. A parameter count
  that does not fit the instruction, or an unknown instruction, answers INSTRUCTION.
- Status bits that are conditions (input voltage and overheating from the model, and any bits
  raised by fault injection) are in every status packet while they last; when one of them is in
  Alarm Shutdown the servo cuts its torque (Torque Enable 0, Torque Limit 0), and cuts it again
  after a re-enable while the condition lasts.
- DXL power (CM-730 addr 24) off resets the RAM registers of every servo and FSR board (EEPROM
  stays, Lock clears); on power-up the goal becomes the present position.

One module per device model (mx28, cm730, fsr) on the memory and instruction semantics they
share (base); this package names them all.
"""

from darwind.sim.devices.base import (ROBOT_BPS, UART_TOLERANCE, Device, Mount, baud_register_for,
                                      bit_rate)
from darwind.sim.devices.cm730 import CM730_BUS_TIMEOUT_S, GYRO_DPS_PER_COUNT, CM730Board
from darwind.sim.devices.fsr import FSRBoard
from darwind.sim.devices.mx28 import DEFAULT_FIRMWARE, MX28_MAX_RPM_AT_12V, RATE_AT_P32, MX28Servo

__all__ = ["CM730_BUS_TIMEOUT_S", "DEFAULT_FIRMWARE", "GYRO_DPS_PER_COUNT", "MX28_MAX_RPM_AT_12V",
           "RATE_AT_P32", "ROBOT_BPS", "UART_TOLERANCE", "CM730Board", "Device", "FSRBoard",
           "MX28Servo", "Mount", "baud_register_for", "bit_rate"]
