"""The simulated CM-730: the servos' power, the IMU, buttons, LEDs and supply, and its firmware's
way of serving a BULK_READ."""

from __future__ import annotations

import math
import random
from typing import Callable

from darwind.sim.devices.base import Device, Mount
from protocol.tables import cm730 as cm730_table

GYRO_DPS_PER_COUNT = 500.0 / 512.0  # the e-Manual's +/-500 deg/s, calibration/default.yaml's
# CM-730 firmware 0x13 (CM_DXL_COM.c): a wait for a byte on the Dynamixel bus gives up after
# TIMEOUT_MILISEC = 100 ms of silence (docs/hardware.md, "The CM-730 in a bulk read").
CM730_BUS_TIMEOUT_S = 0.100


class CM730Board(Device):
    """The CM-730: DXL power switch for the servo bus, LEDs, buttons, IMU and supply voltage.

    The IMU sees the trunk upright and still (this kinematic robot never tilts by itself):
    accel reads 512 on X and Y and 512 + 1 g on Z (X right, Y forward, Z up, as in the Webots
    model, so a face-down robot reads low Y, which is what the framework's fall check expects),
    gyro 512 on every axis; each read adds Gaussian noise of `imu_noise` counts.

    With a body in the mount the IMU words are the body's own (its trunk, with its
    bias and noise); `imu_noise` and the ``fall`` fault then do not apply: a physical robot falls
    by being pushed (darwind.sim.physics.body.PhysicsBody.push).

    The ``fall`` fault (darwind.sim.config.Fall) tips the gravity vector: forward puts -1 g on
    Y, backward +1 g, sideways (onto the right side) -1 g on X, Z going to 0 as the angle
    reaches 90 deg. While the trunk turns, the gyro reads the rate at GYRO_DPS_PER_COUNT,
    saturating at the register's range: pitch on gyro Y (+ forward), roll on gyro X (+ to the
    right), the axes the framework reads them on; the board's signs are unconfirmed
    (docs/hardware.md) and darwind never depends on them.

    The bulk read, as firmware 0x13 (CM_DXL_COM.c, ProcessInstruction) serves it: listed first,
    the board answers at once. Listed after another device, it waits on the Dynamixel bus for
    that device's status packet and answers right after it. While it waits, its main loop is
    blocked: it executes nothing and answers nothing addressed to it (its receive ring keeps
    the host's bytes, but is overrun within a few cycles: modelled as lost), and every status
    byte on the bus restarts its 100 ms timeout (CM730_BUS_TIMEOUT_S). If the awaited packet
    comes later, in another transaction, the board answers its old read right after it,
    colliding with whatever else answers then; if the bus stays silent for 100 ms, it gives up
    without answering.

    Buttons and LEDs: with presses scripted (the ``press`` option) the button register reads
    them at each read; without, it holds what was set (`buttons`). The LED registers keep what
    the host wrote, for a test to read back (`leds`), and `on_leds(t, panel, head, eye)`, when
    set, hears every WRITE to them, with their values after it (`darwind sim-bus` logs it).
    """

    def __init__(self, mount: Mount, set_power: Callable[[bool, float], None], *,
                 imu_noise: float, seed: int) -> None:
        """`set_power(on, t)` switches DXL power on the robot; `imu_noise` is the IMU's noise
        (counts, one sigma), `seed` seeds it."""
        super().__init__(mount, cm730_table.CM730, cm730_table.ID)
        self._set_power = set_power
        self._imu_noise = imu_noise
        self._awaiting: int | None = None       # the ID whose status packet it waits for
        self._pending_read: tuple[int, int] = (0, 0)   # (address, length) it will answer
        self._gives_up_at = 0.0
        self.owes_reply = False    # the awaited packet went by: it answers right after it
        self._one_g = round(1.0 / cm730_table.ACCEL_G_PER_COUNT)
        self._imu = [(name, self.table[name].default_value) for name in
                     ("gyro_z", "gyro_y", "gyro_x", "accel_x", "accel_y")]
        self._imu.append(("accel_z", self.table["accel_z"].default_value + self._one_g))
        self._imu_max = self.table["gyro_x"].limit
        self._rng = random.Random(f"{seed}/imu")
        self._counts_per_rad_s = math.degrees(1.0) / GYRO_DPS_PER_COUNT
        self.on_leds: Callable[[float, int, int, int], None] | None = None

    # --- the bulk read's wait on the Dynamixel bus ------------------------------------------

    def blocked(self, t: float) -> bool:
        """Whether the firmware is stuck waiting for another device's status packet at `t`."""
        if self._awaiting is not None and t >= self._gives_up_at:
            self._awaiting = None          # the 100 ms timeout: back to its main loop, no reply
        return self._awaiting is not None

    def await_status(self, device_id: int, address: int, length: int, t: float) -> None:
        """A BULK_READ lists the board after `device_id`: wait for that device's packet, then
        answer `length` bytes from `address`."""
        self._awaiting = device_id
        self._pending_read = (address, length)
        self._gives_up_at = t + CM730_BUS_TIMEOUT_S
        self.owes_reply = False

    def hear(self, device_id: int, end: float) -> None:
        """A status packet from `device_id` ended on the bus at `end`."""
        if not self.blocked(end):
            return
        self._gives_up_at = end + CM730_BUS_TIMEOUT_S
        if device_id == self._awaiting:
            self._awaiting = None
            self.owes_reply = True

    def pending_reply(self, t: float) -> tuple[int, bytes]:
        """The read it owes, answered now (error bits, data); it is free again."""
        self.owes_reply = False
        self.refresh(t)
        return self.read(*self._pending_read)

    @property
    def buttons(self) -> int:
        """Button register: bit 0 MODE, bit 1 START (1 = pressed)."""
        return self.get("button")

    @buttons.setter
    def buttons(self, bits: int) -> None:
        self.set("button", bits)

    @property
    def leds(self) -> tuple[int, int, int]:
        """The LED registers as the host left them: panel (3 bits), head and eye (15-bit)."""
        return self.get("led_panel"), self.get("led_head"), self.get("led_eye")

    def refresh(self, t: float) -> None:
        super().refresh(t)
        faults = self.mount.faults
        if faults.presses:
            self.set("button", faults.buttons(t - self.mount.start))
        sigma = self._imu_noise
        gauss = self._rng.gauss
        body = self.mount.body
        if body is not None:    # the body's IMU words carry their own bias and noise
            counts = body.imu_counts()
            for name, _ in self._imu:
                self.set(name, getattr(counts, name))
            return
        centres = self._pose(t)
        for (name, _), centre in zip(self._imu, centres):
            self.set(name, min(max(round(centre + gauss(0.0, sigma)), 0), self._imu_max))

    def _pose(self, t: float) -> tuple[float, ...]:
        """Noise-free IMU counts at `t`, in `_imu` order: upright, or tipping over (fall fault)."""
        centres = tuple(float(c) for _, c in self._imu)
        fall = self.mount.faults.fall
        if fall is None:
            return centres
        angle, rate = fall.tilt(t - self.mount.start)
        if angle == 0.0:
            return centres
        gz, gy, gx, ax, ay, az = centres
        down = self._one_g * math.sin(angle)       # gravity on the axis that turns to the floor
        az = az - self._one_g + self._one_g * math.cos(angle)
        spin = rate * self._counts_per_rad_s
        if fall.direction == "forward":
            ay, gy = ay - down, gy + spin
        elif fall.direction == "backward":
            ay, gy = ay + down, gy - spin
        else:
            ax, gx = ax - down, gx + spin
        return gz, gy, gx, ax, ay, az

    def _written(self, start: int, end: int, t: float) -> int:
        if self._touches("dxl_power", start, end):
            self._set_power(self.get("dxl_power") == 1, t)
        if self.on_leds is not None and any(self._touches(name, start, end) for name in
                                            ("led_panel", "led_head", "led_eye")):
            self.on_leds(t, *self.leds)
        return super()._written(start, end, t)

    def reset(self, t: float) -> None:
        super().reset(t)
        self._set_power(False, t)
