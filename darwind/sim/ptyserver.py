"""The simulated robot behind a pseudo-terminal: any program opens it by path as a serial port.

`PtyServer.serve` owns one pty: the client (the daemon, ROBOTIS's SDK, a terminal tool) opens the
slave's path; the server reads the client's bytes from the master, hands them to
`SimulatedRobot.handle` and writes each reply's bytes to the master when the modelled link has
delivered them (the wire, then the FTDI chip's latency timer: darwind.sim.usb). One thread,
one selector over the master and a wake-up pipe, timeouts computed from the next reply due: no
busy loop. The server holds the slave open itself, so a client may close and
reopen the port without the pty hanging up.

The ``unplug`` fault closes the pty (the client's reads and writes fail, as when the USB cable
is pulled) and, when the window ends, creates a new one and announces its path again; with a
``link`` the symlink is removed while unplugged and re-pointed at the new pty, like the udev
rule's stable name.
"""

from __future__ import annotations

import math
import os
import selectors
import time
import tty
from collections import deque
from typing import Callable

from darwind.sim.robot import Reply, SimulatedRobot
from darwind.sim.usb import LatencyTimer

_READ_CHUNK = 4096


class PtyServer:
    """Serves one SimulatedRobot on a pseudo-terminal until `stop` is called."""

    def __init__(self, robot: SimulatedRobot, announce: Callable[[str], None],
                 link: str | None = None, clock: Callable[[], float] = time.monotonic) -> None:
        self.robot = robot
        self.announce = announce
        self.link = link
        self.clock = clock
        self.path: str | None = None
        self._master: int | None = None
        self._slave: int | None = None
        self._wire: deque[Reply] = deque()
        self._usb = LatencyTimer(robot.config.usb_latency_ms * 1e-3, clock())
        self._out = bytearray()
        self._want_write = False
        self._wake_r, self._wake_w = os.pipe()
        os.set_blocking(self._wake_w, False)
        self._stopping = False
        self._selector = selectors.SelectSelector()  # microsecond timeouts, a handful of fds
        self._selector.register(self._wake_r, selectors.EVENT_READ)

    def stop(self) -> None:
        """Ask `serve` to return (safe to call from a signal handler)."""
        self._stopping = True
        try:
            os.write(self._wake_w, b"x")
        except BlockingIOError:
            pass  # a wake-up is already pending

    def serve(self) -> None:
        """Run until `stop`: open the pty, answer the client, follow the unplug windows."""
        try:
            while not self._stopping:
                now = self.clock()
                present = self.robot.port_present(now)
                if present and self._master is None:
                    self._plug()
                elif not present and self._master is not None:
                    self._unplug()
                self._deliver(now)
                tick_at = self.robot.tick(now)
                for key, events in self._selector.select(self._timeout(now, tick_at)):
                    if key.fd == self._wake_r:
                        os.read(self._wake_r, _READ_CHUNK)
                    elif events & selectors.EVENT_READ:
                        self._receive(key.fd)
                    if self._master is not None and events & selectors.EVENT_WRITE:
                        self._flush(self._master)
        finally:
            if self._master is not None:
                self._unplug()
            self._selector.close()
            os.close(self._wake_r)
            os.close(self._wake_w)

    def _timeout(self, now: float, tick_at: float) -> float | None:
        """Seconds until something is due: the next reply, an unplug window edge, or the next
        tick of a wall-clock body (`tick_at`)."""
        robot = self.robot
        due = [robot.start + robot.faults.next_unplug_edge(now - robot.start), tick_at]
        if self._wire:
            due.append(self._wire[0].at)
        soonest = min(due)
        return None if soonest == math.inf else max(0.0, soonest - now)

    def _plug(self) -> None:
        master, slave = os.openpty()
        tty.setraw(slave)
        os.set_blocking(master, False)
        self._master, self._slave = master, slave
        self.path = os.ttyname(slave)
        self._wire.clear()
        self._out.clear()
        self._want_write = False
        self._selector.register(master, selectors.EVENT_READ)
        if self.link:
            tmp = f"{self.link}.tmp{os.getpid()}"
            os.symlink(self.path, tmp)
            os.replace(tmp, self.link)
        self.announce(self.path)

    def _unplug(self) -> None:
        master, slave = self._master, self._slave
        if master is None or slave is None:
            return
        self._selector.unregister(master)
        os.close(master)
        os.close(slave)
        self._master = self._slave = None
        if self.link:
            try:
                os.unlink(self.link)
            except FileNotFoundError:
                pass

    def _receive(self, master: int) -> None:
        try:
            data = os.read(master, _READ_CHUNK)
        except BlockingIOError:
            return
        robot = self.robot
        self._wire.extend(self._usb.deliver(robot.handle(data, self.clock()), robot.byte_time))

    def _deliver(self, now: float) -> None:
        """Queue the replies that have arrived by `now` and write what the pty takes."""
        wire = self._wire
        while wire and wire[0].at <= now:
            self._out += wire.popleft().data
        if self._master is not None:
            self._flush(self._master)

    def _flush(self, master: int) -> None:
        if self._out:
            try:
                written = os.write(master, self._out)
            except BlockingIOError:
                written = 0
            del self._out[:written]
        if bool(self._out) != self._want_write:   # wait for room only while bytes wait
            self._want_write = bool(self._out)
            events = selectors.EVENT_READ | (selectors.EVENT_WRITE if self._out else 0)
            self._selector.modify(master, events)
