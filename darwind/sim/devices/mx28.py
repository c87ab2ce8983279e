"""The simulated MX-28: a position servo with a first-order, rate-limited approach to its goal."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from darwind.sim.devices.base import Device, Mount
from protocol.errors import StatusError
from protocol.tables.mx28 import MIN_FIRMWARE, RESOLUTION, mx28_table

if TYPE_CHECKING:
    from darwind.sim.body import Body

# Servo model (documented choices, not datasheet facts where so marked).
MX28_MAX_RPM_AT_12V = 55.0   # datasheet no-load speed at 12 V (50 at 11.1 V, 67 at 14.8 V)
RATE_AT_P32 = 40.0           # 1/s: first-order approach to the goal at P = 32 (tau = 25 ms); choice
# The rate is Kp / (DAMPING + Kd), with Kp = P / 8 and Kd = D * 4 / 1000 (the e-Manual's gain
# conversions): DAMPING makes it RATE_AT_P32 at P 32, D 0, and the D gain slows the approach.
DAMPING = (32 / 8) / RATE_AT_P32
LOAD_PER_COUNT = 10.0        # present-load units per count of position error at P = 32; choice
HEATING_AT_FULL_LOAD = 30.0  # degC above ambient at a sustained full load; choice
THERMAL_TAU_S = 300.0        # winding temperature time constant; choice
DIRECTION_BIT = 0x400        # present speed/load: bit 10 set = CW (counts falling)
WORD_MAX = 0x3FF             # magnitude of present speed/load (10 bits)
DEFAULT_FIRMWARE = mx28_table()["firmware_version"].default_value  # 30 (0x1E), the framework's


class MX28Servo(Device):
    """An MX-28 position servo with a first-order, rate-limited approach to its goal.

    Model (choices documented in the module constants): with torque on, the position moves
    toward the goal at rate k = Kp / (DAMPING + Kd) per second (Kp = P / 8, Kd = D * 4 / 1000:
    RATE_AT_P32 at P 32, D 0; a D gain damps the approach), never faster than the speed limit:
    Moving Speed (0.114 rpm per unit) or, at 0 ("no speed control") and above it, the motor's
    no-load speed, 55 rpm at 12 V scaled with the supply; nor faster than the effort Torque
    Limit allows: the drive is the P-scaled error, capped at the limit. The integration is
    exact (linear while rate-limited, then exponential). P = 0 or Torque Limit 0 holds nothing.
    The I gain is kept and has nothing to act on: without gravity this model leaves no steady
    error. With torque off the joint stays where it is. Present load is the P-scaled position
    error (saturating at Torque Limit), present speed the model's velocity, and the temperature
    rises toward ambient + HEATING_AT_FULL_LOAD * load with THERMAL_TAU_S.

    With a body in the mount (`Mount.body`, e.g. the MuJoCo one) the joint
    is the body's: present position, speed and load are what the body reports, the registers
    (goal, P gain, torque enable and limit) are what the body's actuator obeys; Moving Speed
    and the D and I gains then act only through the body's own servo model, which ignores them.
    """

    def __init__(self, mount: Mount, servo_id: int, firmware: int = DEFAULT_FIRMWARE) -> None:
        # firmware older than darwind accepts still runs, with the oldest table described
        super().__init__(mount, mx28_table(max(firmware, MIN_FIRMWARE)), servo_id, firmware)
        table = self.table
        self.position = float(self.get("present_position"))  # counts, the physical angle
        self.velocity = 0.0                                    # counts/s
        self.temperature = float(table["present_temperature"].default_value)
        self._ambient = self.temperature
        self._rpm_unit = table["moving_speed"].scale
        self._speed_unit_counts = self._counts_per_s(table["present_speed"].scale)
        self._t = mount.start
        self._stale = True   # registers to be rewritten from the model at the next update

    def leave(self, name: str, value: int) -> None:
        super().leave(name, value)
        self._stale = True

    def _counts_per_s(self, rpm: float) -> float:
        return rpm * RESOLUTION / 60.0

    def speed_limit(self, t: float) -> float:
        """The fastest the servo moves at bus time `t`, counts/s."""
        max_rpm = MX28_MAX_RPM_AT_12V * self.mount.supply(t) / 12.0
        setting = self.get("moving_speed") * self._rpm_unit
        return self._counts_per_s(min(setting, max_rpm) if setting else max_rpm)

    def torque_active(self, t: float) -> bool:
        """Whether the motor holds its goal at `t` (powered, enabled, some torque allowed)."""
        return (self.mount.powered(t) and self.get("torque_enable") == 1
                and self.get("torque_limit") > 0)

    def condition(self, t: float) -> int:
        bits = super().condition(t)
        if self.temperature > self.get("temperature_limit"):
            bits |= StatusError.OVERHEATING
        volts = self.mount.supply(t) * 10
        if not self.get("min_voltage_limit") <= volts <= self.get("max_voltage_limit"):
            bits |= StatusError.INPUT_VOLTAGE
        return bits

    def update(self, t: float) -> None:
        dt = t - self._t
        if dt <= 0:
            return
        self._t = t
        body = self.mount.body
        if body is not None:    # a physical body moves the joint: present state is what it says
            load = self._publish_body(body)
        else:
            active = self.torque_active(t)
            gain = self.get("p_gain")
            k = (gain / 8.0) / (DAMPING + self.get("d_gain") * 0.004)
            goal = self.get("goal_position")
            error = goal - self.position
            moving = active and k > 0 and error != 0
            if moving:
                # the drive is the P-scaled error, capped at Torque Limit: so is the speed
                capped = k * self.get("torque_limit") / (LOAD_PER_COUNT * gain / 32.0)
                self._approach(goal, error, k, min(self.speed_limit(t), capped), dt)
            else:
                self.velocity = 0.0
            # at rest, with nothing written and the windings at ambient, the registers stand
            if not (moving or self._stale or self.temperature != self._ambient):
                load = None
            else:
                load = self._publish(goal, gain if active else 0)
        if load is not None:
            self._stale = False
            target = self._ambient + HEATING_AT_FULL_LOAD * load / WORD_MAX
            self.temperature += (target - self.temperature) * (1 - math.exp(-dt / THERMAL_TAU_S))
            if abs(self.temperature - self._ambient) < 1e-3:
                self.temperature = self._ambient
            self.set("present_temperature", round(self.temperature))
        if self.condition(t) & self.get("alarm_shutdown"):
            self.set("torque_enable", 0)
            self.set("torque_limit", 0)

    def _approach(self, goal: int, error: float, k: float, vmax: float, dt: float) -> None:
        """Move toward the goal for dt: at vmax while k*|e| > vmax, then e decays as exp(-k t)."""
        sign = 1.0 if error > 0 else -1.0
        e = abs(error)
        knee = vmax / k                      # error below which the approach is exponential
        if e > knee:
            t_linear = (e - knee) / vmax
            if dt <= t_linear:
                e -= vmax * dt
                self.velocity = sign * vmax
                self.position = goal - sign * e
                return
            dt -= t_linear
            e = knee
        e *= math.exp(-k * dt)
        self.velocity = sign * k * e
        self.position = goal - sign * e

    def _publish_body(self, body: Body) -> int:
        """Write the present-state registers from the body's joint; return the load magnitude."""
        state = body.servo_state(self.robot_id)
        self.position = float(state.position)
        speed = state.speed & WORD_MAX
        self.velocity = (-1.0 if state.speed & DIRECTION_BIT else 1.0) * speed * \
            self._speed_unit_counts
        self.set("present_position", state.position)
        self.set("present_speed", state.speed)
        self.set("present_load", state.load)
        self.set("moving", 1 if speed else 0)
        return state.load & WORD_MAX

    def _publish(self, goal: int, gain: int) -> int:
        """Write the present-state registers (gain 0: no torque); return the load magnitude."""
        self.set("present_position", min(max(round(self.position), 0), RESOLUTION - 1))
        speed = min(WORD_MAX, round(abs(self.velocity) / self._speed_unit_counts))
        self.set("present_speed", speed | (DIRECTION_BIT if self.velocity < 0 and speed else 0))
        error = goal - self.position
        load = 0
        if gain:
            load = min(self.get("torque_limit"),
                       round(abs(error) * LOAD_PER_COUNT * gain / 32.0))
        self.set("present_load", load | (DIRECTION_BIT if error < 0 and load else 0))
        self.set("moving", 1 if speed else 0)
        return load

    def _written(self, start: int, end: int, t: float) -> int:
        error = super()._written(start, end, t)
        self._stale = True
        if not self._touches("goal_position", start, end):
            return error
        cw, ccw = self.get("cw_angle_limit"), self.get("ccw_angle_limit")
        goal = self.get("goal_position")
        if (cw or ccw) and not cw <= goal <= ccw:
            self.set("goal_position", min(max(goal, cw), ccw))
            return error | StatusError.ANGLE_LIMIT
        return error

    def reset(self, t: float) -> None:
        super().reset(t)
        self._settle()

    def power_on(self, t: float) -> None:
        super().power_on(t)
        self._settle()

    def _settle(self) -> None:
        """After a reset or a boot: the goal is where the joint is, torque off, at rest."""
        self._stale = True
        self.set("goal_position", round(self.position))
        self.velocity = 0.0
        self._publish(self.get("goal_position"), 0)
        self.set("present_temperature", round(self.temperature))
