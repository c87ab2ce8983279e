"""Running a line's requests: each handler, the replies that wait for the loop, and their JSON.

A handler runs in the server's thread and must not block: to reach the loop it submits a
command to the ``Inbox`` and returns the ``Pending`` instead of waiting on it. Such a reply is
a ``Wait`` that ``settle`` turns into the response once the loop has applied the command, or
into a TIMEOUT error after ``reply_timeout``. A handler that fails answers with an error naming
the method; a bug in one answers INTERNAL_ERROR and is logged with its traceback.
"""

from __future__ import annotations

import logging
import time
from typing import Any, Callable, Mapping, Sequence

from darwind.control import jsonrpc
from darwind.control.connection import Connection, Reply, ServerStats, Wait
from darwind.control.jsonrpc import Id, Method, RpcError
from darwind.mailbox import InboxFull, Pending

log = logging.getLogger("darwind.control")

SLOW_HANDLER = 0.01  # s: a handler that takes longer is blocking every client; say so

# A method the server itself answers, from the connection that asked (telemetry.subscribe).
Builtin = Callable[[Connection, dict[str, Any], float], Any]


class Dispatcher:
    """The daemon's methods with their handlers, and the server's own (`builtin`) among them."""

    def __init__(self, methods: Sequence[Method], builtin: Mapping[str, Builtin],
                 reply_timeout: float, stats: ServerStats) -> None:
        self.methods = {m.name: m for m in methods}
        unbound = [m.name for m in methods if m.handler is None and m.name not in builtin]
        if unbound:
            raise ValueError(f"methods without a handler: {', '.join(unbound)}")
        self._builtin = {name: fn for name, fn in builtin.items() if name in self.methods}
        self.reply_timeout = reply_timeout
        self.stats = stats

    def reply(self, client: Connection, parsed: jsonrpc.Parsed, now: float) -> Reply:
        """Run every entry of a parsed line; the reply holds a response or a Wait for each."""
        slots: list[bytes | Wait | None] = []
        for entry in parsed.entries:
            if isinstance(entry, jsonrpc.Rejected):
                self.stats.errors += 1
                slots.append(None if entry.notification
                             else self.encoded(entry.id, error=entry.error))
            else:
                slots.append(self._call(client, entry, now))
        return Reply(slots, parsed.batch)

    def _call(self, client: Connection, call: jsonrpc.Call, now: float) -> bytes | Wait | None:
        """Run a handler; its reply now, a Wait for the loop, or None for a notification."""
        name = call.method.name
        try:
            builtin = self._builtin.get(name)
            if builtin is not None:
                result = builtin(client, call.params, now)
            else:
                assert call.method.handler is not None
                started = time.monotonic()
                result = call.method.handler(call.params)
                took = time.monotonic() - started
                if took > SLOW_HANDLER:
                    log.warning("the handler of %s took %.0f ms, and every client waited: "
                                "return the Pending instead of waiting on it", name, took * 1e3)
        except RpcError as exc:
            error = exc
        except InboxFull as exc:
            error = RpcError(jsonrpc.BUSY, f"{name}: {exc}")
        except Exception as exc:
            log.exception("handler of %s failed", name)
            error = RpcError(jsonrpc.INTERNAL_ERROR, f"{name}: internal error "
                             f"({type(exc).__name__}: {exc}); the daemon's log has the details")
        else:
            if call.notification:
                return None
            if isinstance(result, Pending):
                return Wait(result, call.id, name, now + self.reply_timeout)
            return self.encoded(call.id, result)
        self.stats.errors += 1
        return None if call.notification else self.encoded(call.id, error=error)

    def encoded(self, id: Id, result: Any = None, error: RpcError | None = None) -> bytes:
        """One response as JSON; a result that JSON cannot hold becomes an INTERNAL_ERROR."""
        message = (jsonrpc.response(id, result) if error is None
                   else jsonrpc.error_response(id, error))
        try:
            return jsonrpc.encode(message)[:-1]
        except (TypeError, ValueError) as exc:
            log.error("a reply is not JSON (%s): %.300r", exc, message)
            self.stats.errors += 1
            return jsonrpc.encode(jsonrpc.error_response(id, RpcError(
                jsonrpc.INTERNAL_ERROR, f"internal error: the reply is not JSON ({exc}); the "
                "daemon's log has it")))[:-1]

    def settle(self, wait: Wait, now: float) -> bytes | None:
        """The response for a command the loop answered or ran out of time on; None: wait on."""
        pending = wait.pending
        if pending.done:
            if pending.error is None:
                try:
                    answer = pending.answer()
                except Exception as exc:  # a reply that cannot be made: a bug, said as one
                    log.exception("%s: the loop's answer has no reply", wait.method)
                    self.stats.errors += 1
                    return self.encoded(wait.id, error=RpcError(
                        jsonrpc.INTERNAL_ERROR, f"internal error: {wait.method}'s answer has "
                        f"no reply ({exc}); the daemon's log has it"))
                return self.encoded(wait.id, answer)
            self.stats.errors += 1
            error = pending.error
            if not isinstance(error, RpcError):
                error = RpcError(jsonrpc.COMMAND_FAILED, f"{wait.method}: {error}")
            return self.encoded(wait.id, error=error)
        if now >= wait.deadline:
            self.stats.errors += 1
            return self.encoded(wait.id, error=RpcError(
                jsonrpc.TIMEOUT, f"{wait.method}: the loop did not apply it within "
                f"{self.reply_timeout:g} s (is the daemon's loop running? see its log)"))
        return None
