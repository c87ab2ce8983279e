"""The robot in the loop: the daemon as shipped and the physics robot, in one process, in lockstep.

What every experiment, the physics tests and `darwind bench physics` run. The daemon is
darwind.daemon.Daemon, started as `darwind run --port dxlsim:// --no-socket` starts it: its own
port opening, start-up (calibration, BodyIO with the foot decoders, bring-up, the slow move to
standing) and its own loop (darwind.loop.Loop.run: supervision, fall detection, behaviour, CPG,
servo conversion with the calibration's offsets, telemetry). The robot is a
darwind.sim.SimulatedRobot with its MuJoCo body behind the in-process simulated bus
(``dxlsim://``): nothing but bytes passes between the two.

Time is simulated. One darwind.sim.ManualClock is the port's clock and the loop's: the loop's
ticker (darwind.ticker) waits for each deadline by moving that clock on to it instead of
sleeping, and the body moves at each of the loop's bus requests to the request's time. So a
simulated second costs what the CPU needs, and every run is the same run.

The world has its turn after every cycle (Loop.run's `until`): `Rig.each_cycle` callbacks (a
push, a ruler) see the body as the cycle's SYNC_WRITE left it, and any of them may end the run
there. The head camera (`attach_camera`)
stands in for the vision process of `darwind run --sim`: at 30 frames per second of simulated
time it renders the head's view as the real camera delivers it, flips it as the camera source
does, runs the daemon's detector and posts the observation where the vision process would (the
daemon's vision mailbox); the loop takes it in its next cycle. Ground truth (`Rig.truth`, the
PhysicsBody) is for the callbacks and the measurements only; nothing of the daemon reads it.

The robot starts as a previous run of the daemon leaves it: DXL power on (start-up waits for
the servos to boot in wall time, which a simulated clock does not see pass) and the body resting
in the daemon's crouch (darwind.robot.postures), square to the floor; the daemon's start-up
stands it up, as it does on the robot.
"""

from __future__ import annotations

import dataclasses
import gc
from typing import TYPE_CHECKING, Any, Callable

from darwind.cli import build_parser
from darwind.config import DaemonConfig, load_config
from darwind.daemon import Daemon
from darwind.loop import Loop
from darwind.robot.calibration import load_calibration
from darwind.sim import ManualClock, SimConfig, SimulatedRobot, config_from_options
from darwind.vision.detect import detect_ball
from darwind.vision.observation import Observation, Status
from darwind.vision.frame import Frame
from darwind.vision.sources import ImageSource
from darwind.vision.spec import FRAME_RATE, FRAME_SIZE

if TYPE_CHECKING:
    from darwind.sim.physics.body import PhysicsBody
    from darwind.sim.physics.ranges import Variant

STAND_TIMEOUT_S = 10.0    # start-up moves for 3 s (daemon.yaml startup.move_s); this is ample
STAND_STILL_S = 1.0       # then the robot stands still this long before anything is asked of it:
#                           the servos' lag leaves it swaying when the move ends, and Table 2
#                           without regulation falls when it starts walking at that moment
PORT_URL = "dxlsim://"

Callback = Callable[["Rig"], bool]   # True ends the run after this cycle


def sim_options(*, slope_deg: float = 0.0, ball: tuple[float, float] | None = None,
                seed: int = 0, physics: bool = True, fall: str | None = None
                ) -> dict[str, list[str]]:
    """The simulator options (as `--sim-options` spells them) of the rig's robot."""
    options = {"physics": ["on" if physics else "off"], "power": ["on"], "seed": [str(seed)]}
    if fall is not None:
        options["fall"] = [fall]
    if slope_deg:
        options["slope"] = [f"{slope_deg:g}"]
    if ball is not None:
        options["ball"] = ["{:g},{:g}".format(*ball)]
    return options


def with_preset(config: DaemonConfig, preset: str) -> DaemonConfig:
    """`config` with the gait preset the daemon starts with (daemon.yaml gait.preset)."""
    return dataclasses.replace(config, gait=dataclasses.replace(config.gait, preset=preset))


def with_engine(config: DaemonConfig, engine: str) -> DaemonConfig:
    """`config` with the gait engine the daemon starts with (daemon.yaml gait.engine)."""
    return dataclasses.replace(config, gait=dataclasses.replace(config.gait, engine=engine))


class Rig:
    """The daemon's loop on the physics robot, on a simulated clock; see the module docstring.

    `preset` is the CPG table the daemon starts with (default: the configuration's, Table 2),
    `engine` the gait engine it walks with ("cpg" or "zmp"; default: the configuration's, the
    CPG); `slope_deg`, `ball` and `seed` place the physics robot's scene; `variant` gives its body
    other values of its uncertain parameters (darwind.sim.physics.ranges). `physics=False` gives the
    kinematic robot instead (no body, no truth, no camera): the daemon on a simulated clock for
    tests that need no physics; `fall` ("forward@T", the simulator's fall fault) tips that
    robot's IMU over at T s.
    """

    def __init__(self, preset: str | None = None, *, engine: str | None = None,
                 slope_deg: float = 0.0,
                 ball: tuple[float, float] | None = None, seed: int = 0, physics: bool = True,
                 config: DaemonConfig | None = None, calibration: Any = None,
                 variant: Variant | None = None, fall: str | None = None) -> None:
        config = config if config is not None else load_config()
        if preset is not None:
            config = with_preset(config, preset)
        if engine is not None:
            config = with_engine(config, engine)
        self.clock = ManualClock(0.0)
        sim = config_from_options(sim_options(slope_deg=slope_deg, ball=ball, seed=seed,
                                              physics=physics, fall=fall))
        backend = _crouched(sim, variant) if physics else None
        self.robot: SimulatedRobot = SimulatedRobot(sim, start=self.clock(), body=backend)
        self._truth: PhysicsBody | None = backend.body if backend is not None else None
        self.each_cycle: list[Callback] = []
        self.camera: HeadCamera | None = None
        args = build_parser().parse_args(["run", "--port", PORT_URL, "--no-socket"])
        self.daemon: Daemon = Daemon(args, config, calibration if calibration is not None
                                     else load_calibration(), clock=self.clock,
                                     sleep=self.clock.sleep)
        try:
            bus = self.daemon.open(clock=self.clock, robot=self.robot)
            self.loop: Loop = self.daemon.start_robot(bus)
            self.daemon.loop = self.loop
        except BaseException:
            self.close()
            raise

    @property
    def truth(self) -> PhysicsBody:
        """The physics body: ground truth and disturbances, for callbacks and measurements."""
        if self._truth is None:
            raise RuntimeError("the kinematic robot has no physics body (Rig(physics=True))")
        return self._truth

    @property
    def time(self) -> float:
        """Simulated seconds since the rig was built."""
        return self.clock()

    def _after_cycle(self) -> bool:
        """The world's turn after a cycle: the camera, then every callback; True to end."""
        if self.camera is not None:
            self.camera.tick()
        ended = False
        for callback in self.each_cycle:
            ended = bool(callback(self)) or ended
        return ended

    def run(self, seconds: float, until: Callable[[], bool] | None = None,
            each: Callable[[Rig], Any] | None = None) -> str:
        """Run the daemon's loop for `seconds` of simulated time, or until an `each_cycle`
        callback or `until()` ends it, calling `each` after every cycle of this run; the loop's
        answer ("done", or "stopped" once a stop request has crouched the robot)."""
        if each is not None:
            def watch(rig: Rig) -> bool:
                each(rig)
                return False        # watches, never ends the run
            self.each_cycle.append(watch)

        def ended() -> bool:
            return self._after_cycle() or (until is not None and until())

        try:
            return self.loop.run(max_cycles=max(1, round(seconds / self.loop.dt)), until=ended)
        finally:
            if each is not None:
                self.each_cycle.pop()

    def stand(self) -> bool:
        """Run until the daemon reports ready (standing in the offset posture, mode idle), then
        STAND_STILL_S more, as a person waits for the robot to stop swaying before sending it a
        walk; False if it did not stand (it fell, or a fault: `loop.fault_text` says)."""
        self.run(STAND_TIMEOUT_S, until=lambda: self.loop.ready)
        if self.loop.ready and self.loop.mode == "idle":
            self.run(STAND_STILL_S)
        return self.loop.ready and self.loop.mode == "idle"

    def standing(self) -> Rig:
        """`stand`, or RuntimeError naming the mode and faults; the rig, standing."""
        if not self.stand():
            raise RuntimeError(f"the daemon did not stand the robot up within "
                               f"{STAND_TIMEOUT_S:g} s: mode {self.loop.mode}, faults "
                               f"{self.loop.fault_text or 'none'}")
        return self

    def stop(self, timeout_s: float = 30.0) -> str:
        """What SIGTERM does: request the stop and run the loop until it has ramped the walk down
        and crouched ("stopped"), or `timeout_s` of simulated time ("done")."""
        self.daemon.request_stop("the experiment ended")
        return self.run(timeout_s)

    def attach_camera(self) -> HeadCamera:
        """The head camera and the daemon's detector in place of the vision process."""
        if self.camera is None:
            self.camera = HeadCamera(self)
            self.loop.attach_camera(_no_gaze)   # as the daemon does for any camera
        return self.camera

    def close(self) -> None:
        """Close the port, release the robot's renderers, let the collector free it all."""
        self.daemon.close_port()
        self.robot.close()
        if self._truth is not None:
            self._truth.close()
        gc.unfreeze()   # Loop.run froze everything it found; a closed rig is garbage


def _crouched(sim: SimConfig, variant: Variant | None = None) -> Any:
    """The physics body of `sim`'s scene (with `variant`'s uncertain parameters, if given),
    resting in the daemon's crouch."""
    from darwind.robot.postures import POSTURES
    from darwind.sim.physics.backend import PhysicsBackend
    from darwind.sim.physics.body import PhysicsBody
    from darwind.sim.physics.model import Ball, Scene
    scene = Scene(slope_deg=sim.slope_deg,
                  ball=Ball(position=sim.ball) if sim.ball is not None else None)
    body = PhysicsBody(scene, seed=sim.seed, pose=POSTURES["crouch"])
    if variant is not None:
        body.vary(variant)
        body.reset(POSTURES["crouch"])
    return PhysicsBackend(body)


def _no_gaze(pan_deg: float, tilt_deg: float) -> None:
    """The physics camera sees where the head is: it needs no telling (VisionProcess.set_gaze
    feeds only a synthetic source)."""


class HeadCamera:
    """The physics robot's head camera with the daemon's detector, posting to its vision mailbox.

    A frame is due every 1/30 s of the body's simulated time (darwind.sim.camera.CAMERA_RATE,
    as the simulator's camera server takes them); it is rendered from the body as it stands,
    turned upright and sized by the camera source's own code (darwind.vision.sources: the
    DARwIn-OP's camera is mounted upside down), searched with darwind.vision.detect.detect_ball
    and the calibration's ball thresholds, and put into the daemon's vision mailbox stamped with
    the simulated time.
    """

    def __init__(self, rig: Rig) -> None:
        from darwind.sim.camera import CAMERA_RATE
        from darwind.vision.calibration import BallThresholds
        self.rig = rig
        self.rate = CAMERA_RATE
        self.thresholds = BallThresholds.from_settings(rig.daemon.calibration.ball)
        self.frames = 0
        self.frames_with_ball = 0
        self._source = BodySource(rig.truth)

    def tick(self) -> None:
        """Take, detect and post a frame if one is due by the body's time."""
        if self.rig.truth.time + 1e-9 < self.frames / self.rate:
            return
        frame = self._source.read_at(self.rig.time)
        detection = detect_ball(frame.image, self.thresholds)
        self.frames += 1
        self.frames_with_ball += detection is not None
        status = Status.NO_BALL if detection is None else Status.BALL
        self.rig.daemon.vision.put(Observation(frame.timestamp, status, detection, frame.index))


class BodySource(ImageSource):
    """The head camera rendered from the body at a given moment, sized and flipped as
    CameraSource treats the real camera's frames."""

    live = True

    def __init__(self, body: PhysicsBody) -> None:
        self.body = body
        self.size = FRAME_SIZE
        self.fps = FRAME_RATE
        self.flip = True
        self._index = 0

    def read_at(self, stamp: float) -> Frame:
        """The frame of the body as it stands now, stamped `stamp`."""
        return self._frame(self.body.render_head(), stamp)

    def read(self) -> Frame:
        """The frame of the body as it stands now, stamped with its simulated time."""
        return self.read_at(self.body.time)

    def close(self) -> None:
        """Nothing to release: the body owns its renderer."""
