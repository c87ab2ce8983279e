"""The battery, as the loop acts on it: the low_voltage fault while it is low, and the cut-off's
sequence once it trips: the walk finishes its step, the robot crouches, its torque goes off.

The sequence is a small state machine stepped once a cycle (`next_step`); it says what the loop
must do (crouch now, torque off now) and the loop does it, so that a fall or an estop meanwhile
is taken as it comes and the sequence goes on from there.
"""

from __future__ import annotations

import logging
import math
from typing import Callable

from darwind.behaviour.battery import CLEARED, TRIPPED, BatteryConfig, BatteryMonitor
from darwind.loop.commands import CommandError
from darwind.loop.faults import LOW_VOLTAGE, Faults
from darwind.loop.modes import SAFE, STARTING, Mode

log = logging.getLogger("darwind.loop")   # the loop's log lines keep the loop's name

# Where the sequence is (CutOff.stage), and what next_step asks the loop to do.
NONE, STOPPING, CROUCHING, OFF = range(4)
NOTHING, CROUCH, TORQUE_OFF = range(3)


class CutOff:
    """The battery monitor (`battery`) and what its verdicts mean for the loop."""

    def __init__(self, config: BatteryConfig, faults: Faults, dt: float, timeout_s: float,
                 clock: Callable[[], float]) -> None:
        """`timeout_s`: the longest wait for the walk to ramp down (the shutdown's);
        `clock`: the loop's."""
        self.config = config
        self.battery = BatteryMonitor(config)
        self.faults = faults
        self.dt = dt
        self.timeout_s = timeout_s
        self.clock = clock
        self.stage = NONE
        self._deadline = 0.0          # the walk's ramp-down waited for until then
        self._low_shown = math.nan    # the voltage the low_voltage fault's text shows

    def read(self, reading: float | None, cycles: int = 1) -> bool:
        """This cycle's battery reading (None: no fresh one), `cycles` periods after the last
        (more than 1 after skipped deadlines): the low_voltage fault up or down, the cut-off
        tripped (True: the loop stops the walk) or cleared (at resume_v)."""
        battery = self.battery
        news = battery.step(reading, self.dt * cycles)
        if battery.low and battery.volts is not None:   # (low only on a reading)
            shown = round(battery.volts, 1)
            if shown != self._low_shown:        # a new text only when the figure changes
                self._low_shown = shown
                self.faults.raise_("low_voltage", f"battery at {shown:.1f} V")
        elif self.faults.bits & LOW_VOLTAGE:
            self._low_shown = math.nan
            self.faults.clear("low_voltage")
        if news == TRIPPED:
            c = self.config
            self.faults.raise_("battery_cutoff", f"battery at {battery.volts:.1f} V, under the "
                               f"{c.cutoff_v:g} V cut-off for {c.cutoff_hold_s:g} s: the walk "
                               "finishes its step, the robot crouches and its torque goes off; "
                               "charge the battery or plug in the supply (the cut-off clears at "
                               f"{c.resume_v:g} V)")
            self.stage = STOPPING
            self._deadline = self.clock() + self.timeout_s
            return True
        if news == CLEARED:
            self.faults.clear("battery_cutoff")
            self.stage = NONE
            log.warning("battery at %.1f V: the cut-off is over; START or `mode idle` stands "
                        "the robot up", battery.volts)
        return False

    def next_step(self, mode: Mode, stopped: bool, moving: bool, torque: bool) -> int:
        """The sequence's step this cycle (call while `stage` is not NONE): CROUCH once the
        walk has ramped down (or the robot was only standing up, or the wait is over), then,
        in the safe state with the crouch done, TORQUE_OFF (if it is on); else NOTHING."""
        if self.stage == STOPPING:
            crouch = mode is not SAFE and (mode is STARTING or stopped
                                           or self.clock() > self._deadline)
            if crouch or mode is SAFE:
                self.stage = CROUCHING
            return CROUCH if crouch else NOTHING
        if self.stage == CROUCHING and not moving:
            self.stage = OFF
            return TORQUE_OFF if torque else NOTHING
        return NOTHING

    def crouch_again(self) -> None:
        """After a reconnect under the cut-off: crouched (the safe state's move), then limp."""
        if self.battery.cutoff:
            self.stage = CROUCHING

    def refuse_walk(self) -> None:
        """CommandError if the battery is under the cut-off: no walk, motion or stand-up."""
        battery, c = self.battery, self.config
        if battery.cutoff:
            raise CommandError(f"the battery cut-off holds (it tripped under {c.cutoff_v:g} V; "
                               f"now {battery.volts:.1f} V): charge the battery or plug in the "
                               f"supply; it clears at {c.resume_v:g} V")
        if battery.below_cutoff:
            raise CommandError(f"the battery reads {battery.volts:.1f} V, under the "
                               f"{c.cutoff_v:g} V cut-off: charge it or plug in the supply")
