"""The seam between the real-time loop and everything that feeds or watches it.

The loop never blocks on another thread or process. Producers (the socket server, the vision
reader) hand it values through these objects; it picks them up at the top of the next cycle.

- ``Latest``: a latest-value slot (vision observations, head targets). ``put`` overwrites;
  ``take`` returns the newest value once, or None. A stale value is never queued behind a fresh one.
- ``Inbox``: an ordered queue of commands with replies. The producer ``submit``s a command and
  gets a ``Pending`` it may wait on (in its own thread); the loop ``drain``s the inbox each cycle,
  applies every command and ``resolve``s or ``fail``s it. Bounded: a full inbox refuses at once
  instead of growing.

Both rely only on operations that are atomic in CPython (attribute swap, deque append/popleft),
so the loop takes no lock that a producer could hold.
"""

from __future__ import annotations

import collections
import threading
from dataclasses import dataclass, field
from typing import Any, Callable, Generic, Iterator, TypeVar

T = TypeVar("T")


class Latest(Generic[T]):
    """Latest-value mailbox: one writer or many, one reader; never blocks, never queues."""

    __slots__ = ("_value", "_seq", "_taken")

    def __init__(self) -> None:
        self._value: tuple[int, T] | None = None
        self._seq = 0
        self._taken = 0

    def put(self, value: T) -> None:
        self._seq += 1
        self._value = (self._seq, value)  # one reference swap: atomic for the reader

    def take(self) -> T | None:
        """The newest value if it was not taken yet, else None."""
        item = self._value
        if item is None or item[0] == self._taken:
            return None
        self._taken = item[0]
        return item[1]

    def peek(self) -> T | None:
        """The newest value, taken or not (None before the first put)."""
        item = self._value
        return None if item is None else item[1]


class InboxFull(RuntimeError):
    """The loop has not drained its inbox; the command was refused, not queued."""


@dataclass
class Pending:
    """A command on its way to the loop, and its reply once the loop has applied it: the
    loop's `result`, made into the reply by `reply` (if given) on the waiting side."""

    command: Any
    reply: Callable[[Any], Any] | None = None
    _done: threading.Event = field(default_factory=threading.Event, repr=False)
    result: Any = None
    error: BaseException | None = None

    def resolve(self, result: Any = None) -> None:
        self.result = result
        self._done.set()

    def fail(self, error: BaseException) -> None:
        self.error = error
        self._done.set()

    @property
    def done(self) -> bool:
        return self._done.is_set()

    def wait(self, timeout: float | None = None) -> Any:
        """Block the *caller* (never the loop) until the loop replied; raise its error."""
        if not self._done.wait(timeout):
            raise TimeoutError(f"the loop did not apply {type(self.command).__name__} "
                               f"within {timeout} s (is the daemon's loop running?)")
        if self.error is not None:
            raise self.error
        return self.answer()

    def answer(self) -> Any:
        """The reply to the result the loop gave (call once done, without error)."""
        return self.result if self.reply is None else self.reply(self.result)


class Inbox:
    """Bounded command queue into the loop."""

    def __init__(self, capacity: int = 256) -> None:
        self._queue: collections.deque[Pending] = collections.deque()
        self.capacity = capacity

    def submit(self, command: Any, reply: Callable[[Any], Any] | None = None) -> Pending:
        """Queue `command` for the loop; `reply` makes the loop's result into the answer."""
        if len(self._queue) >= self.capacity:
            raise InboxFull(f"the loop's inbox holds {self.capacity} commands already; "
                            "slow down or check that the loop is running")
        pending = Pending(command, reply)
        self._queue.append(pending)
        return pending

    def drain(self) -> Iterator[Pending]:
        """Yield every queued command, oldest first (called by the loop only)."""
        queue = self._queue
        while queue:
            yield queue.popleft()

    def __len__(self) -> int:
        return len(self._queue)
