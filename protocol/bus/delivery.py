"""The bus's hand-off from zenoh's threads to the event loop, one per subscription.

:class:`Inbox` is the thread side: the transport calls :meth:`Inbox.put` on its own thread; it
appends to a bounded deque (dropping, and counting, the oldest when full) and wakes the loop with
one ``call_soon_threadsafe`` per burst, not per sample; or, for traffic that can wait, never
(the loop empties it on a timer: see ``poll``).

:class:`Delivery` is the loop side: it hands the items to the handler in order, one at a time,
each handler finished (awaited) before the next starts. A plain function is called right in the
wake-up callback: going through a task would add a turn of the loop per batch, and every turn
releases the GIL in ``select`` to whichever zenoh thread wants it, which was the largest part of
the bus's latency. A coroutine function's messages go through one task per subscription, which
waits for the next wake-up between batches (so that other tasks run even if no handler ever
suspends); a plain function that returns an awaitable moves its subscription to such a task.
"""

from __future__ import annotations

import asyncio
import contextlib
import inspect
import threading
from collections import deque
from collections.abc import Awaitable, Callable
from types import CoroutineType
from typing import Generic, TypeVar

from protocol.wakeups import call_on_grid

__all__ = ["BatchDelivery", "BatchHandler", "Counters", "Delivery", "Inbox", "ItemHandler"]

V = TypeVar("V")
#: Handles one ``(key, value)``; may return an awaitable that must finish before the next.
ItemHandler = Callable[[str, V], Awaitable[None] | None]
#: Handles one burst of ``(key, value)`` pairs, in arrival order; a plain function.
BatchHandler = Callable[[list[tuple[str, V]]], None]


class Counters:
    """Mutable counters of one key expression (touched from zenoh's and the loop's threads)."""

    __slots__ = ("dropped", "invalid", "received", "refused", "sent")

    def __init__(self) -> None:
        self.sent = self.received = self.invalid = self.dropped = self.refused = 0


class Inbox(Generic[V]):
    """A bounded hand-off of ``(key, value)`` pairs from any thread to the event loop."""

    def __init__(self, loop: asyncio.AbstractEventLoop, capacity: int, counters: Counters,
                 on_wake: Callable[[], None] | None) -> None:
        """``on_wake`` is called on the loop once per burst; ``None``: never woken (the loop
        polls with :meth:`take`)."""
        self._loop = loop
        self._items: deque[tuple[str, V]] = deque()
        self._capacity = capacity
        self._counters = counters
        self._on_wake = on_wake
        self._lock = threading.Lock()
        self._wake_pending = False

    def put(self, key: str, value: V) -> None:
        """Called on any thread: enqueue, dropping the oldest when full.

        It has the transport callback's signature so that the transport calls it directly: on
        zenoh's thread every extra Python frame is time the event loop spends waiting for the GIL.
        """
        with self._lock:
            self._counters.received += 1
            if len(self._items) >= self._capacity:
                self._items.popleft()
                self._counters.dropped += 1
            self._items.append((key, value))
            if self._wake_pending or self._on_wake is None:
                return
            self._wake_pending = True
        # The loop may close while zenoh is still delivering: that is shutdown, not an error.
        with contextlib.suppress(RuntimeError):
            # A put on the loop's own thread (a container's LocalHub) needs no thread-safe
            # wake-up, which writes to the loop's self-pipe and wakes it from select.
            if asyncio._get_running_loop() is self._loop:
                self._loop.call_soon(self._wake)
            else:
                self._loop.call_soon_threadsafe(self._wake)

    def _wake(self) -> None:
        with self._lock:
            self._wake_pending = False
        assert self._on_wake is not None  # only scheduled when there is one
        self._on_wake()

    def take(self) -> list[tuple[str, V]]:
        """Everything queued now (maybe nothing); called on the loop."""
        with self._lock:
            batch = list(self._items)
            self._items.clear()
        return batch


class Delivery(Generic[V]):
    """Feeds one inbox's items, in order, to ``handle`` on the event loop.

    A plain handler is called right in the wake-up callback. A coroutine function's (and a plain
    handler's once it returns an awaitable) are delivered by a task that lives as long as the
    subscription. ``spawn`` starts that task (the bus's, so that its failure is reported);
    ``on_failure`` gets what a handler raised in the callback. After a failure nothing more is
    delivered, as when the task dies.
    """

    def __init__(self, loop: asyncio.AbstractEventLoop, capacity: int, counters: Counters,
                 handle: ItemHandler[V], *, in_task: bool,
                 spawn: Callable[[Awaitable[None]], asyncio.Task[None]],
                 on_failure: Callable[[BaseException], None], poll: float = 0.0) -> None:
        """``poll`` > 0: the inbox never wakes the loop; it is emptied every ``poll`` seconds."""
        self.inbox: Inbox[V] = Inbox(loop, capacity, counters,
                                     None if poll > 0.0 else self._wake)
        self._handle = handle
        self._spawn = spawn
        self._on_failure = on_failure
        self._more = asyncio.Event()
        self._task: asyncio.Task[None] | None = None
        self._stopped = False
        self._loop, self._poll_every = loop, poll
        self._timer: asyncio.TimerHandle | None = None
        if in_task:
            self._task = spawn(self._pump(None, []))
        if poll > 0.0:
            self._timer = call_on_grid(loop, poll, self._poll)

    def stop(self) -> None:
        """Deliver nothing more (idempotent); cancels the task and the poll."""
        self._stopped = True
        if self._task is not None:
            self._task.cancel()
        if self._timer is not None:
            self._timer.cancel()

    def drain(self) -> None:
        """Deliver what the inbox holds now, as a wake-up would (a polled subscription's owner
        reads it when something else woke the loop anyway)."""
        self._wake()

    def _poll(self) -> None:
        if self._stopped:
            return
        # On the grid: it shares its wake-up with the process's other timers of its period.
        self._timer = call_on_grid(self._loop, self._poll_every, self._poll)
        self._wake()

    def _wake(self) -> None:
        if self._stopped:
            return
        if self._task is not None:
            self._more.set()
        else:
            self._deliver(self.inbox.take())

    def _deliver(self, batch: list[tuple[str, V]]) -> None:
        for i, (key, value) in enumerate(batch):
            if self._stopped:  # a handler closed its own subscription
                return
            try:
                result = self._handle(key, value)
            except Exception as exc:
                self._stopped = True
                self._on_failure(exc)
                return
            if result is not None and inspect.isawaitable(result):
                # From now on a task delivers: it must await this before the next item.
                self._task = self._spawn(self._pump(result, batch[i + 1:]))
                return

    async def _pump(self, pending: Awaitable[None] | None, batch: list[tuple[str, V]]) -> None:
        if pending is not None:
            await pending
        handle = self._handle  # read once per batch, not per message: this loop is the bus's
        while True:            # per-message cost on the receiving side
            for key, value in batch:
                if self._stopped:
                    return
                result = handle(key, value)
                # A coroutine (an async handler's result) is checked first: inspect.isawaitable
                # costs more than the rest of this loop.
                if result is not None and (type(result) is CoroutineType
                                           or inspect.isawaitable(result)):
                    await result
            # Set only by a wake-up that ran meanwhile, so the loop has turned since the last
            # batch: other tasks are not starved even when no handler ever suspends.
            await self._more.wait()
            self._more.clear()
            batch = self.inbox.take()


class BatchDelivery(Generic[V]):
    """Feeds one inbox's items to a plain function ``handle``, each burst as one list.

    For a subscriber that does the same small thing to every sample (the recorder): one call
    per wake-up instead of one per sample, and the time of the wake-up is the time every
    sample of the burst reached the loop. ``on_failure`` gets what ``handle`` raised; nothing is
    delivered after that.
    """

    def __init__(self, loop: asyncio.AbstractEventLoop, capacity: int, counters: Counters,
                 handle: BatchHandler[V], *,
                 on_failure: Callable[[BaseException], None]) -> None:
        self.inbox: Inbox[V] = Inbox(loop, capacity, counters, self._wake)
        self._handle = handle
        self._on_failure = on_failure
        self._stopped = False

    def stop(self) -> None:
        """Deliver nothing more (idempotent)."""
        self._stopped = True

    def drain(self) -> None:
        """Deliver what the inbox holds now, as a wake-up would."""
        self._wake()

    def _wake(self) -> None:
        if self._stopped:
            return
        batch = self.inbox.take()
        if not batch:
            return
        try:
            self._handle(batch)
        except Exception as exc:
            self._stopped = True
            self._on_failure(exc)
