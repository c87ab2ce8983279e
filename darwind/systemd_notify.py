"""sd_notify without libsystemd: one AF_UNIX datagram per message to $NOTIFY_SOCKET.

The protocol (sd_notify(3)): newline-separated KEY=VALUE assignments in one datagram; an address
starting with '@' is in the abstract namespace (the '@' stands for a leading NUL byte). Under
WatchdogSec= systemd also sets $WATCHDOG_USEC (and $WATCHDOG_PID: the watchdog is ours only if it
names this process); WATCHDOG=1 must then arrive at least that often, and sd_watchdog_enabled(3)
recommends every half of it.

Safe to call from the real-time loop: without $NOTIFY_SOCKET every call is a no-op; a message is
sent with MSG_DONTWAIT on a socket opened once, so it never blocks; a failure is counted in
``failures`` and never raised, because a daemon must not stop walking over a lost status line.
"""

from __future__ import annotations

import logging
import os
import socket
from typing import Mapping

log = logging.getLogger("darwind.systemd")

_WATCHDOG = b"WATCHDOG=1"
_FLAGS = socket.MSG_DONTWAIT | socket.MSG_NOSIGNAL


def notify_address(value: str | None) -> str | bytes | None:
    """$NOTIFY_SOCKET as a socket address (bytes with a NUL for '@'), None if unusable."""
    if not value:
        return None
    if value.startswith("@"):
        return b"\0" + os.fsencode(value[1:])
    if value.startswith("/"):
        return value
    return None  # vsock: and other transports: not for a robot's daemon


def watchdog_timeout(environ: Mapping[str, str], pid: int) -> float | None:
    """The watchdog timeout in seconds that systemd set for process pid, or None."""
    owner = environ.get("WATCHDOG_PID")
    if owner is not None and owner != str(pid):
        return None
    try:
        usec = int(environ.get("WATCHDOG_USEC", ""))
    except ValueError:
        return None
    return usec / 1e6 if usec > 0 else None


class Notifier:
    """The service manager's notification socket, or a no-op outside systemd."""

    def __init__(self, environ: Mapping[str, str] = os.environ) -> None:
        raw = environ.get("NOTIFY_SOCKET")
        self.address = notify_address(raw)
        if raw and self.address is None:
            log.warning("NOTIFY_SOCKET=%r is not a path or an abstract address; not notifying",
                        raw)
        self.watchdog_timeout = watchdog_timeout(environ, os.getpid())
        # WATCHDOG=1 at half the timeout, as sd_watchdog_enabled(3) recommends.
        self.ping_interval = None if self.watchdog_timeout is None else self.watchdog_timeout / 2
        self.sent = 0
        self.failures = 0
        self._last_ping: float | None = None
        self._sock: socket.socket | None = None
        if self.address is not None:
            self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)

    @property
    def enabled(self) -> bool:
        """Whether a service manager listens."""
        return self._sock is not None

    def send(self, payload: bytes) -> bool:
        """Send one datagram; False (and counted) if it could not go now."""
        if self._sock is None or self.address is None:   # (a socket exists only with an address)
            return False
        try:
            self._sock.sendto(payload, _FLAGS, self.address)
        except OSError:
            self.failures += 1
            return False
        self.sent += 1
        return True

    def notify(self, **assignments: str) -> bool:
        """Send KEY=VALUE assignments in one message (values made one line each)."""
        lines = [f"{key}={' '.join(str(value).splitlines())}" for key, value in assignments.items()]
        return self.send("\n".join(lines).encode("utf-8", "replace"))

    def ready(self, status: str | None = None) -> bool:
        """READY=1: start-up is complete (the robot reached its posture)."""
        return self.notify(READY="1", **({"STATUS": status} if status else {}))

    def status(self, text: str) -> bool:
        """STATUS=: the line `systemctl status` shows (mode changes, faults)."""
        return self.notify(STATUS=text)

    def stopping(self, status: str | None = None) -> bool:
        """STOPPING=1: shutdown has begun."""
        return self.notify(STOPPING="1", **({"STATUS": status} if status else {}))

    def watchdog(self) -> bool:
        """WATCHDOG=1 now: the loop is alive."""
        return self.send(_WATCHDOG)

    def keepalive(self, now: float) -> bool:
        """WATCHDOG=1 if ping_interval has passed since the last one (call every cycle)."""
        if self.ping_interval is None or self._sock is None:
            return False
        if self._last_ping is not None and now - self._last_ping < self.ping_interval:
            return False
        self._last_ping = now
        return self.watchdog()

    def close(self) -> None:
        """Close the socket; later calls are no-ops."""
        if self._sock is not None:
            self._sock.close()
            self._sock = None
