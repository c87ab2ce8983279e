"""The real-time loop: the imperative shell around the pure parts, one 8 ms cycle at a time.

Each cycle (the README's "How it is built" says the same in short):

1. wait for the absolute deadline (darwind.ticker);
2. one BULK_READ, folded into the sensor frame (darwind.robot.body);
3. apply the commands that arrived (darwind.mailbox.Inbox: closures run here, on the loop's
   thread, so nothing else ever touches the loop's state); supervise (fall, stale devices,
   servo error bits); behave (mode: idle, walk, ball following, head, safe, a motion:
   darwind.motion.player); step the CPG;
4. one SYNC_WRITE of goal positions (other writes only when something changed: torque, gains);
5. publish one telemetry record to the ring; ping the systemd watchdog.

Only this module knows about time. Faults never raise out of a cycle: they set fault bits and
move the robot to a safe behaviour. Two things do end `run`: the port vanishing (PortGone: the
daemon reopens it and starts again in a safe state) and a stop request (SIGTERM: walking stops,
the robot crouches, `run` returns). A later `run` (after a reconnect) keeps the time base: the
telemetry's time and cycle numbers go on, the gap shows as missing cycles, not as overruns.
"""

from __future__ import annotations

import gc
import logging
import math
import threading
import time
from dataclasses import dataclass
from typing import Any, Callable, Mapping

from darwind.behaviour.ball_follow import BallFollowConfig, BallFollower
from darwind.behaviour.battery import CLEARED, TRIPPED, BatteryConfig, BatteryMonitor
from darwind.behaviour.buttons import (BEGIN, BUSY, EVENTS as BUTTON_EVENTS, MODE as MODE_PRESS,
                                       STAND_UP, START_LONG, STOP, ButtonConfig, Buttons,
                                       ModeMenu, menu_motion, start_action)
from darwind.behaviour.fall import NONE as NOT_FALLEN, FallDetector, FallThresholds
from darwind.behaviour.head import HeadConfig, HeadTracker, clamp
from darwind.behaviour.leds import LedConfig, Leds, eye_state
from darwind.bus import Bus, PortGone
from darwind.cpg import Cpg
from darwind.cpg.params import load_preset
from darwind.gait import (ENGINE_TITLES, ENGINES, WALK_COMMAND, GaitEngine, set_walk_params,
                          walk_params)
from darwind.mailbox import Inbox, Latest
from darwind.motion.getup import UPRIGHT
from darwind.motion.library import load_motions
from darwind.motion.model import Motion
from darwind.motion.player import DONE, GETUP, RUNNING, SETTLING, MotionPlayer
from darwind.robot.body import BodyIO
from darwind.robot.joints import BY_NAME, CPG_TARGET_JOINTS
from darwind.robot.postures import POSTURES
from darwind.startup import ServoSetup, gains_frame
from darwind.systemd_notify import Notifier
from darwind.telemetry.record import EVENT_BITS, FAULT_BITS, MODES, SLOTS, blank_values
from darwind.telemetry.ring import TelemetryRing
from darwind.ticker import Ticker
from darwind.vision.observation import Observation, Status
from darwind.zmp import ZmpWalker
from protocol import instructions
from protocol.errors import StatusError
from protocol.tables import cm730 as cm730_table

log = logging.getLogger(__name__)

# A plain int: `int & IntFlag` goes through enum's Python-level operators (µs per servo).
STOP_BITS = int(StatusError.OVERLOAD | StatusError.OVERHEATING | StatusError.INPUT_VOLTAGE
                | StatusError.ANGLE_LIMIT)
MODE_CODE = {name: i for i, name in enumerate(MODES)}
USER_MODES = ("idle", "walk", "ball_follow", "head_manual")
ENGINE_MOVE_S = 1.5   # a switch of engines moves the robot to the new one's stance this slowly
VISION_START_S = 10.0  # silence allowed before vision's first message (spawn, imports, open)
RECOVER = ("off", "command", "auto")   # after a fall: stay down, get up on `getup`, get up
AUTO_GETUPS = 3        # fall.recover auto: get-ups in a row without a command in between
STANCE_AFTER_MOTION_S = 0.5   # the shortest move from a motion's last pose to the stance


class CommandError(ValueError):
    """A command the loop cannot carry out in its present state; the message says why."""


@dataclass(frozen=True)
class LoopConfig:
    """How the loop runs and reacts: darwind.config fills it from daemon.yaml, where every
    default is."""

    rate_hz: float
    preset: str
    engine: str                          # the gait engine at start-up (darwind.gait.ENGINES)
    startup_move_s: float                # the slow move to the offset posture
    max_joint_speed_dps: float           # and no joint faster than this on the way
    stale_cycles: int                    # a device silent longer than this stops the walk
    safe_state: str                      # "crouch" or "torque_off"
    safe_move_s: float                   # time to reach the crouch in the safe state
    shutdown_timeout_s: float            # SIGTERM: longest wait for the walk to ramp down
    fall: FallThresholds
    head: HeadConfig
    ball_follow: BallFollowConfig
    servos: ServoSetup                   # start-up's gains; a motion's P gains start from them
    recover: str                         # after a fall: one of RECOVER
    buttons: ButtonConfig                # the CM-730's MODE and START
    leds: LedConfig                      # its LED panel, head and eyes
    battery: BatteryConfig               # the low-battery warning and the cut-off


@dataclass
class Move:
    """A timed, cosine-eased move of every joint from one posture to another."""

    start: list[float]
    end: list[float]
    duration: float
    t: float = 0.0

    def step(self, dt: float, out: list[float]) -> bool:
        """Write this cycle's posture into `out`; True once the move is complete."""
        self.t += dt
        s = (1.0 if self.t >= self.duration
             else 0.5 - 0.5 * math.cos(math.pi * self.t / self.duration))
        for i, (a, b) in enumerate(zip(self.start, self.end)):
            out[i] = a + (b - a) * s
        return s >= 1.0


class Loop:
    """The 125 Hz loop around one bus, one body and one of two gait engines: the CPG or the ZMP
    walker (darwind.gait), the one in use being ``gait``."""

    def __init__(self, bus: Bus, body: BodyIO, config: LoopConfig, *,
                 inbox: Inbox | None = None, vision: Latest[Observation] | None = None,
                 ring: TelemetryRing | None = None, notifier: Notifier | None = None,
                 on_ready: Callable[[], None] | None = None,
                 clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], None] = time.sleep,
                 motions: Mapping[str, Motion] | None = None) -> None:
        """`clock` and `sleep` are the ticker's (darwind.ticker): the monotonic clock on the robot;
        a simulated clock whose sleep moves time on runs the loop in lockstep with a simulator.
        `motions` are what motion.play and the get-up play (default: the shipped ones)."""
        self.bus = bus
        self.body = body
        self.config = config
        self.inbox = inbox if inbox is not None else Inbox()
        self.vision = vision if vision is not None else Latest()
        self.ring = ring if ring is not None else TelemetryRing()
        self.notifier = notifier if notifier is not None else Notifier({})
        self.on_ready = on_ready
        self.dt = 1.0 / config.rate_hz
        self.cpg = Cpg(load_preset(config.preset))
        self.zmp = ZmpWalker(dt=self.dt)   # both built here: the walker's gains take ms
        self.engines: dict[str, GaitEngine] = {"cpg": self.cpg, "zmp": self.zmp}
        if config.engine not in self.engines:
            raise ValueError(f"unknown gait engine {config.engine!r}; engines: "
                             f"{', '.join(ENGINES)}")
        self.gait: GaitEngine = self.engines[config.engine]
        self._engine_code = ENGINES.index(config.engine)   # telemetry's engine field
        self.preset = config.preset
        self._contact_from(body.calibration)
        self.feet_changed()
        self.fall = FallDetector(config.fall)
        self.head = HeadTracker(config.head)
        self.follower = BallFollower(config.ball_follow)
        self.mode = "starting"
        self.ready = False
        self.faults = 0
        self.fault_text: dict[str, str] = {}
        self.torque = True
        self.head_target = list(config.head.home_deg)
        self.stop_requested = threading.Event()
        self.ticker: Ticker | None = None
        self._clock, self._sleep = clock, sleep
        n = len(body.joints)
        self.targets = [0.0] * n
        self._slot = {j.id: k for k, j in enumerate(body.joints)}
        self._cpg_slots = tuple(self._slot.get(j.id, -1) for j in CPG_TARGET_JOINTS)
        self._head_slots = (self._slot.get(BY_NAME["head_pan"].id, -1),
                            self._slot.get(BY_NAME["head_tilt"].id, -1))
        self._rest = [POSTURES["crouch"][j.name] for j in body.joints]  # arms: walking angles
        self._posture: list[float] | None = None   # a fixed posture overriding the CPG
        self._move: Move | None = None
        self._values = blank_values()
        self._events = 0
        self._gait_cpu = 0.0
        self._held: tuple[tuple[str, ...], bool, bool] = ((), False, False)  # ZMP: what it held
        self._holding = False
        self._cycle_cpu = 0.0
        self._errors_seen: dict[int, int] = {}
        self._stale_seen: list[int] = []     # the silent devices the stale fault names
        self._after_start = "idle"          # the mode to take once standing
        self._arrived = False               # ball following has the ball at the feet
        self._shutdown_deadline: float | None = None   # set by the shutdown's first cycle
        self._reported: tuple[str, int] | None = None  # (mode, faults) systemd was last told
        self._observation: Observation | None = None   # this cycle's new vision message
        self._set_gaze: Callable[[float, float], None] | None = None  # set by attach_camera
        self._gaze_sent = (math.nan, math.nan)
        self._vision_silence = 0.0
        self._vision_heard = False
        self.vision_frames = 0   # frames vision has reported on (ball or not), for `status`
        self.devices: dict[int, Any] = {}       # start-up's devices (their gain registers)
        self.motions = motions if motions is not None else load_motions().motions
        self._base_gains = tuple(config.servos.gains(j.limb)[0] for j in body.joints)
        self._gains_sent = self._base_gains     # the P gains the servos hold
        self.player = MotionPlayer(self.motions, body.joints, config.max_joint_speed_dps,
                                   config.servos.p_gain, self._base_gains)
        self._motion_from = "idle"              # the mode a motion returns to
        self._auto_getups = 0                   # fall.recover auto: get-ups since a command
        self.buttons = Buttons(config.buttons)
        self.menu = ModeMenu(config.buttons.modes)
        self.leds = Leds(config.leds)
        self.battery = BatteryMonitor(config.battery)
        self._cutoff = _CUT_NONE            # where the battery cut-off's sequence is
        self._cutoff_deadline = 0.0         # the walk's ramp-down waited for until then
        self._low_shown = math.nan          # the voltage the low_voltage fault's text shows

    def _contact_from(self, calibration: Any) -> None:
        """Phase regulation's foot-contact levels come from the FSR calibration."""
        for name, value in calibration.fsr.cpg_params().items():
            self.cpg.set(name, value)

    def feet_changed(self) -> None:
        """The body reads the foot boards or not (start-up, a reconnect): without them phase
        regulation has nothing to act on and stays off; the walk runs open loop."""
        if not self.body.feet:
            self.cpg.set("regulation", False)

    def _no_regulation_without_feet(self, values: Mapping[str, Any]) -> None:
        """Refuse to switch phase regulation on when the body has no foot boards."""
        if not self.body.feet and any(v for k, v in values.items()
                                      if k == "regulation" or k.startswith("reg_")):
            raise CommandError("phase regulation needs the foot boards, and none answered at "
                               "start-up: " + (self.body.feet_note or "feet: off"))

    def apply_calibration(self, calibration: Any) -> None:
        """A new calibration from the next cycle on: offsets, sensor scales, contact levels."""
        self.body.calibrate(calibration)
        self._contact_from(calibration)

    # ---- postures -----------------------------------------------------------------------------

    def stance(self) -> list[float]:
        """The standing posture: the gait engine's on the legs (the CPG's offsets, the ZMP
        walker's stance), the walking arms, head home."""
        out = list(self._rest)
        for slot, angle in zip(self._cpg_slots, self.gait.offset_posture()):
            if slot >= 0:
                out[slot] = angle
        pan, tilt = self._head_slots
        if pan >= 0:
            out[pan], out[tilt] = self.config.head.home_deg
        return out

    def move_to(self, end: list[float], min_duration: float, limited: bool = True) -> None:
        """Start a move from the present targets to `end` taking `min_duration`, longer if
        `limited` and a joint would go faster than max_joint_speed_dps (the cosine ease peaks at
        pi/2 times the mean speed, so the widest joint's move gets that much longer)."""
        start = list(self.targets)
        widest = max((abs(b - a) for a, b in zip(start, end)), default=0.0)
        slowest = math.pi / 2 * widest / self.config.max_joint_speed_dps if limited else 0.0
        self._move = Move(start, list(end), max(min_duration, slowest, self.dt))

    def begin(self, measured: list[float], stay_safe: bool = False) -> None:
        """Start-up: hold where the servos are, then move slowly to the standing posture. With
        `stay_safe` (the port came back while the robot was in its safe state: fallen, estop)
        take the safe state again from where the servos are instead of standing up."""
        self.targets[:] = measured
        stay_safe = stay_safe or self.player.getting_up   # the robot is on the floor
        self.player.abort("the port was lost")
        self._gains_sent = self._base_gains     # what bring-up has just written
        self.leds.forget()                  # a board that lost its power lost its LEDs
        if stay_safe:
            self.enter_safe("the port came back while in the safe state")
            if self.battery.cutoff:         # under the cut-off: crouched, then limp again
                self._cutoff = _CUT_CROUCHING
            if self._move is None:          # limp: already where the safe state wants it
                self._clear("port_lost")
            return
        self.mode = "starting"
        self.move_to(self.stance(), self.config.startup_move_s)

    # ---- the cycle ----------------------------------------------------------------------------

    def run(self, max_cycles: int | None = None,
            until: Callable[[], bool] | None = None) -> str:
        """Run cycles until a stop request (returns "stopped"), `max_cycles` or, checked after
        each cycle, `until()` is true ("done").

        PortGone propagates at once (nothing can be written to a port that is gone): the daemon
        reopens it. Any other exception also propagates, after `safe_now` has tried to leave the
        robot safe.
        """
        gc.collect()
        gc.freeze()        # everything built so far is immortal: collections stay short
        gc.disable()       # and happen only when the loop chooses (idle time after a cycle)
        self.ticker = ticker = _next_ticker(self.ticker, self.dt, self._clock, self._sleep)
        try:
            cycles = 0
            while True:
                ticker.wait()
                self.cycle()
                cycles += 1
                if self.stop_requested.is_set() and self._shutdown_step():
                    return "stopped"
                if (max_cycles is not None and cycles >= max_cycles) or (until is not None
                                                                         and until()):
                    return "done"
                if gc.get_count()[0] > 5000 and ticker.deadline + self.dt - self._clock() > 0.004:
                    gc.collect(0)
        except (KeyboardInterrupt, PortGone):
            raise
        except BaseException:
            self.safe_now()
            raise
        finally:
            gc.enable()

    def cycle(self) -> None:
        """One cycle: read, think, write, publish."""
        cpu0 = time.thread_time()
        frame = self.body.decode(self.bus.bulk_read(self.body.request))
        for pending in (self.inbox.drain() if len(self.inbox) else ()):
            try:
                pending.resolve(pending.command(self))
            except Exception as exc:  # a bad command fails alone; the loop goes on
                pending.fail(exc)
        self._supervise(frame)
        self._vision_step()
        self._buttons_step(frame)
        self._behave(frame)
        self._cutoff_step()
        leds = self._leds_step()
        if self.torque and not (self.mode == "safe" and self.config.safe_state == "torque_off"):
            goals, held = self.body.encode(self.targets)
            if held:
                self._fault("servo_error", f"{held} joint targets were not finite; held")
            # the LEDs' WRITE, when they changed, rides in the goals' one write to the port
            self.bus.send(goals if leds is None else goals + leds)
        elif leds is not None:
            self.bus.send(leds)
        self._publish(frame, cpu0)
        self._report()
        self.notifier.keepalive(time.monotonic())

    # ---- supervision --------------------------------------------------------------------------

    def _fault(self, name: str, text: str) -> None:
        bit = FAULT_BITS[name]
        if not self.faults & bit or self.fault_text.get(name) != text:
            log.warning("fault %s: %s", name, text)
        self.faults |= bit
        self.fault_text[name] = text

    def _report(self) -> None:
        """STATUS= for `systemctl status` once the mode or the set of faults has changed: every
        mode change and fault, from whichever command, supervision or behaviour caused it."""
        state = (self.mode, self.faults)
        if state != self._reported:
            self._reported = state
            faults = "; ".join(f"{name}: {text}" for name, text in self.fault_text.items())
            self.notifier.status(f"mode {self.mode}" + (f"; faults: {faults}" if faults else ""))

    def _clear(self, name: str) -> None:
        bit = FAULT_BITS[name]
        if self.faults & bit:
            self.faults &= ~bit
            log.info("fault %s cleared", name)
            self.fault_text.pop(name, None)

    def _stop_walking(self, why: str) -> None:
        if self.gait.walking:
            log.warning("walk stopped: %s", why)
            self.gait.stop()

    def _supervise(self, frame: Any) -> None:
        """Faults from this cycle's sensor frame, and the reactions the README promises for them.
        The frame's summaries (oldest age, error bits OR-ed) keep a healthy cycle from looking
        at every device."""
        limit = self.config.stale_cycles
        if frame.oldest > limit:
            stale = [d for d, age in frame.age.items() if age > limit]
            if stale != self._stale_seen or not self.faults & _STALE_DEVICE:
                self._fault("stale_device", "no answer for more than "
                            f"{limit} cycles from device(s) {', '.join(map(str, sorted(stale)))}")
                self._stale_seen = stale
            self._stop_walking("a device stopped answering")
        elif self.faults & _STALE_DEVICE:
            self._clear("stale_device")
            self._stale_seen = []
        if frame.error_bits & STOP_BITS:
            bad = {d: e for d, e in frame.errors.items() if e & STOP_BITS}
            if bad != self._errors_seen:
                text = ", ".join(f"{d}: {StatusError(e).describe()}"
                                 for d, e in sorted(bad.items()))
                self._fault("servo_error", text)
            self._stop_walking("servo error bits")
            self._errors_seen = bad
        elif self._errors_seen:
            self._clear("servo_error")
            self._errors_seen = {}
        imu = frame.cm730
        fresh = imu is not None and frame.age.get(cm730_table.ID, 0) == 0
        if fresh:
            if (self.fall.update(imu.accel_y_g, imu.accel_x_g) != NOT_FALLEN
                    and self.mode != "safe" and not self.player.getting_up):
                self._fault("fall", f"fallen {self.fall.state}")
                self.enter_safe(f"fall ({self.fall.state})")
                self._recover()
        self._battery_step(imu.battery_v if fresh else None)

    # ---- the battery --------------------------------------------------------------------------

    def _battery_step(self, reading: float | None) -> None:
        """The low_voltage fault while the battery is low, and the cut-off: tripped, it stops
        the walk and starts the sequence `_cutoff_step` carries on; cleared at resume_v."""
        battery = self.battery
        news = battery.step(reading, self.dt)
        if battery.low and battery.volts is not None:   # (low only on a reading)
            shown = round(battery.volts, 1)
            if shown != self._low_shown:        # a new text only when the figure changes
                self._low_shown = shown
                self._fault("low_voltage", f"battery at {shown:.1f} V")
        elif self.faults & _LOW_VOLTAGE:
            self._low_shown = math.nan
            self._clear("low_voltage")
        if news == TRIPPED:
            c = self.config.battery
            self._fault("battery_cutoff", f"battery at {battery.volts:.1f} V, under the "
                        f"{c.cutoff_v:g} V cut-off for {c.cutoff_hold_s:g} s: the walk finishes "
                        "its step, the robot crouches and its torque goes off; charge the "
                        f"battery or plug in the supply (the cut-off clears at {c.resume_v:g} V)")
            self._stop_walking("battery cut-off")
            self._cutoff = _CUT_STOPPING
            self._cutoff_deadline = self._clock() + self.config.shutdown_timeout_s
        elif news == CLEARED:
            self._clear("battery_cutoff")
            self._cutoff = _CUT_NONE
            log.warning("battery at %.1f V: the cut-off is over; START or `mode idle` stands "
                        "the robot up", battery.volts)

    def _cutoff_step(self) -> None:
        """The battery cut-off's sequence, a step a cycle: the walk ramps down (the step ends,
        the legs settle), then the crouch, then torque off; a fall or an estop meanwhile is
        taken as it comes and the sequence goes on from there."""
        if self._cutoff == _CUT_STOPPING:
            if self.mode != "safe" and (self.mode == "starting" or self.gait.stopped
                                        or self._clock() > self._cutoff_deadline):
                log.warning("battery cut-off: crouching, then torque off")
                self._abort_motion("battery cut-off")
                self.mode = "safe"
                self._posture = None
                self.move_to(self._crouch(), max(self.config.safe_move_s, 1.0))
            if self.mode == "safe":
                self._cutoff = _CUT_CROUCHING
        elif self._cutoff == _CUT_CROUCHING and self._move is None:
            if self.torque:
                self._torque(False)
                log.warning("battery cut-off: torque off")
            self._cutoff = _CUT_OFF

    def _no_walk_on_a_spent_battery(self) -> None:
        """Refuse to walk (or to stand up out of the cut-off) on a battery under the cut-off."""
        battery, c = self.battery, self.config.battery
        if battery.cutoff:
            raise CommandError(f"the battery cut-off holds (it tripped under {c.cutoff_v:g} V; "
                               f"now {battery.volts:.1f} V): charge the battery or plug in the "
                               f"supply; it clears at {c.resume_v:g} V")
        if battery.below_cutoff:
            raise CommandError(f"the battery reads {battery.volts:.1f} V, under the "
                               f"{c.cutoff_v:g} V cut-off: charge it or plug in the supply")

    # ---- buttons and LEDs ----------------------------------------------------------------------

    def _buttons_step(self, frame: Any) -> None:
        """The CM-730's MODE and START, debounced; an event does what the button means."""
        if not self.config.buttons.enabled:
            return
        imu = frame.cm730
        if imu is not None and frame.age.get(cm730_table.ID, 0) == 0:
            event = self.buttons.step(imu.button_mode, imu.button_start, self.dt)
        else:
            event = self.buttons.step(None, None, self.dt)
        if event:
            self._on_button(event)

    def _on_button(self, event: int) -> None:
        """MODE selects (or stops what runs), START starts or stops the selected mode, START
        held is the safe state; what a button cannot do now is logged, as a command's refusal
        would be answered."""
        name = BUTTON_EVENTS[event]
        try:
            if event == START_LONG:
                self.estop(f"START held {self.config.buttons.long_press_s:g} s")
            elif event == MODE_PRESS:
                running = self.gait.walking or self.mode not in ("idle", "walk", "safe",
                                                                "starting")
                if self.menu.on_mode(running):
                    log.info("button %s: stopping %s; selected %s", name, self.mode,
                             self.menu.selected)
                    if self.mode == "motion":   # a motion or get-up stops where it is
                        self.stop_motion(brake=True)
                    else:
                        self.set_mode("idle")
                else:
                    log.info("button %s: selected %s", name, self.menu.selected)
            else:
                self._start_pressed()
        except CommandError as exc:
            log.warning("button %s: %s", name, exc)

    def _start_pressed(self) -> None:
        selected = self.menu.selected
        motion = menu_motion(selected)
        action = start_action(selected, self.mode, self.gait.walking,
                              self.player.busy and not self.player.getting_up)
        if action == BUSY:
            raise CommandError("the robot is still standing up; press again when it stands")
        if action == STAND_UP:
            log.info("button start: standing up")
            self.set_mode("idle")
        elif action == STOP:
            log.info("button start: stopping %s", selected)
            if motion is not None:          # where it is, as MODE stops it
                self.stop_motion(brake=True)
            else:
                self.set_mode("idle")
        else:
            assert action == BEGIN
            log.info("button start: %s", selected)
            if motion is not None:
                self.play_motion(motion)    # refused while walking, as motion.play is
            elif selected == "walk":
                self.walk_start()           # refused here, not after a mode change
                if self.mode != "walk":
                    self.set_mode("walk")
            else:
                self.set_mode(selected)

    def _leds_step(self) -> bytes | None:
        """This cycle's LED values; the WRITE to the CM-730 that updates them, when they
        changed (a dozen bytes, a few times a second at most, usually none)."""
        if not self.config.leds.enabled:
            return None
        gait = self.gait
        eye = eye_state(self.mode, gait.walking or not gait.stopped,
                        bool(self.faults & _EYE_FAULTS), self.battery.cutoff)
        obs = self._observation
        leds = self.leds
        leds.step(self.dt, self.menu.index, eye,
                  None if obs is None else obs.status is Status.BALL)
        change = leds.pending()
        if change is None:
            return None
        leds.written()
        return instructions.write(cm730_table.ID, *change)

    def _leds_off(self) -> None:
        """At exit: every LED dark, so that nobody takes the robot for driven."""
        if self.config.leds.enabled:
            address = cm730_table.CM730["led_panel"].address
            self.bus.send(instructions.write(cm730_table.ID, address, bytes(5)))

    def enter_safe(self, why: str) -> None:
        """The configured safe state at once: walking stopped, crouch or torque off."""
        log.warning("safe state (%s): %s", self.config.safe_state, why)
        self._abort_motion(why)
        self.gait.stop()
        self.gait.reset()
        self.mode = "safe"
        self._posture = None
        if self.config.safe_state == "torque_off":
            self._torque(False)
        else:  # in safe_move_s exactly: after a fall the crouch cannot wait for a speed limit
            self.move_to(self._crouch(), self.config.safe_move_s, limited=False)

    def safe_now(self) -> None:
        """Last resort when the loop is going down on an exception: one write, no waiting."""
        try:
            if self.config.safe_state == "torque_off":
                self.bus.send(self.body.torque_frame(False))
            else:
                goals, _ = self.body.encode(self._crouch())
                self.bus.send(goals)
        except Exception as exc:  # the bus may be what failed; nothing more can be done here
            log.error("could not put the robot in its safe state: %s", exc)

    def _crouch(self) -> list[float]:
        return list(self._rest)

    def _torque(self, on: bool) -> None:
        self.bus.send(self.body.torque_frame(on))
        self.torque = on

    # ---- vision -------------------------------------------------------------------------------

    def attach_camera(self, set_gaze: Callable[[float, float], None]) -> None:
        """A vision process now feeds ``self.vision``: tell it where the head points, watch it.

        ``set_gaze(pan, tilt)`` (VisionProcess.set_gaze: two stores into shared memory, never
        blocking) gets the head goals written to the servos whenever they change, so a synthetic
        camera's view follows the head. From now on the camera_lost fault is up while vision
        reports LOST, or has sent nothing for the head's max_silence_s (VISION_START_S before its
        first message), and clears with the next frame. Ball following stops by itself on the
        same evidence (darwind.behaviour.head.BallPresence); every other mode carries on.
        """
        self._set_gaze = set_gaze
        self._gaze_sent = (math.nan, math.nan)
        self._vision_silence = 0.0
        self._vision_heard = False

    def _vision_step(self) -> None:
        """This cycle's observation in; with a camera: the gaze out, camera_lost up or down."""
        obs = self._observation = self.vision.take()
        if self._set_gaze is None:
            return
        pan_slot, tilt_slot = self._head_slots
        if pan_slot >= 0:
            gaze = (self.targets[pan_slot], self.targets[tilt_slot])
            if gaze != self._gaze_sent:
                self._set_gaze(*gaze)
                self._gaze_sent = gaze
        if obs is None:
            self._vision_silence += self.dt
            limit = self.config.head.max_silence_s if self._vision_heard else VISION_START_S
            # between the LOST reports of a camera being retried, keep the reason they gave
            if self._vision_silence > limit and not self.faults & FAULT_BITS["camera_lost"]:
                self._fault("camera_lost", f"no message from vision for more than {limit:g} s")
        elif obs.status is Status.LOST:
            self._vision_silence, self._vision_heard = 0.0, True
            self._fault("camera_lost", obs.reason or "vision reports the camera lost")
        else:
            self._vision_silence, self._vision_heard = 0.0, True
            self.vision_frames += 1
            if self.faults & FAULT_BITS["camera_lost"]:
                self._clear("camera_lost")

    # ---- behaviour ----------------------------------------------------------------------------

    def _behave(self, frame: Any) -> None:
        dt = self.dt
        self._gait_cpu = 0.0
        targets = self.targets
        if self._move is not None:
            done = self._move.step(dt, targets)
            if not done:
                return
            self._move = None
            self._clear("port_lost")    # in its posture again after a reconnect
            if self.mode == "starting":
                self.mode = self._after_start
                self._after_start = "idle"
                if not self.ready:
                    self.ready = True
                    log.info("standing in the offset posture: ready")
                    if self.on_ready is not None:
                        self.on_ready()
        if self.mode in ("safe", "starting"):
            return
        if self.mode == "motion":
            self._motion_step(frame)
            return
        if self._posture is not None:
            targets[:] = self._posture
            return
        mode = self.mode
        if mode == "ball_follow":
            obs = self._observation
            pan, tilt = self.head.step(obs, dt)
            self.head_target[0], self.head_target[1] = pan, tilt
            cmd = self.follower.step(obs, pan, tilt, dt)
            if cmd.arrived is not self._arrived:     # a transition: rare, worth a line
                self._arrived = cmd.arrived
                log.info("ball following: %s", "the ball is at the feet; walk stopped"
                         if cmd.arrived else "the ball moved away; following it")
            gait = self.gait
            gait.set_walk(round(cmd.a_compass, 3), round(cmd.a_turn, 3), 0.0)
            # never restart a walk that SIGTERM's shutdown is ramping down
            if (cmd.walk and not gait.walking and not self.faults & _WALK_BLOCKERS
                    and not self.stop_requested.is_set() and not self.battery.below_cutoff):
                gait.start()
            elif not cmd.walk and gait.walking:
                gait.stop()
        cpu = time.thread_time()
        if self.gait is self.cpg:
            out = self.cpg.step(dt, frame.load(0), frame.load(1))
            self._gait_cpu = time.thread_time() - cpu
            events = 0
            for ev in out.events:
                events |= EVENT_BITS[f"{ev.mechanism}_{ev.leg}"]
            self._events = events
            targets_out = out.targets
        else:
            step = self.zmp.step(dt, frame.load(0), frame.load(1))
            self._gait_cpu = time.thread_time() - cpu
            if step.clamped or step.unreachable or step.step_held or self._holding:
                self._zmp_held(step)
            targets_out = step.targets
        for slot, angle in zip(self._cpg_slots, targets_out):
            if slot >= 0:
                targets[slot] = angle
        pan_slot, tilt_slot = self._head_slots
        if pan_slot >= 0:
            lim = self.config.head
            targets[pan_slot] = clamp(self.head_target[0], *lim.pan_limits_deg)
            targets[tilt_slot] = clamp(self.head_target[1], *lim.tilt_limits_deg)

    # ---- motions ------------------------------------------------------------------------------

    def _motion_step(self, frame: Any) -> None:
        """Mode motion: the player writes the joints it drives (and the P gains when they
        change); once it has ended, the robot stands (or holds the last pose, or lies safe)."""
        player = self.player
        outcome = player.step(self.dt, frame.cm730, self.targets)
        if player.gains is not self._gains_sent:
            self._send_gains(player.gains)
        if outcome == RUNNING:
            return
        if outcome != DONE:                   # a get-up that cannot be done: stay down, safe
            log.warning("get-up: %s", player.outcome)
            self.mode = "safe"
        elif player.ended == GETUP:
            log.info("get-up: %s", player.outcome)
            self._clear("fall")
            self.fall.reset()
            upright = player.lying == UPRIGHT  # never went down: stand up as at start-up
            self._stand_after("idle", self.config.startup_move_s if upright
                              else STANCE_AFTER_MOTION_S)
        elif player.hold:
            self.mode = self._motion_from
            self._posture = list(self.targets)
        else:
            self._stand_after(self._motion_from, STANCE_AFTER_MOTION_S)

    def _stand_after(self, mode: str, min_duration: float) -> None:
        """The rate-limited move to the offset posture after a motion, then `mode`."""
        self.mode = "starting"
        self._after_start = mode
        self.head_target = list(self.config.head.home_deg)
        self.move_to(self.stance(), min_duration)

    def _send_gains(self, gains: tuple[int, ...]) -> None:
        """One SYNC_WRITE of every servo's gains, P from `gains` (only when they change)."""
        self.bus.send(gains_frame(self.devices, self.body.ids, gains, self.config.servos))
        self._gains_sent = gains

    def _abort_motion(self, why: str) -> None:
        """End any motion or get-up at once and give the servos back the daemon's gains."""
        if self.player.busy:
            log.warning("motion aborted: %s", why)
            self.player.abort(why)
        if self._gains_sent is not self._base_gains:
            self._send_gains(self._base_gains)

    def _begin_getup(self) -> None:
        """From the safe state: torque on where the servos are, then the get-up (the crouch
        move, if still running, finishes first)."""
        self._clear("estop")
        if not self.torque:
            self.targets[:] = self.body.frame.measured
            self._torque(True)
        self._posture = None
        self.player.get_up()
        self.mode = "motion"

    def _recover(self) -> None:
        """fall.recover auto, just after a fall: begin a get-up (at most AUTO_GETUPS in a row
        without a command between them; a robot that keeps falling stays down)."""
        if (self.config.recover != "auto" or self.stop_requested.is_set()
                or self.battery.cutoff or self.battery.below_cutoff):
            return
        if self._auto_getups >= AUTO_GETUPS:
            log.warning("fall.recover auto: %d get-ups in a row without a command; staying "
                        "down (getup or mode.set to go on)", AUTO_GETUPS)
            return
        self._auto_getups += 1
        self._begin_getup()

    def _zmp_held(self, out: Any) -> None:
        """The ZMP walker held a target at a joint limit, a leg at its reach or a step at
        max_step_* this cycle, or has stopped doing so: say it once per change (rare), keep it
        for status. Nothing beyond a limit is sent: the walker holds the target at the limit."""
        held = (out.clamped, out.unreachable, out.step_held)
        if held == self._held:
            return
        self._held = held
        clamped, unreachable, step_held = held
        self._holding = bool(clamped or unreachable or step_held)
        if self._holding:
            log.warning("ZMP walker: %s", "; ".join(_held_text(*held)))
        else:
            log.info("ZMP walker: no target, leg or step held any more")

    def _shutdown_step(self) -> bool:
        """SIGTERM: ramp the walk down, then crouch; True once the robot is safe."""
        if self.mode == "safe" and self._move is None:
            if self.config.safe_state == "torque_off" and self.torque:
                self._torque(False)
            self._leds_off()
            return True
        if self.mode == "safe":
            return False
        if self._shutdown_deadline is None:   # the first cycle of the shutdown
            # from now, whether or not the walk was still on: a walk already ramping down (a
            # walk.stop, ball following that lost or reached the ball) is waited for as well
            self._shutdown_deadline = self._clock() + self.config.shutdown_timeout_s
        if self.gait.walking:
            self.gait.stop()
        if (self.mode == "starting" or self.gait.stopped
                or self._clock() > self._shutdown_deadline):
            self._abort_motion("the daemon is stopping")
            self.mode = "safe"
            self._posture = None
            self.move_to(self._crouch(), max(self.config.safe_move_s, 1.0))
        return False

    # ---- telemetry ----------------------------------------------------------------------------

    def _publish(self, frame: Any, cpu0: float) -> None:
        """This cycle's telemetry record, written in place into the reused value list (slot
        indices precomputed below), then packed into the ring."""
        v = self._values
        ticker = self.ticker
        if ticker is not None:   # None only for cycles run outside `run` (tests): those stay 0
            v[_T] = ticker.deadline - ticker.start
            v[_CYCLE] = ticker.cycle
            v[_LATENESS] = ticker.lateness * 1e6
            v[_OVERRUNS] = ticker.overruns
        gait = self.gait
        v[_MODE] = MODE_CODE[self.mode]
        v[_WALKING] = 1 if gait.walking or not gait.stopped else 0
        v[_PHASE] = gait.phases
        ids = self.body.ids
        v[_TARGET] = _pad20(self.targets, ids)
        v[_MEASURED] = _pad20(frame.measured, ids)
        v[_STALE] = frame.stale_mask
        for k, foot in enumerate(frame.feet):   # zeros and NaN before a foot's first reading
            cells, cop = _FSR + 4 * k, _COP + 2 * k
            if foot is None:
                v[cells:cells + 4] = _NO_CELLS
                v[_LOAD + k] = 0.0
                v[cop] = v[cop + 1] = math.nan
            else:
                v[cells:cells + 4] = foot.cells_n
                v[_LOAD + k] = foot.total_n
                x, y = foot.cop_x_mm, foot.cop_y_mm
                v[cop] = math.nan if x is None else x
                v[cop + 1] = math.nan if y is None else y
        imu = frame.cm730
        if imu is not None:
            v[_GYRO_X] = imu.gyro_x_dps
            v[_GYRO_X + 1] = imu.gyro_y_dps
            v[_GYRO_X + 2] = imu.gyro_z_dps
            v[_ACCEL_X] = imu.accel_x_g
            v[_ACCEL_X + 1] = imu.accel_y_g
            v[_ACCEL_X + 2] = imu.accel_z_g
            v[_VOLTAGE] = imu.battery_v
        v[_EVENTS] = self._events
        v[_FEET] = self.body.feet | (2 if gait is self.cpg and self.cpg.get("regulation") else 0)
        v[_FAULTS] = self.faults
        v[_COMPASS], v[_TURN], v[_LATERAL] = gait.walk_command()
        v[_ENGINE] = self._engine_code
        v[_GAIT_CPU] = self._gait_cpu * 1e6
        v[_HEAD] = self.head_target
        if self.mode == "motion":
            v[_MOTION], v[_MOTION_POSE] = self.player.codes_now()
        else:
            v[_MOTION] = v[_MOTION_POSE] = 0
        buttons, leds = self.buttons, self.leds
        v[_BUTTONS] = buttons.held
        v[_BUTTON_EVENT] = buttons.last
        v[_BUTTON_EVENTS] = buttons.count
        v[_LEDS] = leds.panel
        v[_LEDS + 1] = leds.head
        v[_LEDS + 2] = leds.eye
        self._events = 0
        v[_CPU] = (time.thread_time() - cpu0) * 1e6
        if ticker is not None:   # what is left of the period once the cycle's work is done
            v[_MARGIN] = (ticker.deadline + self.dt - time.monotonic()) * 1e6
        self.ring.push(v)

    # ---- commands (run on the loop's thread through the inbox) --------------------------------

    def status(self) -> dict[str, Any]:
        """The state a person or a script asks for with `status`."""
        t = self.ticker
        return {
            "mode": self.mode,
            "ready": self.ready,
            "walking": self.gait.walking,
            "stopped": self.gait.stopped,
            "engine": self.gait.name,
            "preset": self.preset,
            "torque": self.torque,
            "phases": list(self.gait.phases),
            "command": self.walk_params(),
            "held": _held_text(*self._held) if self.gait is self.zmp else [],
            "head": list(self.head_target),
            "feet_n": [round(self.body.frame.load(0), 2), round(self.body.frame.load(1), 2)],
            "feet": {"read": self.body.feet, "regulation": self.gait is self.cpg
                     and bool(self.cpg.get("regulation")), "note": self.body.feet_note},
            "faults": dict(self.fault_text),
            "motion": {**self.player.status(), "recover": self.config.recover},
            "battery": {"volts": None if self.battery.volts is None
                        else round(self.battery.volts, 2),
                        "low": self.battery.low, "cutoff": self.battery.cutoff},
            "buttons": {"enabled": self.config.buttons.enabled, "selected": self.menu.selected,
                        "modes": list(self.menu.modes), "held": self.buttons.held,
                        "last": BUTTON_EVENTS[self.buttons.last], "events": self.buttons.count},
            "leds": {"enabled": self.config.leds.enabled, **self.leds.state()},
            "cycles": t.cycle if t else 0,
            "overruns": t.overruns if t else 0,
            "skipped": t.skipped if t else 0,
            "lateness_ms": round(t.lateness * 1e3, 3) if t else 0.0,
            "vision_frames": self.vision_frames,
            "bus": {"tx_bytes": self.bus.totals.tx_bytes, "rx_bytes": self.bus.totals.rx_bytes,
                    "port_errors": self.bus.totals.port_errors,
                    "demotions": self.bus.totals.demotions,
                    "timeouts": sum(d.timeouts for d in self.bus.stats.values()),
                    "corrupt": sum(d.corrupt for d in self.bus.stats.values())},
        }

    def walk_start(self) -> dict[str, Any]:
        """Start walking in walk/head_manual mode (idle switches to walk)."""
        self._no_walk_on_a_spent_battery()
        if self.mode in ("safe", "starting", "motion"):
            raise CommandError(f"cannot walk in mode {self.mode!r}: "
                               + ("wait until the robot stands (status: ready)" if
                                  self.mode == "starting" else
                                  "motion.stop first, or wait until it ends" if
                                  self.mode == "motion" else "set mode idle first to stand up"))
        blocking = self.faults & _WALK_BLOCKERS
        if blocking:
            raise CommandError("cannot walk while faults are active: "
                               + "; ".join(f"{k}: {v}" for k, v in self.fault_text.items()))
        if self.mode == "idle":
            self.mode = "walk"
        if self._posture is not None:    # a held posture: back to the stance before stepping
            self._posture = None
            self.move_to(self.stance(), 1.0)
        self._auto_getups = 0
        self.gait.start()
        return {"walking": True, "mode": self.mode}

    def walk_stop(self) -> dict[str, Any]:
        """Stop walking: the CPG's amplitudes ramp down, the ZMP walker closes its feet; the legs
        settle in the engine's standing posture."""
        self.gait.stop()
        return {"walking": False}

    def walk_params(self) -> dict[str, Any]:
        """The walk command in force, by walk.set's names (darwind.gait.walk_params)."""
        return walk_params(self.gait)

    def walk_set(self, values: Mapping[str, Any]) -> dict[str, Any]:
        """Set walk parameters of the engine in use by name and the walk command both engines
        take (darwind.gait.set_walk_params: each checked by the engine's own specs, a name of
        the other engine refused naming it, nothing set if anything is refused); the CPG takes
        them this cycle, the ZMP walker at its next planned step. A new standing posture (the
        ZMP walker's, set while it stands) is reached by a move, not in one cycle. Answers the
        walk command in force and the values set."""
        gait = self.gait
        if gait is self.cpg:
            self._no_regulation_without_feet(values)
        if set_walk_params(gait, values, self.engines.values()) and (
                self.mode not in ("safe", "starting") and self._posture is None):
            self.move_to(self.stance(), ENGINE_MOVE_S)
        return self.walk_params() | {name: gait.get(name) for name in values
                                     if name not in WALK_COMMAND}

    def require_cpg(self, what: str) -> None:
        """Refuse a command that only the CPG follows while the ZMP walker is in use."""
        if self.gait is not self.cpg:
            raise CommandError(f"{what} belongs to the CPG, and the engine in use is the "
                               f"{ENGINE_TITLES[self.gait.name]} (switch with `darwinctl gait "
                               f"cpg` while standing)")

    def set_engine(self, name: str) -> dict[str, Any]:
        """Walk with the named gait engine from now on ("cpg" or "zmp", darwind.gait): only while
        standing still, the present engine stopped. Standing, the robot moves to the new
        engine's standing posture in ENGINE_MOVE_S (or more, at max_joint_speed_dps); in the
        safe state the next stand-up goes there. Answers the engine and its walk command."""
        if name not in self.engines:
            raise CommandError(f"unknown gait engine {name!r}; engines: {', '.join(ENGINES)}")
        gait = self.gait
        if name == gait.name:
            return {"engine": name, "command": self.walk_params()}
        if gait.walking or not gait.stopped:
            raise CommandError(f"cannot switch gait engines while walking: the "
                               f"{ENGINE_TITLES[gait.name]} is "
                               f"{'walking' if gait.walking else 'still coming to a stop'}; "
                               f"walk.stop, wait until status says stopped, then switch")
        if self.mode == "starting":
            raise CommandError("the robot is still standing up; switch engines when status "
                               "says ready")
        new = self.engines[name]
        new.reset()
        self.gait = new
        self._engine_code = ENGINES.index(name)
        self._held, self._holding = ((), False, False), False
        if self.mode != "safe" and self._posture is None:
            self.move_to(self.stance(), ENGINE_MOVE_S)
        log.info("gait engine: %s", ENGINE_TITLES[name])
        return {"engine": name, "command": self.walk_params()}

    def gait_preset(self, name: str, values: Mapping[str, Any]) -> dict[str, Any]:
        """Apply one of the paper's parameter tables, already read (``load_preset``: YAML, which
        is no work for the loop's thread); amplitudes ramp, targets stay continuous. The foot
        contact levels stay the calibration's: they are the robot's, not the gait's. The tables
        are the CPG's: refused while the ZMP walker is in use."""
        self.require_cpg(f"gait.preset {name}")
        for key, value in values.items():
            self.cpg.set(key, value)
        self._contact_from(self.body.calibration)
        self.feet_changed()
        self.preset = name
        return {"preset": name}

    def set_mode(self, mode: str) -> dict[str, Any]:
        """Switch behaviour mode; leaving the safe state stands the robot up again slowly."""
        if mode not in USER_MODES:
            raise CommandError(f"unknown mode {mode!r}; modes: {', '.join(USER_MODES)}")
        if self.mode == "safe":
            self._auto_getups = 0
            if self.battery.cutoff:
                self._no_walk_on_a_spent_battery()
            if self.faults & FAULT_BITS["fall"]:
                self._clear("fall")
                self.fall.reset()
            self._clear("estop")
            if not self.torque:
                self.targets[:] = self.body.frame.measured
                self._torque(True)
            self.gait.reset()
            self.mode = "starting"
            self._posture = None
            self.move_to(self.stance(), self.config.startup_move_s)
            self._after_start = mode
            return {"mode": "starting", "then": mode}
        if self.mode == "starting":
            raise CommandError("the robot is still standing up; try again when status says ready")
        if self.mode == "motion":
            raise CommandError(f"{self._playing()} is under way: motion.stop first, or wait "
                               "until it ends")
        self._auto_getups = 0
        if mode == "idle":
            self.gait.stop()
        if mode == "ball_follow":
            self.head = HeadTracker(self.config.head, pan_deg=self.head_target[0],
                                    tilt_deg=self.head_target[1])
            self.follower = BallFollower(self.config.ball_follow)
            self._arrived = False
        if self.mode == "ball_follow" and mode != "ball_follow":
            compass, _, lateral = self.gait.walk_command()
            self.gait.set_walk(compass, 0.0, lateral)
        self.mode = mode
        return {"mode": mode}

    def set_head(self, pan: float | None, tilt: float | None) -> dict[str, Any]:
        """Head target (deg, clamped to the head limits); not while ball following drives it."""
        if self.mode == "ball_follow":
            raise CommandError("ball following drives the head; set mode head_manual or walk first")
        lim = self.config.head
        if pan is not None:
            self.head_target[0] = clamp(pan, *lim.pan_limits_deg)
        if tilt is not None:
            self.head_target[1] = clamp(tilt, *lim.tilt_limits_deg)
        return {"pan": self.head_target[0], "tilt": self.head_target[1]}

    def set_torque(self, on: bool) -> dict[str, Any]:
        """Torque on (the robot holds where it is; mode.set stands it up from the safe state) or
        off (limp in the safe state: it will fall). Answers the torque and the mode either way."""
        if on == self.torque:
            return {"torque": on, "mode": self.mode}
        if not on:
            self._abort_motion("torque off")
            self.gait.stop()
            self.gait.reset()
            self._torque(False)
            self.mode = "safe"
            self._move = None
            return {"torque": False, "mode": "safe"}
        if self.battery.cutoff:
            self._no_walk_on_a_spent_battery()
        self.targets[:] = self.body.frame.measured
        self._torque(True)
        return {"torque": True, "mode": self.mode}

    def set_posture(self, name: str) -> dict[str, Any]:
        """Hold a named posture (walking stops), or "stance" to go back to the gait engine's."""
        if self.mode in ("safe", "starting", "motion"):
            raise CommandError(f"not in mode {self.mode!r}"
                               + (": motion.stop first" if self.mode == "motion" else ""))
        self.gait.stop()
        if name == "stance":
            self._posture = None
            self.move_to(self.stance(), 1.5)
            return {"posture": "stance"}
        if name not in POSTURES:
            raise CommandError(f"unknown posture {name!r}; known: stance, {', '.join(POSTURES)}")
        pose = [POSTURES[name][j.name] for j in self.body.joints]
        self.move_to(pose, 1.5)
        self._posture = pose
        return {"posture": name}

    def estop(self, why: str = "emergency stop requested") -> dict[str, Any]:
        """Emergency stop: the safe state at once."""
        self._fault("estop", why)
        self.enter_safe(f"estop: {why}")
        return {"mode": "safe", "safe_state": self.config.safe_state}

    def _playing(self) -> str:
        return "the get-up" if self.player.getting_up else f"motion {self.player.playing!r}"

    def play_motion(self, name: str, hold: bool = False) -> dict[str, Any]:
        """Play a motion from where the joints are (the first move rate-limited); afterwards
        the robot moves to its offset posture, or with `hold` keeps the motion's last pose.
        Refused while walking: the walk must have stopped (status: stopped)."""
        if self.stop_requested.is_set():
            raise CommandError("the daemon is stopping")
        self._no_walk_on_a_spent_battery()
        if self.mode in ("safe", "starting", "motion", "ball_follow"):
            raise CommandError(f"cannot play a motion in mode {self.mode!r}: " + {
                "safe": "mode.set idle first to stand up (getup after a fall)",
                "starting": "wait until the robot stands (status: ready)",
                "motion": f"{self._playing()} is under way: motion.stop first",
                "ball_follow": "ball following drives the walk; mode.set idle first"}[self.mode])
        if self.gait.walking or not self.gait.stopped:
            raise CommandError("cannot play a motion while walking: walk.stop first, then play "
                               "it once the walk has ramped down (status: stopped)")
        blocking = self.faults & _WALK_BLOCKERS
        if blocking:
            raise CommandError("cannot play a motion while faults are active: "
                               + "; ".join(f"{k}: {v}" for k, v in self.fault_text.items()))
        if name not in self.motions:
            raise CommandError(f"no motion {name!r}; known: "
                               + (", ".join(sorted(self.motions)) or "none"))
        self._motion_from = self.mode
        self._move = None
        self._posture = None
        self._auto_getups = 0
        self.player.play(name, self.targets, hold)
        self.mode = "motion"
        return {"motion": name, "mode": "motion", "hold": hold}

    def stop_motion(self, brake: bool = False) -> dict[str, Any]:
        """Stop the motion: it takes its exit links and ends after the current pass (a get-up
        plays on), or with `brake` at once, holding where the joints are (a get-up: lying in
        the safe state)."""
        player = self.player
        if not player.busy:
            raise CommandError("no motion is playing" + (f" (last: {player.outcome})"
                                                         if player.outcome else ""))
        what = player.playing
        if not brake and player.phase != SETTLING:
            player.stop()
            return {"stopping": what, "brake": False}
        getting_up = player.getting_up
        self._abort_motion("motion.stop")
        if getting_up:
            self.mode = "safe"
        else:
            self.mode = self._motion_from
            self._posture = list(self.targets)
        return {"stopped": what, "brake": True, "mode": self.mode}

    def getup(self) -> dict[str, Any]:
        """After a fall (the safe state): get up with the motion the accelerometer asks for,
        once the robot lies still; then stand in the offset posture, mode idle."""
        if self.config.recover == "off":
            raise CommandError("fall.recover is off in the daemon's configuration: stand the "
                               "robot on its feet by hand, then mode.set idle")
        if self.stop_requested.is_set():
            raise CommandError("the daemon is stopping")
        self._no_walk_on_a_spent_battery()
        if self.player.getting_up:
            raise CommandError("already getting up")
        if self.mode != "safe":
            raise CommandError(f"the robot is not down (mode {self.mode!r}): getup is for "
                               "after a fall, in the safe state")
        blocking = self.faults & (_STALE_DEVICE | FAULT_BITS["servo_error"])
        if blocking:
            raise CommandError("cannot get up while faults are active: "
                               + "; ".join(f"{k}: {v}" for k, v in self.fault_text.items()))
        self._auto_getups = 0
        self._begin_getup()
        return {"mode": "motion", "getup": SETTLING}


# Where _publish writes each value in the flat record (darwind.telemetry.record.SLOTS).
(_T, _CYCLE, _MODE, _WALKING, _STALE, _FSR, _LOAD, _COP, _GYRO_X, _ACCEL_X, _VOLTAGE, _EVENTS,
 _FAULTS, _LATENESS, _OVERRUNS, _CPU, _COMPASS, _TURN) = (SLOTS[name].start for name in (
    "t", "cycle", "mode", "walking", "stale", "fsr", "load", "cop", "gyro", "accel", "voltage",
    "events", "faults", "lateness_us", "overruns", "cpu_us", "compass", "turn"))
_FEET, _MARGIN = SLOTS["feet"].start, SLOTS["margin_us"].start
_MOTION, _MOTION_POSE = SLOTS["motion"].start, SLOTS["motion_pose"].start
_BUTTONS, _BUTTON_EVENT, _BUTTON_EVENTS, _LEDS = (SLOTS[name].start for name in (
    "buttons", "button_event", "button_events", "leds"))
_ENGINE, _LATERAL, _GAIT_CPU = (SLOTS[name].start for name in ("engine", "lateral", "gait_us"))
_PHASE, _TARGET, _MEASURED, _HEAD = (SLOTS[name] for name in ("phase", "target", "measured",
                                                              "head"))
_NO_CELLS = (0.0, 0.0, 0.0, 0.0)
_STALE_DEVICE, _LOW_VOLTAGE = FAULT_BITS["stale_device"], FAULT_BITS["low_voltage"]

_WALK_BLOCKERS = FAULT_BITS["fall"] | FAULT_BITS["stale_device"] | FAULT_BITS["servo_error"] \
    | FAULT_BITS["estop"] | FAULT_BITS["battery_cutoff"]
# What the eyes show as a fault: all but those with a state of their own (safe, cut-off).
_EYE_FAULTS = sum(FAULT_BITS.values()) & ~(FAULT_BITS["estop"] | FAULT_BITS["battery_cutoff"])
# The battery cut-off's sequence (Loop._cutoff_step).
_CUT_NONE, _CUT_STOPPING, _CUT_CROUCHING, _CUT_OFF = range(4)


def _next_ticker(last: Ticker | None, period: float, clock: Callable[[], float],
                 sleep: Callable[[float], None]) -> Ticker:
    """The ticker for a run of the loop; after an earlier run it continues that run's deadline
    grid and counts (start, cycle number, overruns, skipped), so telemetry time runs on across a
    reconnect and the cycles the port was gone are neither overruns nor run back to back."""
    ticker = Ticker(period, clock, sleep)
    if last is not None:
        # never before the last run's deadline: a simulated clock stands exactly on it
        ticker.cycle = max(last.cycle, int((ticker.start - last.start) / period))
        ticker.start = last.start
        ticker.deadline = last.start + ticker.cycle * period
        ticker.overruns, ticker.skipped = last.overruns, last.skipped
    return ticker


def _held_text(clamped: tuple[str, ...], unreachable: bool, step_held: bool) -> list[str]:
    """What the ZMP walker held, in words for the log and status."""
    out = []
    if clamped:
        out.append(f"{', '.join(clamped)} held at the joint limit")
    if unreachable:
        out.append("a foot beyond the leg's reach: the leg straightened towards it")
    if step_held:
        out.append("the command asks for longer steps than max_step_x/y/yaw allow: held to them")
    return out


def _pad20(values: list[float], ids: tuple[int, ...]) -> list[float]:
    if len(ids) == 20:
        return values
    out = [math.nan] * 20
    for v, i in zip(values, ids):
        out[i - 1] = v
    return out

