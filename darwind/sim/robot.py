"""The simulated DARwIn-OP on its Dynamixel bus: bytes in at a time, status packets out with times.

`SimulatedRobot.handle(data, now)` is the whole interface the transports need (the pyserial URL
handler and the pty server share it): it parses the host's bytes as instruction packets, runs
them on the devices in wire order and returns the `Reply` packets with the time each one has
fully arrived at the host. Time is whatever the caller says (`now`, seconds on any monotonic
clock); the bus keeps its own cursor so that nothing happens before the wire allows:

    request on the wire : len(packet) * 10 / baud after max(now, end of the previous traffic)
    each reply          : starts Return Delay Time (+ injected delay) after the request ends,
                          or, in a BULK_READ, after the preceding device's reply ends
                          and lasts len(reply) * 10 / baud.

BULK_READ chaining, as on the real bus (docs/hardware.md, "The bulk-read chain"): each device
in the request sends its reply when the reply of the device listed before it has gone by. A
device that sends nothing (not on the bus, vanished, unpowered, deaf at another baud rate,
Status Return Level 0, or its reply dropped by fault injection) therefore stalls every device
listed after it: they never answer that request. A reply corrupted by fault injection was intact
on the bus (the corruption models the host's receive path), so the chain goes on after it. The
CM-730 behaves as its firmware does (darwind.sim.devices.CM730Board): listed after a device
that stays silent, it answers nothing and ignores the bus until 100 ms pass without a status
byte; if the awaited packet comes later, it answers its old read then.

Broadcast instructions get no reply; SYNC_WRITE never does. An instruction with a bad checksum
is not executed; the addressed device answers it with the CHECKSUM bit (no data) if its Status
Return Level would let it answer that instruction. Two devices with one ID both execute what is
sent to that ID and answer at once; their replies collide (bytes AND-ed, a dominant 0) as they
would on the wire. An incomplete instruction is dropped after `SimConfig.rx_idle_ms` of silence.

The body: by default the servos follow their own first-order model (darwind.sim.devices) and the
feet the kinematic load model (darwind.sim.feet); a `Body` (darwind.sim.body) plugged in instead
(the MuJoCo robot, which darwind.sim.build.build_robot makes when `SimConfig.physics` asks for
it) moves the joints and feeds the IMU and the FSR boards, behind the same devices and the same
bus. The devices see the robot only through their `Mount` (darwind.sim.devices). Its clock is the
bus's: each SYNC_WRITE and each BULK_READ (the two transactions of the host's cycle) first
brings the body to the request's time with the commands the registers held until then
(lockstep: nothing moves between cycles, so with a simulated clock a run is deterministic and
as fast as the CPU allows). A wall-clock body also moves on between requests, once the host has
begun its cycle (until then it stands where it was put, as the lockstep one does): the
transport calls `tick` when nothing arrives (a robot left alone still falls over).

With a camera (`SimConfig.camera_socket`: build_robot serves the physics body's head camera on
that Unix socket, darwind.sim.camera.CameraServer), each time the body moves the camera takes
the frames that are due by its simulated time; `close` stops serving.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass
from typing import TYPE_CHECKING, Sequence

from darwind.cpg.conventions import JOINTS as LEG_JOINTS
from darwind.cpg.conventions import SIDES
from darwind.robot.convert import ServoMap
from darwind.robot.joints import LEFT, RIGHT, SERVO_IDS, leg_joint
from darwind.sim.body import Body
from darwind.sim.config import ALL, Rate, SimConfig
from darwind.sim.devices import (DEFAULT_FIRMWARE, ROBOT_BPS, CM730Board, Device, FSRBoard, Mount,
                                 MX28Servo, baud_register_for)
from darwind.sim.feet import FSRReading, foot_loads, fsr_reading
from protocol.errors import StatusError
from protocol.packet import (BITS_PER_BYTE, BROADCAST_ID, Corrupt, Instruction, Packet,
                             PacketParser, encode_packet)
from protocol.tables import fsr as fsr_table

if TYPE_CHECKING:
    from darwind.sim.camera import CameraServer

_OVERHEAD = 6           # FF FF ID LEN CODE .. CHECKSUM
_BROADCAST_EFFECTS = (Instruction.WRITE, Instruction.REG_WRITE, Instruction.ACTION)
_CYCLE = (Instruction.SYNC_WRITE, Instruction.BULK_READ)   # the host's cycle: a body moves on


@dataclass(frozen=True, slots=True)
class Reply:
    """A status packet on its way to the host: its bytes, when they have all arrived, from whom."""

    at: float
    data: bytes
    device_id: int


class ManualClock:
    """A clock that moves only when told: inject it for deterministic tests."""

    def __init__(self, start: float = 0.0) -> None:
        self.now = start

    def __call__(self) -> float:
        return self.now

    def advance(self, seconds: float) -> float:
        """Move the clock forward; return the new time."""
        self.now += seconds
        return self.now

    def sleep(self, seconds: float) -> None:
        """``time.sleep`` on this clock: the time passes at once."""
        self.now += seconds


class SimulatedRobot:
    """20 MX-28 (IDs 1-20), the CM-730 (200) and the FSR boards (111 right, 112 left) on one bus;
    the boards are optional, as on the robot, and may carry another ID or bit rate (options
    ``feet``, ``fsr_id``, ``fsr_baud``).

    Not thread-safe: one transport drives it (the URL port under its lock, the pty server in its
    one thread). Tests may change `faults` and device state between calls.
    """

    def __init__(self, config: SimConfig | None = None, *, start: float = 0.0,
                 baudrate: float = 1_000_000, body: Body | None = None,
                 camera: CameraServer | None = None) -> None:
        """The robot's devices as `config` says; `body` moves it (None: the servos' own model
        and the kinematic feet) and `camera` serves the body's head camera. This assembles what
        it is given and builds neither: darwind.sim.build.build_robot makes them from `config`."""
        self.config = config if config is not None else SimConfig()
        self._rx_idle = self.config.rx_idle_ms * 1e-3
        if self.config.physics and body is None:
            raise ValueError("the simulator options ask for the physics body (physics, slope, "
                             "ball, camera_socket): build the robot with "
                             "darwind.sim.build_robot, which makes it, or give body=")
        if self.config.camera_socket and camera is None:
            raise ValueError("camera_socket: build the robot with darwind.sim.build_robot, "
                             "which serves the head camera there, or give camera=")
        self.body = body
        self.camera = camera      # the head camera's frames, on a Unix socket
        self.faults = self.config.faults
        self.start = start
        self.baudrate = baudrate          # the host's bit rate; devices at another one are deaf
        self._power_on_at: float | None = None
        self._cycling = False      # the host has sent a cycle request: a wall-clock body runs
        mount = Mount(start, self.config.voltage, self.faults, self.powered, self.ids_changed, body)
        self.servos: dict[int, MX28Servo] = {
            i: MX28Servo(mount, i, self.config.firmware.get(i, DEFAULT_FIRMWARE))
            for i in SERVO_IDS}
        self._servo_order = tuple(self.servos.values())   # IDs 1..20, as a body reads them
        self.cm730 = CM730Board(mount, self.set_power, imu_noise=self.config.imu_noise,
                                seed=self.config.seed)
        places = {RIGHT: fsr_table.RIGHT_ID, LEFT: fsr_table.LEFT_ID}
        self.fsr: dict[str, FSRBoard] = {}       # the boards fitted, by side
        for side in self.config.feet:
            board = self.fsr[side] = FSRBoard(mount, side, places[side], self.foot_reading)
            board.set("id", self.config.fsr_id.get(side, places[side]))
            board.set("baud_rate", baud_register_for(self.config.fsr_baud.get(side, ROBOT_BPS)))
        self.devices: tuple[Device, ...] = (*self.servos.values(), self.cm730,
                                            *self.fsr.values())
        self._legs: dict[str, ServoMap] = {}   # by the joint table's side (RIGHT, LEFT)
        for letter in SIDES:
            joints = [leg_joint(letter, name) for name in LEG_JOINTS]
            self._legs[joints[0].side] = ServoMap(joints, {})
        self._fault_rng = random.Random(f"{self.config.seed}/faults")
        self._fsr_rng = random.Random(f"{self.config.seed}/fsr")
        self._replies_sent: dict[tuple[str, int], int] = {}
        self._by_id: dict[int, list[Device]] | None = None   # rebuilt when an ID register changes
        self._parser = PacketParser(status=False)
        self._bus_free = start
        self._last_rx = start
        if self.config.power:
            self.cm730.set("dxl_power", 1)
            self._power_on_at = start - self.config.boot_s
        for robot_id, name, value in self.config.leftover:
            for device in self.devices:
                if robot_id in (ALL, device.robot_id) and name in device.table:
                    device.leave(name, value)

    # --- state -----------------------------------------------------------------------------

    @property
    def byte_time(self) -> float:
        """Seconds one byte takes on the wire."""
        return BITS_PER_BYTE / self.baudrate

    def powered(self, t: float) -> bool:
        """Whether the servos and FSR boards are powered and booted at `t`."""
        return self._power_on_at is not None and t >= self._power_on_at + self.config.boot_s

    def set_power(self, on: bool, t: float) -> None:
        """The CM-730 switched DXL power: boot the servos and boards, or cut them."""
        if on == (self._power_on_at is not None):
            return
        self.advance(t)
        self._power_on_at = t if on else None
        if on:
            for device in self.devices:
                if device is not self.cm730:
                    device.power_on(t)

    def ids_changed(self) -> None:
        """A device's ID register changed (WRITE, RESET): look devices up afresh."""
        self._by_id = None

    def port_present(self, now: float) -> bool:
        """Whether the USB port exists at `now` (fault injection can unplug it)."""
        return not self.faults.unplugged(now - self.start)

    def on_bus(self, device: Device, t: float) -> bool:
        """Whether the device hears the host and can answer at `t`."""
        if device is not self.cm730 and not self.powered(t):
            return False
        return not self.faults.vanished(device.robot_id, t - self.start) and \
            device.hears(self.baudrate)

    def advance(self, t: float, cycle: bool = False) -> None:
        """Advance every servo's physical state to `t`; a `cycle` request (SYNC_WRITE,
        BULK_READ) or a wall-clock body first brings the body there."""
        body = self.body
        self._cycling = self._cycling or cycle
        if body is not None and (cycle or (body.wall_clock and self._cycling)):
            body.advance(t, self._servo_order)
            if self.camera is not None:
                self.camera.advanced(t)
        for servo in self.servos.values():
            servo.update(t)

    def close(self) -> None:
        """Release what the robot holds outside the process's memory: the camera's socket."""
        if self.camera is not None:
            self.camera.close()
            self.camera = None

    def tick(self, now: float) -> float:
        """No traffic: let a wall-clock body move on to `now`; return when to tick next (inf:
        not before the next request: the body is lockstep or absent, or the host has not begun
        its cycle yet)."""
        body = self.body
        if body is None or not body.wall_clock or not self._cycling:
            return math.inf
        self.advance(now)
        return now + body.tick_s

    def leg_angles(self, side: str) -> dict[str, float]:
        """One leg's joint-space angles (degrees) from where its servos physically are."""
        legs = self._legs[side]
        out = [0.0] * len(LEG_JOINTS)
        legs.decode([self.servos[i].position for i in legs.ids], out)
        return dict(zip(LEG_JOINTS, out))

    def foot_reading(self, side: str, t: float) -> FSRReading:
        """What the FSR board under one foot measures at `t`."""
        self.advance(t)
        if self.body is not None:
            return self.body.fsr(side)
        loads = foot_loads(self.leg_angles(RIGHT), self.leg_angles(LEFT))
        return fsr_reading(side, loads[side], self.config.fsr_noise, self._fsr_rng)

    # --- the bus ---------------------------------------------------------------------------

    def handle(self, data: bytes, now: float) -> list[Reply]:
        """Take the host's bytes written at `now`; return the replies they cause, in order."""
        replies: list[Reply] = []
        t = max(now, self._bus_free)
        if self._parser.pending and now - self._last_rx > self._rx_idle:
            for item in self._parser.flush():
                t = self._run(item, t, replies)
        self._last_rx = now
        for item in self._parser.feed(data):
            t = self._run(item, t, replies)
        self._bus_free = t
        return replies

    def _run(self, item: Packet | Corrupt, t: float, replies: list[Reply]) -> float:
        """Execute one parsed instruction that started on the wire at `t`; return bus-free time."""
        if isinstance(item, Corrupt):
            t += len(item.raw) * self.byte_time
            if item.reason == "checksum" and item.id != BROADCAST_ID:
                code = item.raw[4]
                devices = [d for d in self._addressed(item.id, t) if d.answers(code)]
                t = self._reply(devices, {d: (StatusError.CHECKSUM, b"") for d in devices}, t,
                                replies) or t
            return t
        t += (len(item.params) + _OVERHEAD) * self.byte_time
        code, params = item.code, item.params
        self.advance(t, cycle=item.id == BROADCAST_ID and code in _CYCLE)
        if item.id == BROADCAST_ID:
            if code == Instruction.SYNC_WRITE:
                self._sync_write(params, t)
            elif code == Instruction.BULK_READ:
                return self._bulk_read(params, t, replies)
            elif code == Instruction.RESET:
                for device in self._addressed(BROADCAST_ID, t):
                    device.reset(t)
            elif code in _BROADCAST_EFFECTS:     # a broadcast PING or READ does nothing
                for device in self._addressed(BROADCAST_ID, t):
                    device.execute(code, params, t)
            return t
        devices = self._addressed(item.id, t)
        if code == Instruction.RESET:   # the reply leaves before the device resets
            answering = [d for d in devices if d.answers(code)]
            end = self._reply(answering, {d: (0, b"") for d in answering}, t, replies)
            for device in devices:
                device.reset(t)
            return end or t
        results = {d: d.execute(code, params, t) for d in devices}
        answering = [d for d in devices if d.answers(code)]
        end = self._reply(answering, results, t, replies)
        if end is not None and self.cm730.owes_reply:   # it waited for this packet: its late
            end = self._reply([self.cm730], {self.cm730: self.cm730.pending_reply(end)},
                              end, replies)              # answer to an earlier bulk read
        return end or t

    def _addressed(self, device_id: int, t: float) -> list[Device]:
        """The devices on the bus at `t` that take an instruction sent to `device_id` (not the
        CM-730 while its firmware is stuck in a bulk read's wait)."""
        candidates: Sequence[Device]
        if device_id == BROADCAST_ID:
            candidates = self.devices
        else:
            if self._by_id is None:
                self._by_id = {}
                for device in self.devices:
                    self._by_id.setdefault(device.id, []).append(device)
            candidates = self._by_id.get(device_id, ())
        cm730 = self.cm730
        return [d for d in candidates
                if self.on_bus(d, t) and not (d is cm730 and cm730.blocked(t))]

    def _sync_write(self, params: bytes, t: float) -> None:
        if len(params) < 2:
            return
        address, length = params[0], params[1]
        body = params[2:]
        if length < 1 or len(body) % (length + 1):
            return
        for k in range(0, len(body), length + 1):
            for device in self._addressed(body[k], t):
                device.write(address, body[k + 1:k + 1 + length], t)

    def _bulk_read(self, params: bytes, t: float, replies: list[Reply]) -> float:
        if len(params) < 4 or params[0] != 0 or (len(params) - 1) % 3:
            return t
        entries = [tuple(params[k:k + 3]) for k in range(1, len(params), 3)]  # (len, id, addr)
        cm730 = self.cm730
        for p, (length, device_id, address) in enumerate(entries):
            if p and device_id == cm730.id and cm730 in self._addressed(device_id, t) \
                    and cm730.answers(Instruction.BULK_READ):
                # listed after another device: its firmware waits for that one's packet
                cm730.await_status(entries[p - 1][1], address, length, t)
        after = t
        for length, device_id, address in entries:
            devices = [d for d in self._addressed(device_id, after)
                       if d.answers(Instruction.BULK_READ)]
            results = {}
            for device in devices:
                device.refresh(after)
                results[device] = device.read(address, length)
            if cm730.owes_reply:   # the packet it waited for just went by: it answers now
                results[cm730] = cm730.pending_reply(after)
                if cm730 not in devices:
                    devices.append(cm730)
            end = self._reply(devices, results, after, replies)
            if end is None:
                break            # nobody sent the packet the next device waits for
            after = end
        if cm730.owes_reply:       # it waited for the last packet of the chain (unless dropped)
            after = self._reply([cm730], {cm730: cm730.pending_reply(after)}, after,
                                replies) or after
        return after

    def _reply(self, devices: list[Device], results: dict[Device, tuple[int, bytes]],
               after: float, replies: list[Reply]) -> float | None:
        """Send each device's status packet `after` the preceding traffic; return its end."""
        sent: list[tuple[float, bytes, Device]] = []
        for device in devices:
            if self._fires("drop", device):
                continue
            error, data = results[device]
            packet = bytearray(encode_packet(device.id, device.condition(after) | error, data))
            if self._fires("corrupt", device):
                packet[self._fault_rng.randrange(len(packet))] ^= self._fault_rng.randrange(1, 256)
            start = (after + device.return_delay_s() + self.config.turnaround_s(device.robot_id)
                     + self.faults.delay_s(device.robot_id))
            sent.append((start + len(packet) * self.byte_time, bytes(packet), device))
        if not sent:
            return None
        for end, _, device in sent:
            self.cm730.hear(device.id, end)
        if len(sent) == 1:
            end, data, device = sent[0]
            replies.append(Reply(end, data, device.id))
            return end
        width = max(len(p) for _, p, _ in sent)
        merged = bytearray(b"\xff" * width)
        for _, data, _ in sent:
            for i, byte in enumerate(data):
                merged[i] &= byte
        end = max(e for e, _, _ in sent)
        replies.append(Reply(end, bytes(merged), sent[0][2].id))
        return end

    def _fires(self, kind: str, device: Device) -> bool:
        table: dict[int, Rate] = getattr(self.faults, kind)
        rate = table.get(device.robot_id) or table.get(ALL)
        if rate is None:
            return False
        key = (kind, device.robot_id)
        count = self._replies_sent.get(key, 0) + 1
        self._replies_sent[key] = count
        return rate.fires(count, self._fault_rng)
