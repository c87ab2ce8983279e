"""The loop's mailboxes: Latest hands over the newest value once and never queues; Inbox queues
commands in order up to its capacity, and each command's reply reaches the thread waiting for it."""

from __future__ import annotations

import threading

import pytest

from darwind.mailbox import Inbox, InboxFull, Latest


def test_latest_hands_over_the_newest_value_once() -> None:
    latest: Latest[int] = Latest()
    assert latest.take() is None and latest.peek() is None
    latest.put(1)
    latest.put(2)                           # never queued behind: 1 is gone
    assert latest.take() == 2
    assert latest.take() is None            # once
    assert latest.peek() == 2               # still there to look at
    latest.put(2)                           # the same value again is a new one
    assert latest.take() == 2


def test_latest_never_goes_back_to_an_older_value_while_writers_race() -> None:
    latest: Latest[tuple[int, int]] = Latest()
    per_writer = 20000
    start = threading.Barrier(3)

    def write(writer: int) -> None:
        start.wait()
        for k in range(per_writer):
            latest.put((writer, k))

    writers = [threading.Thread(target=write, args=(w,)) for w in (0, 1)]
    for thread in writers:
        thread.start()
    start.wait()
    newest = [-1, -1]
    while any(thread.is_alive() for thread in writers):
        value = latest.take()
        if value is not None:
            writer, k = value
            assert k > newest[writer], f"writer {writer}: {k} after {newest[writer]}"
            newest[writer] = k
    for thread in writers:
        thread.join()
    assert latest.peek() in ((0, per_writer - 1), (1, per_writer - 1))


def test_the_inbox_delivers_commands_in_order_and_their_replies_to_the_waiters() -> None:
    inbox = Inbox()
    first, second, third = inbox.submit("walk.start"), inbox.submit("status"), inbox.submit("x")
    assert len(inbox) == 3 and not first.done
    drained = list(inbox.drain())
    assert [p.command for p in drained] == ["walk.start", "status", "x"] and len(inbox) == 0
    first.resolve({"walking": True})
    second.resolve()
    third.fail(ValueError("no such thing"))
    assert first.wait(0) == {"walking": True} and second.wait(0) is None
    with pytest.raises(ValueError, match="no such thing"):
        third.wait(0)


def test_a_waiter_in_its_own_thread_wakes_when_the_loop_replies() -> None:
    inbox = Inbox()
    pending = inbox.submit("status")
    got: list[object] = []
    waiter = threading.Thread(target=lambda: got.append(pending.wait(30.0)))
    waiter.start()
    for command in inbox.drain():           # the loop's side, in this thread
        command.resolve({"mode": "idle"})
    waiter.join(30.0)
    assert got == [{"mode": "idle"}]


def test_a_command_the_loop_never_applies_times_out_naming_it() -> None:
    class WalkStart:
        pass

    pending = Inbox().submit(WalkStart())
    with pytest.raises(TimeoutError, match=r"did not apply WalkStart within 0\.01 s .*loop"):
        pending.wait(0.01)


def test_a_full_inbox_refuses_at_once_and_takes_commands_again_once_drained() -> None:
    inbox = Inbox(capacity=2)
    inbox.submit(1)
    inbox.submit(2)
    with pytest.raises(InboxFull, match="holds 2 commands already"):
        inbox.submit(3)
    assert len(inbox) == 2                  # refused, not queued
    assert [p.command for p in inbox.drain()] == [1, 2]
    assert inbox.submit(3).command == 3
