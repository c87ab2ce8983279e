"""The Loop: the one owner of the real-time loop's state, and the cycle that changes it.

Its small parts live beside it in this package: the modes and their transition table
(darwind.loop.modes), the faults (faults), camera liveness (camera), the battery cut-off's
sequence (cutoff), the gait engines and their step (engines), ball following (follow), the
buttons' presses as commands (panel), the telemetry record (record), the commands and their
outcomes (commands), the configuration (config) and a timed move (moves). The Loop is the
imperative shell around them and the pure parts of darwind.

Why this file is longer than the house's ~500 lines: it is one class, whose state (mode,
targets, the move or posture in force, the motion, the cut-off's sequence) every step of the
cycle and every command reads and changes together. Splitting the class over files would only
scatter that state; what holds state of its own, or none, has moved out into the parts above.
"""

from __future__ import annotations

import gc
import logging
import math
import threading
import time
from typing import Any, Callable, Mapping

from darwind.behaviour.ball_follow import BallFollower
from darwind.behaviour.buttons import EVENTS as BUTTON_EVENTS, Buttons, ModeMenu
from darwind.behaviour.fall import NONE as NOT_FALLEN, FallDetector
from darwind.behaviour.head import clamp
from darwind.behaviour.leds import Leds, eye_state
from darwind.bus import Bus, PortGone
from darwind.cpg.core import MECHANISMS
from darwind.gait import (ENGINE_TITLES, ENGINES, WALK_COMMAND, GaitEngine, set_walk_params,
                          walk_params)
from darwind.loop.camera import CameraWatch
from darwind.loop.commands import (ApplyCalibration, CalibrationApplied, CommandError,
                                   EngineSet, Estop, GaitPreset, GetStatus, GettingUp, GetUp,
                                   HeadSet, ModeSet, MotionStarted, MotionStopped,
                                   MotionStopping, PlayMotion, PostureSet, PresetApplied,
                                   RegulationSet, SafeNow, SetEngine, SetHead, SetMode,
                                   SetPosture, SetRegulation, SetTorque, Snapshot, StopMotion,
                                   TorqueSet, Walking, WalkSet, WalkSettings, WalkStart,
                                   WalkStop)
from darwind.loop.config import AUTO_GETUPS, ENGINE_MOVE_S, STANCE_AFTER_MOTION_S, LoopConfig
from darwind.loop.cutoff import CROUCH, TORQUE_OFF, CutOff
from darwind.loop.engines import Engines
from darwind.loop.faults import (EYE_FAULTS, FALL, GETUP_BLOCKERS, STALE_DEVICE, WALK_BLOCKERS,
                                 Faults)
from darwind.loop.follow import Following
from darwind.loop.modes import (BALL_FOLLOW, CODES, IDLE, MOTION, SAFE, STARTING, USER_MODES,
                                WALK, Mode, change)
from darwind.loop.moves import Move
from darwind.loop.panel import press
from darwind.loop.record import NO_MOTION, RecordWriter
from darwind.mailbox import Inbox, Latest
from darwind.motion.getup import UPRIGHT
from darwind.motion.library import load_motions
from darwind.motion.model import Motion
from darwind.motion.player import DONE, GETUP, RUNNING, SETTLING, MotionPlayer
from darwind.robot.body import BodyIO
from darwind.robot.joints import BY_NAME, CPG_TARGET_JOINTS
from darwind.robot.postures import POSTURES
from darwind.startup import gains_frame
from darwind.systemd_notify import Notifier
from darwind.telemetry.ring import TelemetryRing
from darwind.ticker import Ticker
from darwind.vision.observation import Observation, Status
from protocol import instructions
from protocol.errors import StatusError
from protocol.tables import cm730 as cm730_table

log = logging.getLogger("darwind.loop")   # the name the loop's log lines have always had

# A plain int: `int & IntFlag` goes through enum's Python-level operators (µs per servo).
STOP_BITS = int(StatusError.OVERLOAD | StatusError.OVERHEATING | StatusError.INPUT_VOLTAGE
                | StatusError.ANGLE_LIMIT)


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
        self._engines = Engines(config.preset, config.engine, self.dt)
        self.cpg, self.zmp = self._engines.cpg, self._engines.zmp
        self.engines: Mapping[str, GaitEngine] = self._engines.by_name
        self.preset = config.preset
        self._contact_from(body.calibration)
        self.feet_changed()
        self.fall = FallDetector(config.fall)
        self._following = Following(config.head, config.ball_follow)
        self._mode = STARTING               # read as `mode`; changed by _enter only
        self._mode_code = CODES[STARTING]   # telemetry's mode field
        self.ready = False
        self._faults = Faults()
        self.torque = True
        self.head_target = list(config.head.home_deg)
        self.stop_requested = threading.Event()
        self.ticker: Ticker | None = None
        self._skipped_seen = 0              # the ticker's skipped deadlines the battery has seen
        self._clock, self._sleep = clock, sleep
        n = len(body.joints)
        self.targets = [0.0] * n
        slot = {j.id: k for k, j in enumerate(body.joints)}
        self._cpg_slots = tuple(slot.get(j.id, -1) for j in CPG_TARGET_JOINTS)
        self._head_slots = (slot.get(BY_NAME["head_pan"].id, -1),
                            slot.get(BY_NAME["head_tilt"].id, -1))
        self._rest = [POSTURES["crouch"][j.name] for j in body.joints]  # arms: walking angles
        self._posture: list[float] | None = None   # a fixed posture overriding the CPG
        self._move: Move | None = None
        self._record = RecordWriter(self.ring, self.dt)
        self._errors_seen: dict[int, int] = {}
        self._stale_seen: list[int] = []     # the silent devices the stale fault names
        self._after_start = IDLE            # the mode to take once standing
        self._shutdown_deadline: float | None = None   # set by the shutdown's first cycle
        self._reported: tuple[Mode, int] | None = None  # (mode, faults) systemd was last told
        self._observation: Observation | None = None   # this cycle's new vision message
        self.camera = CameraWatch(self._faults, self.dt, config.head.max_silence_s,
                                  self._head_slots)
        self.devices: dict[int, Any] = {}       # start-up's devices (their gain registers)
        self.motions = motions if motions is not None else load_motions().motions
        self._base_gains = tuple(config.servos.gains(j.limb)[0] for j in body.joints)
        self._gains_sent = self._base_gains     # the P gains the servos hold
        self.player = MotionPlayer(self.motions, body.joints, config.max_joint_speed_dps,
                                   config.servos.p_gain, self._base_gains)
        self._motion_from = IDLE                # the mode a motion returns to
        self._auto_getups = 0                   # fall.recover auto: get-ups since a command
        self.buttons = Buttons(config.buttons)
        self.menu = ModeMenu(config.buttons.modes)
        self.leds = Leds(config.leds)
        self._cutoff = CutOff(config.battery, self._faults, self.dt, config.shutdown_timeout_s,
                              clock)
        self.battery = self._cutoff.battery

    # ---- the state others read ---------------------------------------------------------------

    @property
    def gait(self) -> GaitEngine:
        """The gait engine in use: the CPG or the ZMP walker (set_engine switches)."""
        return self._engines.current

    @property
    def follower(self) -> BallFollower:
        """Ball following's follower (its `arrived`: the ball is at the feet)."""
        return self._following.follower

    @property
    def mode(self) -> Mode:
        """The behaviour mode (a str: its name)."""
        return self._mode

    @property
    def faults(self) -> int:
        """The active faults' bits (darwind.telemetry.record.FAULT_BITS)."""
        return self._faults.bits

    @property
    def fault_text(self) -> Mapping[str, str]:
        """Each active fault's reason, by name."""
        return self._faults.text

    @property
    def vision_frames(self) -> int:
        """The frames vision has reported on (ball or not)."""
        return self.camera.frames

    @property
    def calibration(self) -> Any:
        """The calibration in force (start-up's, or the last calibration.reload's)."""
        return self.body.calibration

    @property
    def moving_to(self) -> list[float] | None:
        """The posture the move in progress ends in (None: no move)."""
        return None if self._move is None else self._move.end

    def _enter(self, mode: Mode) -> None:
        """Every mode change: checked against the transition table (darwind.loop.modes)."""
        self._mode = change(self._mode, mode)
        self._mode_code = CODES[mode]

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

    def apply_calibration(self, calibration: Any) -> CalibrationApplied:
        """A new calibration from the next cycle on: offsets, sensor scales, contact levels."""
        self.body.calibrate(calibration)
        self._contact_from(calibration)
        return CalibrationApplied()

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
            self._cutoff.crouch_again()     # under the cut-off: crouched, then limp again
            if self._move is None:          # limp: already where the safe state wants it
                self._faults.clear("port_lost")
            return
        self._enter(STARTING)
        self.move_to(self.stance(), self.config.startup_move_s)

    def engage(self) -> None:
        """After `begin`: goal = where each servo is, then torque on (nothing while limp in the
        safe state), so that no servo jumps when its torque comes on."""
        if self.torque:
            goals, _ = self.body.encode(self.targets)
            self.bus.send(goals)
            self._torque(True)

    def port_lost(self, why: str) -> None:
        """The port vanished (`run` raised PortGone): port_lost is up until the robot stands
        in its posture again after the reconnect."""
        self._faults.raise_("port_lost", why)

    def reattach(self, bus: Bus, body: BodyIO) -> None:
        """After a reconnect: the new bus and body (the same joints, brought up again), the
        walk stopped and reset; `begin` follows."""
        self.bus, self.body = bus, body
        self.gait.stop()
        self.gait.reset()
        self.feet_changed()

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
                if self.stop_requested.is_set() and self.shutdown_step():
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
        """One cycle: read, think, write, publish. Its steps (supervise, the camera's, behave,
        the record's write, report) are public so that darwind.bench.atom_profile can time
        each; nothing else calls them."""
        cpu0 = time.thread_time()
        frame = self.body.decode(self.bus.bulk_read(self.body.request))
        for pending in (self.inbox.drain() if len(self.inbox) else ()):
            try:
                pending.resolve(self.apply(pending.command))
            except Exception as exc:  # a bad command fails alone; the loop goes on
                pending.fail(exc)
        self.supervise(frame)
        obs = self._observation = self.vision.take()
        if self.camera.set_gaze is not None:
            self.camera.step(obs, self.targets)
        self._buttons_step(frame)
        self.behave(frame)
        if self._cutoff.stage:              # NONE (0) but while the cut-off holds
            self._cutoff_step()
        leds = self._leds_step()
        if self.torque and not (self._mode is SAFE and self.config.safe_state == "torque_off"):
            goals, held = self.body.encode(self.targets)
            if held:
                self._faults.raise_("servo_error", f"{held} joint targets were not finite; held")
            # the LEDs' WRITE, when they changed, rides in the goals' one write to the port
            self.bus.send(goals if leds is None else goals + leds)
        elif leds is not None:
            self.bus.send(leds)
        engines = self._engines
        self._record.write(
            frame, self.ticker, self._mode_code, engines.current, engines.regulating,
            self.targets, self.body.ids, self.body.feet, self._faults.bits, engines.events,
            engines.code, engines.cpu, self.head_target,
            self.player.codes_now() if self._mode is MOTION else NO_MOTION, self.buttons,
            self.leds, cpu0)
        engines.cycle_done()
        self.report()
        self.notifier.keepalive(time.monotonic())

    # ---- supervision --------------------------------------------------------------------------

    def report(self) -> None:
        """STATUS= for `systemctl status` once the mode or the set of faults has changed: every
        mode change and fault, from whichever command, supervision or behaviour caused it."""
        state = (self._mode, self._faults.bits)
        if state != self._reported:
            self._reported = state
            faults = self._faults.describe()
            self.notifier.status(f"mode {self._mode}" + (f"; faults: {faults}" if faults else ""))

    def _stop_walking(self, why: str) -> None:
        if self.gait.walking:
            log.warning("walk stopped: %s", why)
            self.gait.stop()

    def supervise(self, frame: Any) -> None:
        """Faults from this cycle's sensor frame, and the reactions the README promises for them.
        The frame's summaries (oldest age, error bits OR-ed) keep a healthy cycle from looking
        at every device."""
        limit = self.config.stale_cycles
        if frame.oldest > limit:
            stale = [d for d, age in frame.age.items() if age > limit]
            if stale != self._stale_seen or not self._faults.bits & STALE_DEVICE:
                self._faults.raise_("stale_device", "no answer for more than "
                            f"{limit} cycles from device(s) {', '.join(map(str, sorted(stale)))}")
                self._stale_seen = stale
            self._stop_walking("a device stopped answering")
        elif self._faults.bits & STALE_DEVICE:
            self._faults.clear("stale_device")
            self._stale_seen = []
        if frame.error_bits & STOP_BITS:
            bad = {d: e for d, e in frame.errors.items() if e & STOP_BITS}
            if bad != self._errors_seen:
                text = ", ".join(f"{d}: {StatusError(e).describe()}"
                                 for d, e in sorted(bad.items()))
                self._faults.raise_("servo_error", text)
            self._stop_walking("servo error bits")
            self._errors_seen = bad
        elif self._errors_seen:
            self._faults.clear("servo_error")
            self._errors_seen = {}
        imu = frame.cm730
        fresh = imu is not None and frame.age.get(cm730_table.ID, 0) == 0
        if fresh:
            if (self.fall.update(imu.accel_y_g, imu.accel_x_g) != NOT_FALLEN
                    and self._mode is not SAFE and not self.player.getting_up):
                self._faults.raise_("fall", f"fallen {self.fall.state}")
                self.enter_safe(f"fall ({self.fall.state})")
                self._recover()
        # the battery's hold is time: a cycle after skipped deadlines (a busy host) counts them
        ticker = self.ticker
        skipped = ticker.skipped if ticker is not None else 0
        cycles, self._skipped_seen = 1 + max(0, skipped - self._skipped_seen), skipped
        if self._cutoff.read(imu.battery_v if fresh else None, cycles):
            self._stop_walking("battery cut-off")

    # ---- the battery --------------------------------------------------------------------------

    def _cutoff_step(self) -> None:
        """The battery cut-off's sequence, a step a cycle (darwind.loop.cutoff)."""
        action = self._cutoff.next_step(self._mode, self.gait.stopped, self._move is not None,
                                        self.torque)
        if action == CROUCH:
            log.warning("battery cut-off: crouching, then torque off")
            self._abort_motion("battery cut-off")
            self._enter(SAFE)
            self._posture = None
            self.move_to(self.crouch(), max(self.config.safe_move_s, 1.0))
        elif action == TORQUE_OFF:
            self._torque(False)
            log.warning("battery cut-off: torque off")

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
        """A press does what its commands do (darwind.loop.panel); what a button cannot do
        now is logged, as a command's refusal would be answered."""
        name = BUTTON_EVENTS[event]
        player = self.player
        try:
            taken = press(event, self.menu, self._mode, self.gait.walking,
                          player.busy and not player.getting_up, self.config.buttons.long_press_s)
            if taken.says:
                log.info("button %s: %s", name, taken.says)
            for command in taken.commands:
                self.apply(command)
        except CommandError as exc:
            log.warning("button %s: %s", name, exc)

    def _leds_step(self) -> bytes | None:
        """This cycle's LED values; the WRITE to the CM-730 that updates them, when they
        changed (a dozen bytes, a few times a second at most, usually none)."""
        if not self.config.leds.enabled:
            return None
        gait = self._engines.current   # every cycle: the part itself, not the property
        eye = eye_state(self._mode, gait.walking or not gait.stopped,
                        bool(self._faults.bits & EYE_FAULTS), self.battery.cutoff)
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
        self._enter(SAFE)
        self._posture = None
        if self.config.safe_state == "torque_off":
            self._torque(False)
        else:  # in safe_move_s exactly: after a fall the crouch cannot wait for a speed limit
            self.move_to(self.crouch(), self.config.safe_move_s, limited=False)

    def safe_now(self) -> None:
        """Last resort when the loop is going down on an exception: one write, no waiting."""
        try:
            if self.config.safe_state == "torque_off":
                self.bus.send(self.body.torque_frame(False))
            else:
                goals, _ = self.body.encode(self.crouch())
                self.bus.send(goals)
        except Exception as exc:  # the bus may be what failed; nothing more can be done here
            log.error("could not put the robot in its safe state: %s", exc)

    def crouch(self) -> list[float]:
        """The safe state's crouch (the arms in their walking angles)."""
        return list(self._rest)

    def _torque(self, on: bool) -> None:
        self.bus.send(self.body.torque_frame(on))
        self.torque = on

    # ---- vision -------------------------------------------------------------------------------

    def attach_camera(self, set_gaze: Callable[[float, float], None]) -> None:
        """A vision process now feeds ``self.vision``: ``set_gaze(pan, tilt)``
        (VisionProcess.set_gaze: two stores into shared memory, never blocking) gets the head
        goals written to the servos whenever they change, so a synthetic camera's view follows
        the head; the camera_lost fault watches it from now on (darwind.loop.camera)."""
        self.camera.attach(set_gaze)

    # ---- behaviour ----------------------------------------------------------------------------

    def behave(self, frame: Any) -> None:
        """This cycle's targets: a move, the safe state, a motion, a held posture, or the gait
        engine's step (with ball following's command first)."""
        dt = self.dt
        targets = self.targets
        if self._move is not None:
            done = self._move.step(dt, targets)
            if not done:
                return
            self._move = None
            self._faults.clear("port_lost")    # in its posture again after a reconnect
            if self._mode is STARTING:
                self._enter(self._after_start)
                self._after_start = IDLE
                if not self.ready:
                    self.ready = True
                    log.info("standing in the offset posture: ready")
                    if self.on_ready is not None:
                        self.on_ready()
        if self._mode in (SAFE, STARTING):
            return
        if self._mode is MOTION:
            self._motion_step(frame)
            return
        if self._posture is not None:
            targets[:] = self._posture
            return
        if self._mode is BALL_FOLLOW:   # never restart a walk that SIGTERM ramps down
            may_walk = not (self._faults.bits & WALK_BLOCKERS or self.stop_requested.is_set()
                            or self.battery.below_cutoff)
            self.head_target[0], self.head_target[1] = self._following.step(
                self._observation, dt, self.gait, may_walk)
        for slot, angle in zip(self._cpg_slots, self._engines.step(dt, frame.load(0),
                                                                    frame.load(1))):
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
            self._enter(SAFE)
        elif player.ended == GETUP:
            log.info("get-up: %s", player.outcome)
            self._faults.clear("fall")
            self.fall.reset()
            upright = player.lying == UPRIGHT  # never went down: stand up as at start-up
            self._stand_after(IDLE, self.config.startup_move_s if upright
                              else STANCE_AFTER_MOTION_S)
        elif player.hold:
            self._enter(self._motion_from)
            self._posture = list(self.targets)
        else:
            self._stand_after(self._motion_from, STANCE_AFTER_MOTION_S)

    def _stand_after(self, mode: Mode, min_duration: float) -> None:
        """The rate-limited move to the offset posture after a motion, then `mode`."""
        self._enter(STARTING)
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
        self._faults.clear("estop")
        if not self.torque:
            self.targets[:] = self.body.frame.measured
            self._torque(True)
        self._posture = None
        self.player.get_up()
        self._enter(MOTION)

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

    def shutdown_step(self) -> bool:
        """SIGTERM: ramp the walk down, then crouch; True once the robot is safe. `run` calls it
        after each cycle once a stop is requested (as does whoever runs cycles by hand)."""
        if self._mode is SAFE and self._move is None:
            if self.config.safe_state == "torque_off" and self.torque:
                self._torque(False)
            self._leds_off()
            return True
        if self._mode is SAFE:
            return False
        if self._shutdown_deadline is None:   # the first cycle of the shutdown
            # from now, whether or not the walk was still on: a walk already ramping down (a
            # walk.stop, ball following that lost or reached the ball) is waited for as well
            self._shutdown_deadline = self._clock() + self.config.shutdown_timeout_s
        if self.gait.walking:
            self.gait.stop()
        if (self._mode is STARTING or self.gait.stopped
                or self._clock() > self._shutdown_deadline):
            self._abort_motion("the daemon is stopping")
            self._enter(SAFE)
            self._posture = None
            self.move_to(self.crouch(), max(self.config.safe_move_s, 1.0))
        return False

    # ---- commands (run on the loop's thread through the inbox) --------------------------------

    def apply(self, command: Any) -> Any:
        """Carry out one command (darwind.loop.commands) and answer its outcome; CommandError
        if it cannot be done now, TypeError for what is not a command."""
        run = _APPLY.get(type(command))
        if run is None:
            raise TypeError(f"the loop takes the commands of darwind.loop.commands, not "
                            f"{type(command).__name__}")
        return run(self, command)

    def status(self) -> Snapshot:
        """The state a person or a script asks for with `status`."""
        t = self.ticker
        gait, battery, buttons, totals = self.gait, self.battery, self.buttons, self.bus.totals
        return Snapshot(
            mode=self._mode, ready=self.ready, walking=gait.walking, stopped=gait.stopped,
            engine=gait.name, preset=self.preset, torque=self.torque,
            phases=tuple(gait.phases), command=self.walk_params(),
            held=self._engines.held(),
            head=(self.head_target[0], self.head_target[1]),
            feet_n=(self.body.frame.load(0), self.body.frame.load(1)),
            feet_read=self.body.feet,
            regulation=self._engines.regulating,
            feet_note=self.body.feet_note, faults=dict(self._faults.text),
            motion=self.player.status(), recover=self.config.recover,
            battery_volts=battery.volts, battery_low=battery.low, battery_cutoff=battery.cutoff,
            buttons_enabled=self.config.buttons.enabled, selected=self.menu.selected,
            menu=tuple(self.menu.modes), buttons_held=buttons.held, button_last=buttons.last,
            button_events=buttons.count, leds_enabled=self.config.leds.enabled,
            leds=self.leds.state(),
            cycles=t.cycle if t else 0, overruns=t.overruns if t else 0,
            skipped=t.skipped if t else 0, lateness_s=t.lateness if t else 0.0,
            vision_frames=self.camera.frames,
            bus={"tx_bytes": totals.tx_bytes, "rx_bytes": totals.rx_bytes,
                 "port_errors": totals.port_errors, "demotions": totals.demotions,
                 "timeouts": sum(d.timeouts for d in self.bus.stats.values()),
                 "corrupt": sum(d.corrupt for d in self.bus.stats.values())})

    def walk_start(self) -> Walking:
        """Start walking in walk/head_manual mode (idle switches to walk)."""
        self._cutoff.refuse_walk()
        if self._mode in (SAFE, STARTING, MOTION):
            raise CommandError(f"cannot walk in mode {self._mode.value!r}: "
                               + ("wait until the robot stands (status: ready)" if
                                  self._mode is STARTING else
                                  "motion.stop first, or wait until it ends" if
                                  self._mode is MOTION else "set mode idle first to stand up"))
        blocking = self._faults.bits & WALK_BLOCKERS
        if blocking:
            raise CommandError("cannot walk while faults are active: " + self._faults.describe())
        if self._mode is IDLE:
            self._enter(WALK)
        if self._posture is not None:    # a held posture: back to the stance before stepping
            self._posture = None
            self.move_to(self.stance(), 1.0)
        self._auto_getups = 0
        self.gait.start()
        return Walking(True, self._mode)

    def walk_stop(self) -> Walking:
        """Stop walking: the CPG's amplitudes ramp down, the ZMP walker closes its feet; the legs
        settle in the engine's standing posture."""
        self.gait.stop()
        return Walking(False)

    def walk_params(self) -> dict[str, Any]:
        """The walk command in force, by walk.set's names (darwind.gait.walk_params)."""
        return walk_params(self.gait)

    def walk_set(self, values: Mapping[str, Any]) -> WalkSettings:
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
                self._mode not in (SAFE, STARTING) and self._posture is None):
            self.move_to(self.stance(), ENGINE_MOVE_S)
        return WalkSettings(self.walk_params(), {name: gait.get(name) for name in values
                                                 if name not in WALK_COMMAND})

    def require_cpg(self, what: str) -> None:
        """Refuse a command that only the CPG follows while the ZMP walker is in use."""
        if self.gait is not self.cpg:
            raise CommandError(f"{what} belongs to the CPG, and the engine in use is the "
                               f"{ENGINE_TITLES[self.gait.name]} (switch with `darwinctl gait "
                               f"cpg` while standing)")

    def set_engine(self, name: str) -> EngineSet:
        """Walk with the named gait engine from now on ("cpg" or "zmp", darwind.gait): only while
        standing still, the present engine stopped. Standing, the robot moves to the new
        engine's standing posture in ENGINE_MOVE_S (or more, at max_joint_speed_dps); in the
        safe state the next stand-up goes there. Answers the engine and its walk command."""
        if name not in self.engines:
            raise CommandError(f"unknown gait engine {name!r}; engines: {', '.join(ENGINES)}")
        gait = self.gait
        if name == gait.name:
            return EngineSet(name, self.walk_params())
        if gait.walking or not gait.stopped:
            raise CommandError(f"cannot switch gait engines while walking: the "
                               f"{ENGINE_TITLES[gait.name]} is "
                               f"{'walking' if gait.walking else 'still coming to a stop'}; "
                               f"walk.stop, wait until status says stopped, then switch")
        if self._mode is STARTING:
            raise CommandError("the robot is still standing up; switch engines when status "
                               "says ready")
        self._engines.switch(name)
        if self._mode is not SAFE and self._posture is None:
            self.move_to(self.stance(), ENGINE_MOVE_S)
        return EngineSet(name, self.walk_params())

    def gait_preset(self, name: str, values: Mapping[str, Any]) -> PresetApplied:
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
        return PresetApplied(name, self.walk_params())

    def set_regulation(self, switches: Mapping[str, bool],
                       params: Mapping[str, Any]) -> RegulationSet:
        """Phase regulation: switch mechanisms (``reg_MECHANISM``: on or off) and set its
        parameters. The master switch follows the mechanisms: on while any of them is, so that
        switching everything off and then one mechanism on leaves exactly that one on. Answers
        each mechanism's state now and the parameters set."""
        self.require_cpg("phase regulation")
        cpg = self.cpg
        on = {m: switches.get(f"reg_{m}", bool(cpg.get(f"reg_{m}"))) for m in MECHANISMS}
        self.walk_set({**params, **switches, "regulation": any(on.values())})
        regulating = bool(cpg.get("regulation"))
        return RegulationSet({m: regulating and bool(cpg.get(f"reg_{m}")) for m in MECHANISMS},
                             {n: cpg.get(n) for n in params})

    def set_mode(self, name: str) -> ModeSet:
        """Switch behaviour mode; leaving the safe state stands the robot up again slowly."""
        if name not in USER_MODES:
            raise CommandError(f"unknown mode {name!r}; modes: {', '.join(USER_MODES)}")
        mode = Mode(name)
        if self._mode is SAFE:
            self._auto_getups = 0
            if self.battery.cutoff:
                self._cutoff.refuse_walk()
            if self._faults.bits & FALL:
                self._faults.clear("fall")
                self.fall.reset()
            self._faults.clear("estop")
            if not self.torque:
                self.targets[:] = self.body.frame.measured
                self._torque(True)
            self.gait.reset()
            self._enter(STARTING)
            self._posture = None
            self.move_to(self.stance(), self.config.startup_move_s)
            self._after_start = mode
            return ModeSet(STARTING, mode)
        if self._mode is STARTING:
            raise CommandError("the robot is still standing up; try again when status says ready")
        if self._mode is MOTION:
            raise CommandError(f"{self._playing()} is under way: motion.stop first, or wait "
                               "until it ends")
        self._auto_getups = 0
        if mode is IDLE:
            self.gait.stop()
        if mode is BALL_FOLLOW:
            self._following.restart(self.head_target[0], self.head_target[1])
        if self._mode is BALL_FOLLOW and mode is not BALL_FOLLOW:
            compass, _, lateral = self.gait.walk_command()
            self.gait.set_walk(compass, 0.0, lateral)
        self._enter(mode)
        return ModeSet(mode)

    def set_head(self, pan: float | None, tilt: float | None) -> HeadSet:
        """Head target (deg, clamped to the head limits); not while ball following drives it."""
        if self._mode is BALL_FOLLOW:
            raise CommandError("ball following drives the head; set mode head_manual or walk first")
        lim = self.config.head
        if pan is not None:
            self.head_target[0] = clamp(pan, *lim.pan_limits_deg)
        if tilt is not None:
            self.head_target[1] = clamp(tilt, *lim.tilt_limits_deg)
        return HeadSet(self.head_target[0], self.head_target[1])

    def set_torque(self, on: bool) -> TorqueSet:
        """Torque on (the robot holds where it is; mode.set stands it up from the safe state) or
        off (limp in the safe state: it will fall). Answers the torque and the mode either way."""
        if on == self.torque:
            return TorqueSet(on, self._mode)
        if not on:
            self._abort_motion("torque off")
            self.gait.stop()
            self.gait.reset()
            self._torque(False)
            self._enter(SAFE)
            self._move = None
            return TorqueSet(False, SAFE)
        if self.battery.cutoff:
            self._cutoff.refuse_walk()
        self.targets[:] = self.body.frame.measured
        self._torque(True)
        return TorqueSet(True, self._mode)

    def set_posture(self, name: str) -> PostureSet:
        """Hold a named posture (walking stops), or "stance" to go back to the gait engine's."""
        if self._mode in (SAFE, STARTING, MOTION):
            raise CommandError(f"not in mode {self._mode.value!r}"
                               + (": motion.stop first" if self._mode is MOTION else ""))
        self.gait.stop()
        if name == "stance":
            self._posture = None
            self.move_to(self.stance(), 1.5)
            return PostureSet("stance")
        if name not in POSTURES:
            raise CommandError(f"unknown posture {name!r}; known: stance, {', '.join(POSTURES)}")
        pose = [POSTURES[name][j.name] for j in self.body.joints]
        self.move_to(pose, 1.5)
        self._posture = pose
        return PostureSet(name)

    def estop(self, why: str = "emergency stop requested") -> SafeNow:
        """Emergency stop: the safe state at once."""
        self._faults.raise_("estop", why)
        self.enter_safe(f"estop: {why}")
        return SafeNow(self.config.safe_state)

    def _playing(self) -> str:
        return "the get-up" if self.player.getting_up else f"motion {self.player.playing!r}"

    def play_motion(self, name: str, hold: bool = False) -> MotionStarted:
        """Play a motion from where the joints are (the first move rate-limited); afterwards
        the robot moves to its offset posture, or with `hold` keeps the motion's last pose.
        Refused while walking: the walk must have stopped (status: stopped)."""
        if self.stop_requested.is_set():
            raise CommandError("the daemon is stopping")
        self._cutoff.refuse_walk()
        if self._mode in (SAFE, STARTING, MOTION, BALL_FOLLOW):
            raise CommandError(f"cannot play a motion in mode {self._mode.value!r}: " + {
                "safe": "mode.set idle first to stand up (getup after a fall)",
                "starting": "wait until the robot stands (status: ready)",
                "motion": f"{self._playing()} is under way: motion.stop first",
                "ball_follow": "ball following drives the walk; mode.set idle first"}[self._mode])
        if self.gait.walking or not self.gait.stopped:
            raise CommandError("cannot play a motion while walking: walk.stop first, then play "
                               "it once the walk has ramped down (status: stopped)")
        blocking = self._faults.bits & WALK_BLOCKERS
        if blocking:
            raise CommandError("cannot play a motion while faults are active: "
                               + self._faults.describe())
        if name not in self.motions:
            raise CommandError(f"no motion {name!r}; known: "
                               + (", ".join(sorted(self.motions)) or "none"))
        self._motion_from = self._mode
        self._move = None
        self._posture = None
        self._auto_getups = 0
        self.player.play(name, self.targets, hold)
        self._enter(MOTION)
        return MotionStarted(name, hold)

    def stop_motion(self, brake: bool = False) -> MotionStopping | MotionStopped:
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
            return MotionStopping(what)
        getting_up = player.getting_up
        self._abort_motion("motion.stop")
        if getting_up:
            self._enter(SAFE)
        else:
            self._enter(self._motion_from)
            self._posture = list(self.targets)
        return MotionStopped(what, self._mode)

    def getup(self) -> GettingUp:
        """After a fall (the safe state): get up with the motion the accelerometer asks for,
        once the robot lies still; then stand in the offset posture, mode idle."""
        if self.config.recover == "off":
            raise CommandError("fall.recover is off in the daemon's configuration: stand the "
                               "robot on its feet by hand, then mode.set idle")
        if self.stop_requested.is_set():
            raise CommandError("the daemon is stopping")
        self._cutoff.refuse_walk()
        if self.player.getting_up:
            raise CommandError("already getting up")
        if self._mode is not SAFE:
            raise CommandError(f"the robot is not down (mode {self._mode.value!r}): getup is for "
                               "after a fall, in the safe state")
        blocking = self._faults.bits & GETUP_BLOCKERS
        if blocking:
            raise CommandError("cannot get up while faults are active: "
                               + self._faults.describe())
        self._auto_getups = 0
        self._begin_getup()
        return GettingUp(SETTLING)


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


# Each command's way into the loop (Loop.apply).
_APPLY: dict[type, Callable[[Loop, Any], Any]] = {
    GetStatus: lambda loop, c: loop.status(),
    WalkStart: lambda loop, c: loop.walk_start(),
    WalkStop: lambda loop, c: loop.walk_stop(),
    WalkSet: lambda loop, c: loop.walk_set(c.values),
    GaitPreset: lambda loop, c: loop.gait_preset(c.name, c.values),
    SetEngine: lambda loop, c: loop.set_engine(c.name),
    SetRegulation: lambda loop, c: loop.set_regulation(c.switches, c.params),
    SetMode: lambda loop, c: loop.set_mode(c.mode),
    SetHead: lambda loop, c: loop.set_head(c.pan, c.tilt),
    SetTorque: lambda loop, c: loop.set_torque(c.on),
    SetPosture: lambda loop, c: loop.set_posture(c.name),
    ApplyCalibration: lambda loop, c: loop.apply_calibration(c.calibration),
    Estop: lambda loop, c: loop.estop(c.why),
    PlayMotion: lambda loop, c: loop.play_motion(c.name, c.hold),
    StopMotion: lambda loop, c: loop.stop_motion(c.brake),
    GetUp: lambda loop, c: loop.getup(),
}
