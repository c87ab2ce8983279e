"""The real-time loop: the imperative shell around the pure parts, one 8 ms cycle at a time.

Each cycle (the README's "How it is built" says the same in short):

1. wait for the absolute deadline (darwind.ticker);
2. one BULK_READ, folded into the sensor frame (darwind.robot.body);
3. apply the commands that arrived (darwind.mailbox.Inbox: commands as data,
   darwind.loop.commands, applied on the loop's thread, so nothing else ever touches the loop's
   state); supervise (fall, stale devices, servo error bits: darwind.loop.faults); the camera's
   liveness (darwind.loop.camera); behave (the mode, darwind.loop.modes: idle, walk, ball
   following, head, safe, a motion: darwind.motion.player); step the gait engine;
4. one SYNC_WRITE of goal positions (other writes only when something changed: torque, gains);
5. publish one telemetry record to the ring (darwind.loop.record); ping the systemd watchdog.

Only the loop knows about time. Faults never raise out of a cycle: they set fault bits and
move the robot to a safe behaviour. Two things do end `Loop.run`: the port vanishing (PortGone:
the daemon reopens it and starts again in a safe state) and a stop request (SIGTERM: walking
stops, the robot crouches, `run` returns). A later `run` (after a reconnect) keeps the time
base: the telemetry's time and cycle numbers go on, the gap shows as missing cycles, not as
overruns.
"""

from darwind.loop.camera import VISION_START_S
from darwind.loop.commands import CommandError
from darwind.loop.config import AUTO_GETUPS, ENGINE_MOVE_S, RECOVER, LoopConfig
from darwind.loop.core import Loop
from darwind.loop.modes import USER_MODE_NAMES, USER_MODES, Mode

__all__ = ["AUTO_GETUPS", "ENGINE_MOVE_S", "RECOVER", "USER_MODE_NAMES", "USER_MODES",
           "VISION_START_S", "CommandError", "Loop", "LoopConfig", "Mode"]
