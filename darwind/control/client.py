"""The command socket's client: one connection to darwind, its requests and replies, its
notifications, and what a failed connection means for a person (ClientError carries darwinctl's
exit code). darwinctl (darwind.control.ctl) is a command line over it; darwind.testing and the
tests use it as it is."""

from __future__ import annotations

import errno
import grp
import json
import os
import socket
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Iterator, Mapping, Sequence

from darwind.control import jsonrpc
from darwind.control.jsonrpc import RpcError

EXIT_ERROR = 1
EXIT_NOT_RUNNING = 3
EXIT_FORBIDDEN = 4
MAX_REPLY = 16 * 1024 * 1024  # a reply line longer than this is not from darwind

START_HINT = ("start it with `sudo systemctl start darwind` on the robot, or "
              "`darwind run --sim --socket PATH` on a PC (then pass the same --socket PATH, or set "
              "DARWIND_SOCKET)")


class ClientError(Exception):
    """darwinctl cannot do what was asked; the message says why and what to do."""

    def __init__(self, message: str, exit_code: int = EXIT_ERROR) -> None:
        super().__init__(message)
        self.exit_code = exit_code


def _socket_group(path: str) -> str | None:
    """The group that owns the socket (or, if it cannot be seen, its directory)."""
    for candidate in (path, os.path.dirname(os.path.abspath(path))):
        try:
            gid = os.stat(candidate).st_gid
        except OSError:
            continue
        try:
            return grp.getgrgid(gid).gr_name
        except KeyError:
            return str(gid)
    return None


def _connect_error(path: str, exc: OSError) -> ClientError:
    """What a failed connect means for a person."""
    if isinstance(exc, FileNotFoundError):
        return ClientError(f"darwind is not running: there is no socket at {path}; {START_HINT}",
                           EXIT_NOT_RUNNING)
    if isinstance(exc, ConnectionRefusedError):
        return ClientError(f"darwind is not running: nothing listens on {path} (a daemon that "
                           f"stopped left it; `journalctl -u darwind` says why); {START_HINT}",
                           EXIT_NOT_RUNNING)
    if exc.errno in (errno.EACCES, errno.EPERM):
        group = _socket_group(path)
        join = (f"join its group: `sudo usermod -aG {group} $USER`, then log in again"
                if group else "ask the robot's administrator to add you to darwind's group")
        return ClientError(f"not permitted to use {path} (the socket is 0660 in a 0750 "
                           f"directory); {join}", EXIT_FORBIDDEN)
    return ClientError(f"cannot connect to {path}: {exc.strerror}")


@dataclass
class Client:
    """A synchronous connection to darwind: ``call`` a method, or iterate ``notifications``."""

    path: str
    timeout: float = 5.0
    hello: dict[str, Any] = field(default_factory=dict)
    _sock: socket.socket | None = field(default=None, repr=False)
    _buf: bytearray = field(default_factory=bytearray, repr=False)
    _queued: deque[dict[str, Any]] = field(default_factory=deque, repr=False)
    _next_id: int = 1

    def connect(self, greeting: bool = True) -> "Client":
        """Connect and read the daemon's hello (or the reason it refuses us); without
        `greeting`, leave that first message to `receive` (a test of what darwind says)."""
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        sock.settimeout(self.timeout)
        try:
            sock.connect(self.path)
        except OSError as exc:
            sock.close()
            raise _connect_error(self.path, exc) from None
        self._sock = sock
        if not greeting:
            return self
        first = self._message()
        if "error" in first:
            error = first["error"]
            code = EXIT_FORBIDDEN if error.get("code") == jsonrpc.FORBIDDEN else EXIT_ERROR
            raise ClientError(f"darwind refused the connection: {error.get('message')}", code)
        if first.get("method") != "hello":
            raise ClientError(f"{self.path} does not speak darwind's protocol "
                              f"(it began with {jsonrpc.show(first)})")
        self.hello = first.get("params", {})
        return self

    def set_timeout(self, timeout: float) -> None:
        """Wait up to this long for each message from now on."""
        self.timeout = timeout
        if self._sock is not None:
            self._sock.settimeout(timeout)

    def close(self) -> None:
        """Hang up."""
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    def __enter__(self) -> "Client":
        return self if self._sock is not None else self.connect()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def send(self, data: bytes) -> None:
        """Send bytes as they are (a test of the daemon's protocol; scripts use call/batch)."""
        assert self._sock is not None, "connect() first"
        self._sock.sendall(data)

    def _message(self) -> dict[str, Any]:
        """The next message from the daemon: a response or a notification."""
        message = self.receive()
        if isinstance(message, list):  # a batch reply where none was asked for
            raise ClientError(f"unexpected batch reply: {jsonrpc.show(message)}")
        if not isinstance(message, dict):
            raise ClientError(f"darwind sent {jsonrpc.show(message)}, not a JSON-RPC message")
        return message

    def receive(self) -> Any:
        """The next line from the daemon, decoded, whatever it holds (a batch reply is a list)."""
        assert self._sock is not None, "connect() first"
        while True:
            end = self._buf.find(b"\n")
            if end >= 0:
                line = bytes(self._buf[:end])
                del self._buf[:end + 1]
                try:
                    message = json.loads(line)
                except ValueError:
                    raise ClientError(f"darwind sent something that is not JSON: "
                                      f"{line[:80]!r}") from None
                return message
            if len(self._buf) > MAX_REPLY:
                raise ClientError(f"a reply longer than {MAX_REPLY} bytes; not darwind?")
            try:
                data = self._sock.recv(65536)
            except socket.timeout:
                raise ClientError(f"no answer from darwind within {self.timeout:g} s "
                                  "(is its loop stalled? `journalctl -u darwind`)") from None
            except OSError as exc:
                raise ClientError(f"lost the connection to darwind: {exc.strerror}") from None
            if not data:
                raise ClientError("darwind closed the connection (did it stop? "
                                  "`journalctl -u darwind` says why)")
            self._buf += data

    def request(self, method: str, params: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """Call a method; the daemon's whole response object, with its result or its error."""
        assert self._sock is not None, "connect() first"
        ident = self._next_id
        self._next_id += 1
        self._sock.sendall(jsonrpc.encode(jsonrpc.request(method, params, ident)))
        while True:
            message = self._message()
            if "method" in message:  # a notification arrived before our reply
                self._queued.append(message)
                continue
            if message.get("id") not in (ident, None):
                continue  # a late reply to an earlier call that timed out
            return message

    def call(self, method: str, params: Mapping[str, Any] | None = None) -> Any:
        """Call a method and return its result; an error reply raises RpcError."""
        message = self.request(method, params)
        if "error" in message:
            error = message["error"]
            raise RpcError(error.get("code", jsonrpc.INTERNAL_ERROR),
                           error.get("message", "error"), error.get("data"))
        return message.get("result")

    def batch(self, calls: Sequence[tuple[str, Mapping[str, Any] | None]]
              ) -> list[dict[str, Any]]:
        """Several calls in one line, which the loop applies in one cycle; their response
        objects in the order of `calls`."""
        assert self._sock is not None, "connect() first"
        first = self._next_id
        self._next_id += len(calls)
        self._sock.sendall(jsonrpc.encode([jsonrpc.request(method, params, first + k)
                                           for k, (method, params) in enumerate(calls)]))
        while True:
            message = self.receive()
            if isinstance(message, dict) and "method" in message:
                self._queued.append(message)
                continue
            if not isinstance(message, list):
                raise ClientError(f"a batch was answered with {jsonrpc.show(message)}")
            return sorted(message, key=lambda m: (m.get("id") is None, m.get("id") or 0))

    def notifications(self) -> Iterator[dict[str, Any]]:
        """Notifications from the daemon as they arrive (blocks up to the timeout for each)."""
        while True:
            yield self._queued.popleft() if self._queued else self._message()


# -- output ------------------------------------------------------------------------------------
