"""What every simulated device is: a control-table memory on the bus, executing protocol 1.0
instructions (the semantics: darwind.sim.devices), fitted to its robot through a Mount."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable

from protocol.errors import StatusError
from protocol.packet import Instruction
from protocol.tables import ControlTable, Register

if TYPE_CHECKING:
    from darwind.sim.body import Body
    from darwind.sim.config import Faults

UART_TOLERANCE = 0.03        # a device hears the host when their bit rates agree this well
ROBOT_BPS = 1_000_000        # the DARwIn-OP's bus: every device set to Baud Rate 1

_READS = (Instruction.READ, Instruction.BULK_READ)


def bit_rate(baud_register: int) -> float:
    """Bits per second for a Baud Rate register value (e-Manual: 2,000,000 / (n + 1))."""
    return 2_000_000 / (baud_register + 1)


def baud_register_for(bps: float) -> int:
    """The Baud Rate register value for a bit rate (1 for 1 Mbps)."""
    return round(2_000_000 / bps) - 1


@dataclass(frozen=True, slots=True)
class Mount:
    """What a device gets from the robot it is fitted in, and all it gets: values and callables,
    so that the devices know nothing of the robot (darwind.sim.robot builds one for its devices;
    a test may fit a device on a bench of its own)."""

    start: float                        # bus time the robot was built at (faults count from it)
    voltage: float                      # the supply, V, before any voltage_ramp
    faults: Faults                      # what is injected (tests change it while a run goes)
    powered: Callable[[float], bool]    # DXL power is on and the devices booted at bus time t
    ids_changed: Callable[[], None]     # an ID register changed: the bus looks devices up afresh
    body: Body | None = None            # what moves the joints and feeds the IMU, if not the model

    def supply(self, t: float) -> float:
        """The supply voltage at bus time `t`, sagging as the voltage_ramp option says."""
        return self.faults.supply(self.voltage, t - self.start)


class Device:
    """One device on the bus: a control-table memory, its instruction semantics and status."""

    def __init__(self, mount: Mount, table: ControlTable, robot_id: int,
                 firmware: int | None = None) -> None:
        self.mount = mount
        self.table = table
        self.robot_id = robot_id  # the device's place on the robot; faults are keyed by it
        self._spans = {r.name: (r.address, r.size) for r in table}
        # the register covering each address (None: unnamed memory), for checking writes
        self._at: tuple[Register | None, ...] = tuple(table.covering(a) for a in range(table.size))
        self._id_at = table["id"].address
        factory = table.defaults()
        if firmware is not None:
            factory[table["firmware_version"].address] = firmware
        self._factory = bytes(factory)
        self.memory = bytearray(factory)
        self.set("id", robot_id)
        self.set("baud_rate", baud_register_for(ROBOT_BPS))
        self._pending: tuple[int, bytes] | None = None
        self._ram = tuple(r for r in table if not r.eeprom)

    # --- memory ----------------------------------------------------------------------------

    def get(self, name: str) -> int:
        """A register's raw value."""
        address, size = self._spans[name]
        memory = self.memory
        return memory[address] if size == 1 else memory[address] | memory[address + 1] << 8

    def set(self, name: str, value: int) -> None:
        """Store a raw value, unchecked: the device's own doing (sensors, the model)."""
        address, size = self._spans[name]
        if size == 1:
            self.memory[address] = value
        else:
            self.memory[address:address + 2] = value.to_bytes(2, "little")

    def leave(self, name: str, value: int) -> None:
        """Set a register as a previous program left it (simulator option ``leftover``)."""
        reg = self.table[name]
        if not reg.min <= value <= reg.limit:
            raise ValueError(f"leftover {name}={value} on device {self.robot_id} is outside "
                             f"{reg.min}..{reg.limit}")
        self.set(name, value)

    @property
    def id(self) -> int:
        """The ID the device answers to now (its ID register)."""
        return self.memory[self._id_at]

    def hears(self, baudrate: float) -> bool:
        """Whether the device's UART runs at the host's bit rate."""
        return abs(bit_rate(self.get("baud_rate")) - baudrate) <= UART_TOLERANCE * baudrate

    def answers(self, code: int) -> bool:
        """Whether Status Return Level lets the device answer this instruction."""
        if code == Instruction.PING:
            return True
        level = self.get("status_return_level")
        return level >= 2 or (level == 1 and code in _READS)

    def return_delay_s(self) -> float:
        """Return Delay Time in seconds."""
        reg = self.table["return_delay_time"]
        return self.get("return_delay_time") * reg.scale * 1e-6

    def condition(self, t: float) -> int:
        """Status bits that hold while a condition lasts (injected ones included)."""
        return self.mount.faults.error_bits(self.robot_id)

    # --- instructions ----------------------------------------------------------------------

    def execute(self, code: int, params: bytes, t: float) -> tuple[int, bytes]:
        """Run one instruction addressed to this device; return (error bits, reply data)."""
        if code == Instruction.PING:
            return 0, b""
        if code == Instruction.READ:
            if len(params) != 2:
                return StatusError.INSTRUCTION, b""
            self.refresh(t)
            return self.read(params[0], params[1])
        if code == Instruction.WRITE:
            if len(params) < 2:
                return StatusError.INSTRUCTION, b""
            return self.write(params[0], params[1:], t), b""
        if code == Instruction.REG_WRITE:
            if len(params) < 2:
                return StatusError.INSTRUCTION, b""
            error = self._check(params[0], params[1:])
            if not error:
                self._pending = (params[0], bytes(params[1:]))
                self._mark_registered(1)
            return error, b""
        if code == Instruction.ACTION:
            return self.action(t), b""
        return StatusError.INSTRUCTION, b""  # unknown, or SYNC_WRITE/BULK_READ not broadcast

    def read(self, address: int, length: int) -> tuple[int, bytes]:
        """READ: the bytes, or RANGE with no data when the span leaves the memory."""
        if length < 1 or address + length > self.table.size:
            return StatusError.RANGE, b""
        return 0, bytes(self.memory[address:address + length])

    def write(self, address: int, data: bytes, t: float) -> int:
        """WRITE: store `data` if every byte of it is allowed; return the error bits."""
        error = self._check(address, data)
        if error:
            return error
        self.memory[address:address + len(data)] = data
        return self._written(address, address + len(data), t)

    def action(self, t: float) -> int:
        """ACTION: apply the pending REG_WRITE, or INSTRUCTION when there is none."""
        if self._pending is None:
            return StatusError.INSTRUCTION
        address, data = self._pending
        self._pending = None
        self._mark_registered(0)
        return self.write(address, data, t)

    def reset(self, t: float) -> None:
        """RESET: the factory image (ID 1 / 100 at 57,600 baud for servos and FSRs)."""
        self.memory[:] = self._factory
        self._pending = None
        self.mount.ids_changed()

    def _mark_registered(self, value: int) -> None:
        if "registered" in self.table:
            self.set("registered", value)

    def _check(self, address: int, data: bytes) -> int:
        """RANGE if the write touches anything it may not; 0 if all of it may be stored."""
        end = address + len(data)
        if end > self.table.size:
            return StatusError.RANGE
        image = bytearray(self.memory)
        image[address:end] = data
        locked = "lock" in self._spans and self.get("lock") == 1
        touched = {reg for reg in self._at[address:end] if reg is not None}
        for reg in touched:
            value = int.from_bytes(image[reg.address:reg.address + reg.size], "little")
            if (not reg.writable or (reg.eeprom and locked) or not reg.min <= value <= reg.limit
                    or (reg.name == "lock" and locked and value == 0)):
                return StatusError.RANGE
        return 0

    def _written(self, start: int, end: int, t: float) -> int:
        """React to a stored write of [start, end); return extra error bits."""
        if self._touches("id", start, end):
            self.mount.ids_changed()
        return 0

    def _touches(self, name: str, start: int, end: int) -> bool:
        address, size = self._spans[name]
        return address < end and start < address + size

    # --- time ------------------------------------------------------------------------------

    def update(self, t: float) -> None:
        """Advance the device's physical state to `t`."""

    def refresh(self, t: float) -> None:
        """Bring sensor registers up to date before they are read at `t`."""
        self.set("present_voltage", round(self.mount.supply(t) * 10))

    def power_on(self, t: float) -> None:
        """DXL power came up: RAM registers back to their defaults, Lock cleared."""
        factory = self._factory
        for reg in self._ram:
            self.memory[reg.address:reg.address + reg.size] = \
                factory[reg.address:reg.address + reg.size]
        self._pending = None
