"""The command socket: a Unix stream socket server speaking newline-delimited JSON-RPC 2.0.

It runs in its own thread around one ``selectors`` selector; every socket is non-blocking and the
thread never waits for a client or for the loop. A handler runs in this thread and must not block:
to reach the loop it submits a command to the ``Inbox`` and returns the ``Pending`` instead of
waiting on it. The server keeps the request open and polls ``Pending.done`` on every wakeup
(at most ``POLL_INTERVAL`` apart while any reply is outstanding), answering when the loop has
applied the command or with a TIMEOUT error after ``reply_timeout``. Why polling, not a worker
thread per request: the loop resolves a command within one 8 ms cycle, so a 2 ms poll adds little
latency; there is no pool to size, no lock, no thread that could pile up behind a stalled loop, and
each connection's replies stay in request order.

Protection, per connection: SO_PEERCRED (and SO_PEERGROUPS, so supplementary groups count) against
an allow-list, a cap on line length, a token-bucket request rate (a client over it gets RATE_LIMITED
and is not read again until a token is due, so a flood costs the daemon nothing), a cap on clients,
and a bounded output buffer: a client that does not read its replies or telemetry is dropped, never
waited for.

``ControlServer`` composes the parts, each in its own module: binding the socket
(darwind.control.listener), the peer check (peers), the rate limit (ratelimit), the rounds that
share the interpreter with the loop (rounds), running the handlers (dispatch) and telemetry
subscriptions (subscriptions). This module frames lines, queues output, and drives the rounds.
"""

from __future__ import annotations

import errno
import logging
import os
import selectors
import socket
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import darwind
from darwind.control import jsonrpc
from darwind.control.connection import Connection, ServerStats, Wait
from darwind.control.dispatch import Dispatcher
from darwind.control.jsonrpc import Method, RpcError
from darwind.control.listener import SYSTEM_SOCKET, Listener, ServerError, prepare, socket_path
from darwind.control.methods import PROTOCOL_VERSION
from darwind.control.peers import Peer, forbidden, peer_of
from darwind.control.ratelimit import TokenBucket, rate_limited
from darwind.control.rounds import NextWake, Rounds
from darwind.control.subscriptions import Subscriptions, Telemetry

# What importers of the server use; binding's names live in darwind.control.listener.
__all__ = ["ControlServer", "SYSTEM_SOCKET", "ServerConfig", "ServerError", "ServerStats",
           "socket_path"]

log = logging.getLogger("darwind.control")

POLL_INTERVAL = 0.002  # s between checks of outstanding Pendings
RECV_SIZE = 65536


@dataclass(frozen=True)
class ServerConfig:
    """Where the socket is and the limits that protect the daemon from its clients."""

    path: str
    allow_uids: frozenset[int] = field(default_factory=lambda: frozenset({0, os.getuid()}))
    allow_gids: frozenset[int] = field(default_factory=lambda: frozenset({os.getgid()}))
    max_clients: int = 8
    max_line: int = 64 * 1024
    max_batch: int = 32
    rate: float = 50.0        # requests per second per client (a batch entry counts as one)
    burst: int = 50           # requests a client may send at once
    max_output: int = 256 * 1024  # bytes of unsent replies and telemetry before a client is dropped
    reply_timeout: float = 2.0    # s the loop has to apply a command
    max_subscriptions: int = 4    # telemetry subscriptions per client

    def __post_init__(self) -> None:
        if self.burst < self.max_batch:
            raise ValueError(f"burst {self.burst} < max_batch {self.max_batch}: a full batch "
                             "could never pass the rate limit")


class ControlServer:
    """The command socket server; ``start()`` binds and runs it in a thread, ``stop()`` ends it."""

    def __init__(self, methods: Sequence[Method], config: ServerConfig,
                 telemetry: Telemetry | None = None, next_wake: NextWake | None = None) -> None:
        self.config = config
        self.stats = ServerStats()
        # The fields telemetry.subscribe sends when it names none: all that its schema declares.
        subscribe = next((m for m in methods if m.name == "telemetry.subscribe"), None)
        fields = [p.choices for p in subscribe.params if p.name == "fields"] if subscribe else []
        declared = tuple(fields[0]) if fields and fields[0] is not None else None
        self._subscriptions = Subscriptions(telemetry, declared, config.max_subscriptions)
        self._dispatch = Dispatcher(methods, {
            "telemetry.subscribe": self._subscriptions.subscribe,
            "telemetry.unsubscribe": self._subscriptions.unsubscribe,
        }, config.reply_timeout, self.stats)
        self._rounds = Rounds(next_wake)
        self._clients: dict[socket.socket, Connection] = {}
        self._selector = selectors.DefaultSelector()
        self._listener: Listener | None = None
        self._wake_r, self._wake_w = socket.socketpair()
        self._stopping = threading.Event()
        self._thread: threading.Thread | None = None
        self._hello = jsonrpc.encode(jsonrpc.notification(
            "hello", {"daemon": "darwind", "version": darwind.__version__,
                      "protocol": PROTOCOL_VERSION}))

    # -- life cycle --------------------------------------------------------------------------

    @staticmethod
    def prepare(path: str) -> None:
        """Check that a socket can be bound at `path`, or raise ServerError saying why
        (darwind.control.listener.prepare). The daemon calls this before it moves the robot,
        so a second daemon stops before it touches anything; ``start`` calls it again."""
        prepare(path)

    def start(self) -> None:
        """Bind the socket (errors raise here, in the caller) and serve in a background thread."""
        self._listener = Listener(self.config.path)
        for sock in (self._listener.sock, self._wake_r):
            sock.setblocking(False)
            self._selector.register(sock, selectors.EVENT_READ)
        self._thread = threading.Thread(target=self._run, name="darwind-control", daemon=True)
        self._thread.start()
        log.info("command socket listening at %s", self.config.path)

    def stop(self, timeout: float = 2.0) -> None:
        """Stop serving, close every connection and remove the socket file (if still ours)."""
        self._stopping.set()
        try:
            self._wake_w.send(b"\0")
        except OSError:
            pass  # the wake-up pipe is full: the thread is awake anyway
        if self._thread is not None:
            self._thread.join(timeout)
        for client in list(self._clients.values()):
            self._close(client)
        if self._listener is not None:
            self._listener.close()
        self._selector.close()
        self._wake_r.close()
        self._wake_w.close()

    def __enter__(self) -> "ControlServer":
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # -- the thread --------------------------------------------------------------------------

    def _run(self) -> None:
        """Until stop(): wait for something to do, do a round of it, rest."""
        try:
            while not self._stopping.is_set():
                self._round(self._selector.select(self._timeout(time.monotonic())))
                time.sleep(self._rounds.rest(time.monotonic()))
        except Exception:
            log.exception("the command socket server failed; closing it")
            raise

    def _round(self, events: list[tuple[selectors.SelectorKey, int]]) -> None:
        """Serve what select() found ready, then deferred input, replies and telemetry, for at
        most about ROUND_BUDGET (darwind.control.rounds): what is left when it runs out waits
        for the next round."""
        self._rounds.begin(time.monotonic())
        listener = self._listener.sock if self._listener is not None else None
        for key, mask in events:
            if key.fileobj is listener:
                self._accept()
            elif key.fileobj is self._wake_r:
                self._wake_r.recv(64)
            else:
                client = self._clients.get(key.fileobj)  # type: ignore[call-overload]
                if client is not None:
                    self._guarded(client, self._ready, client, mask)
        now = time.monotonic()
        clients = self._rounds.in_turn(list(self._clients.values()))
        for client in clients:
            self._guarded(client, self._tick, client, now)
        self._subscriptions.publish(clients, now, self._rounds, self._connected, self._send_guarded)

    def _guarded(self, client: Connection, step: Callable[..., None], *args: Any) -> None:
        """Run one client's step; a bug it hits costs that client its connection, no one else."""
        try:
            step(*args)
        except Exception:
            log.exception("serving %s failed", client.peer)
            if client.sock in self._clients:
                self._close(client, "the server failed serving it (a bug: see the traceback)")

    def _ready(self, client: Connection, mask: int) -> None:
        if mask & selectors.EVENT_WRITE:
            self._flush(client)
        if (mask & selectors.EVENT_READ and client.sock in self._clients
                and not self._rounds.spent()):
            self._read(client, time.monotonic())

    def _timeout(self, now: float) -> float | None:
        """How long the selector may sleep: until the next poll, resume or telemetry."""
        deadlines: list[float] = []
        for client in self._clients.values():
            if client.waiting:
                deadlines.append(now + POLL_INTERVAL)
            if client.paused_until is not None:
                deadlines.append(client.paused_until)
            if client.deferred:
                deadlines.append(now)
            deadlines.extend(sub.due for sub in client.subscriptions.values())
        return max(0.0, min(deadlines) - now) if deadlines else None

    def _tick(self, client: Connection, now: float) -> None:
        """Resume a client whose rate-limit pause is over or whose input a round deferred; send
        replies the loop completed."""
        if client.paused_until is not None and now >= client.paused_until:
            client.paused_until = None
            client.deferred = True
        if not self._rounds.spent():
            if client.deferred:
                client.deferred = False
                self._process(client, now)
            self._complete(client, now)
        if client.sock in self._clients:
            if client.eof and not client.replies and not client.outbuf:
                self._close(client)
            else:
                self._watch(client)

    def _watch(self, client: Connection) -> None:
        """Make the selector watch for what the client needs: input unless paused, output if any."""
        want = 0
        if not client.eof and client.paused_until is None and not client.deferred:
            want |= selectors.EVENT_READ
        if client.outbuf:
            want |= selectors.EVENT_WRITE
        if want == client.events:
            return
        if client.events == 0:
            self._selector.register(client.sock, want)
        elif want == 0:
            self._selector.unregister(client.sock)
        else:
            self._selector.modify(client.sock, want)
        client.events = want

    # -- connections -------------------------------------------------------------------------

    def _accept(self) -> None:
        """Accept the connections waiting, as many as the round's budget allows."""
        assert self._listener is not None
        while not self._rounds.spent():
            try:
                sock, _ = self._listener.sock.accept()
            except (BlockingIOError, InterruptedError):
                return
            except OSError as exc:  # EMFILE and the like: log, keep serving the others
                log.error("cannot accept a connection: %s", exc.strerror)
                return
            self._rounds.started()
            sock.setblocking(False)
            peer = peer_of(sock)
            refusal = self._refusal(peer)
            if refusal is not None:
                code, message = refusal
                self.stats.refused += 1
                log.warning("refused %s: %s", peer, message)
                self._refuse(sock, RpcError(code, message))
                continue
            client = Connection(sock, peer, TokenBucket.full(self.config.rate, self.config.burst,
                                                             time.monotonic()))
            self._clients[sock] = client
            self.stats.accepted += 1
            self.stats.clients = len(self._clients)
            log.debug("connected: %s", peer)
            self._send(client, self._hello)

    def _refusal(self, peer: Peer) -> tuple[int, str] | None:
        """Why this peer may not connect, or None."""
        cfg = self.config
        denied = forbidden(peer, cfg.allow_uids, cfg.allow_gids)
        if denied is not None:
            return jsonrpc.FORBIDDEN, denied
        if len(self._clients) >= cfg.max_clients:
            return (jsonrpc.TOO_MANY_CLIENTS,
                    f"too many clients: darwind serves at most {cfg.max_clients} at once "
                    "(each `darwinctl watch` counts); close one and retry")
        return None

    @staticmethod
    def _refuse(sock: socket.socket, error: RpcError) -> None:
        """Tell a refused peer why, if its socket takes it at once, and hang up."""
        try:
            sock.send(jsonrpc.encode(jsonrpc.error_response(None, error)),
                      socket.MSG_DONTWAIT | socket.MSG_NOSIGNAL)
        except OSError:
            pass  # it is gone already; the refusal is logged
        sock.close()

    def _connected(self, client: Connection) -> bool:
        return client.sock in self._clients

    def _close(self, client: Connection, reason: str | None = None) -> None:
        if reason is not None:
            self.stats.dropped += 1
            log.warning("dropped %s: %s", client.peer, reason)
        if client.events:
            self._selector.unregister(client.sock)
            client.events = 0
        self._clients.pop(client.sock, None)
        self.stats.clients = len(self._clients)
        client.sock.close()

    # -- input -------------------------------------------------------------------------------

    def _read(self, client: Connection, now: float) -> None:
        try:
            data = client.sock.recv(RECV_SIZE)
        except (BlockingIOError, InterruptedError):
            return
        except OSError as exc:
            self._close(client, f"receive failed: {exc.strerror}")
            return
        if not data:
            client.eof = True
            if client.inbuf and not client.discarding:
                log.debug("%s hung up inside a line; %d bytes dropped unexecuted",
                          client.peer, len(client.inbuf))
            client.inbuf.clear()
        else:
            client.inbuf += data
            self._process(client, now)
        if client.sock in self._clients:
            self._watch(client)

    def _process(self, client: Connection, now: float) -> None:
        """Handle the complete lines in the input buffer, until one pauses the client or the
        round's budget is spent (the rest are deferred to the next round)."""
        buf = client.inbuf
        limit = self.config.max_line
        while client.paused_until is None and client.sock in self._clients:
            if buf and self._rounds.spent():
                client.deferred = True
                return
            end = buf.find(b"\n")
            if client.discarding:
                if end < 0:
                    buf.clear()
                    return
                del buf[:end + 1]
                client.discarding = False
                continue
            if end < 0:
                if len(buf) > limit:
                    buf.clear()
                    client.discarding = True
                    self._too_long(client)
                return
            if end > limit:
                del buf[:end + 1]
                self._too_long(client)
                continue
            self._rounds.started()
            line = bytes(buf[:end])
            del buf[:end + 1]
            if line.strip():
                self._line(client, line, now)

    def _too_long(self, client: Connection) -> None:
        self.stats.errors += 1
        self._send(client, jsonrpc.encode(jsonrpc.error_response(None, RpcError(
            jsonrpc.INVALID_REQUEST,
            f"invalid request: line longer than {self.config.max_line} bytes, dropped; "
            "send smaller requests (or split the batch)"))))

    def _line(self, client: Connection, line: bytes, now: float) -> None:
        parsed = jsonrpc.parse_line(line, self._dispatch.methods, self.config.max_batch)
        entries = parsed.entries
        self.stats.requests += len(entries)
        if not client.bucket.take(len(entries), now):
            client.paused_until = client.bucket.next_token(now)
            self.stats.errors += 1
            single = None if parsed.batch else entries[0]
            if single is None or not single.notification:
                error = rate_limited(self.config.rate, self.config.burst)
                self._send(client, jsonrpc.encode(jsonrpc.error_response(
                    None if single is None else single.id, error)))
            return
        client.replies.append(self._dispatch.reply(client, parsed, now))
        self._complete(client, now)

    # -- output ------------------------------------------------------------------------------

    def _complete(self, client: Connection, now: float) -> None:
        """Send, in request order, every reply whose commands the loop has answered."""
        while client.replies and client.sock in self._clients:
            reply = client.replies[0]
            for i, slot in enumerate(reply.slots):
                if isinstance(slot, Wait):
                    settled = self._dispatch.settle(slot, now)
                    if settled is None:
                        return
                    reply.slots[i] = settled
            client.replies.popleft()
            self._rounds.started()
            answers = [s for s in reply.slots if isinstance(s, bytes)]
            if reply.batch and answers:
                self._send(client, b"[" + b",".join(answers) + b"]\n")
            elif answers:
                self._send(client, answers[0] + b"\n")

    def _send_guarded(self, client: Connection, data: bytes) -> None:
        """_send for one client, a bug in which costs only that client its connection."""
        self._guarded(client, self._send, client, data)

    def _send(self, client: Connection, data: bytes) -> None:
        """Queue bytes for a client and send what the socket takes now; drop it if over its cap."""
        if len(client.outbuf) + len(data) > self.config.max_output:
            self._close(client, f"not reading: {len(client.outbuf)} bytes unsent "
                        f"(limit {self.config.max_output})")
            return
        client.outbuf += data
        self._flush(client)

    def _flush(self, client: Connection) -> None:
        try:
            sent = client.sock.send(client.outbuf, socket.MSG_DONTWAIT | socket.MSG_NOSIGNAL)
        except (BlockingIOError, InterruptedError):
            sent = 0
        except OSError as exc:
            self._close(client, None if exc.errno in (errno.EPIPE, errno.ECONNRESET)
                        else f"send failed: {exc.strerror}")
            return
        del client.outbuf[:sent]
        self._watch(client)
