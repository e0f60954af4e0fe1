"""The typed bus: publish pydantic messages, subscribe with asyncio handlers.

Zenoh calls subscribers on its own threads, where blocking or calling zenoh is forbidden. So the
callback only appends the raw bytes to the subscription's bounded inbox and, if the event loop
has not been woken for this inbox yet, wakes it with one ``call_soon_threadsafe``: a burst of
samples costs one wake-up, not one per sample. Decoding and validation happen on the loop, in the
subscription's own task, which keeps per-subscription order and lets a slow handler back up only
its own inbox. When an inbox is full the oldest sample is dropped and counted: a robot wants the
newest ``Sense``, not a stale backlog.

A payload that fails to decode or validate is counted, logged at most once per topic per second,
and never reaches the handler.
"""

from __future__ import annotations

import asyncio
import contextlib
import inspect
import logging
import math
import threading
import time
from collections import deque
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from typing import Generic, TypeVar

from pydantic import ValidationError

from protocol.codec import DecodeError, encode
from protocol.messages import Header, Message
from protocol.topics import ALIVE, Topic, alive_key, run_prefix
from protocol.transport import Handle, Transport

__all__ = ["Bus", "BusStatistics", "RawHandler", "Subscription", "TopicStatistics"]

log = logging.getLogger(__name__)

M = TypeVar("M", bound=Message)
V = TypeVar("V")
Handler = Callable[[M], Awaitable[None] | None]
#: A raw handler receives the concrete key and the payload bytes.
RawHandler = Callable[[str, bytes], Awaitable[None] | None]

DEFAULT_CAPACITY = 1024
_LOG_EVERY_S = 1.0


@dataclass(frozen=True)
class TopicStatistics:
    """Counts for one key expression, as seen by this process."""

    sent: int = 0
    received: int = 0
    invalid: int = 0
    dropped: int = 0


@dataclass(frozen=True)
class BusStatistics:
    """An immutable snapshot of the bus's counters, per key expression."""

    topics: dict[str, TopicStatistics]

    def total(self) -> TopicStatistics:
        """All topics added up."""
        t = self.topics.values()
        return TopicStatistics(
            sent=sum(s.sent for s in t),
            received=sum(s.received for s in t),
            invalid=sum(s.invalid for s in t),
            dropped=sum(s.dropped for s in t),
        )


class _Counters:
    """Mutable counters behind :class:`TopicStatistics` (touched from zenoh and loop threads)."""

    __slots__ = ("dropped", "invalid", "received", "sent")

    def __init__(self) -> None:
        self.sent = self.received = self.invalid = self.dropped = 0

    def freeze(self) -> TopicStatistics:
        return TopicStatistics(self.sent, self.received, self.invalid, self.dropped)


class _Inbox(Generic[V]):
    """A bounded hand-off of ``(key, value)`` pairs from a foreign thread to one asyncio task,
    woken once per burst."""

    def __init__(self, loop: asyncio.AbstractEventLoop, capacity: int, counters: _Counters):
        self._loop = loop
        self._items: deque[tuple[str, V]] = deque()
        self._capacity = capacity
        self._counters = counters
        self._lock = threading.Lock()
        self._wake_pending = False
        self._event = asyncio.Event()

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
            if self._wake_pending:
                return
            self._wake_pending = True
        # The loop may close while zenoh is still delivering: that is shutdown, not an error.
        with contextlib.suppress(RuntimeError):
            self._loop.call_soon_threadsafe(self._wake)

    def _wake(self) -> None:
        with self._lock:
            self._wake_pending = False
        self._event.set()

    async def batches(self) -> list[tuple[str, V]]:
        """Wait until something arrived, then take everything that did."""
        while True:
            await self._event.wait()
            self._event.clear()
            with self._lock:
                batch = list(self._items)
                self._items.clear()
            if batch:
                return batch


class Subscription:
    """A live subscription; :meth:`close` stops delivery and its task."""

    def __init__(self, keyexpr: str, handle: Handle, task: asyncio.Task[None],
                 on_close: Callable[[Subscription], None] | None = None) -> None:
        self.keyexpr = keyexpr
        self._handle = handle
        self._task = task
        self._on_close = on_close
        self._closed = False

    def close(self) -> None:
        """Undeclare from the transport and cancel the delivery task (idempotent)."""
        # zenoh raises on a second undeclare, so idempotence has to live here.
        if self._closed:
            return
        self._closed = True
        try:
            self._handle.undeclare()
        finally:
            self._task.cancel()
            if self._on_close is not None:
                self._on_close(self)


class Bus:
    """Typed publish/subscribe for one agent (``sender``) in one run.

    Create it inside the agent's event loop. ``sim_time`` is the sender's latest sim time: the
    header of every published message is stamped with it.
    """

    def __init__(self, transport: Transport, run: str, sender: str,
                 on_error: Callable[[BaseException], None] | None = None) -> None:
        self.run = run
        self.sender = sender
        self.prefix = run_prefix(run)
        self._sim_time = 0.0
        self._transport = transport
        self._loop = asyncio.get_running_loop()
        self._seq = 0
        self._counters: dict[str, _Counters] = {}
        self._routes: dict[tuple[str, str | None], tuple[str, _Counters]] = {}
        self._last_complaint: dict[str, float] = {}
        self._subscriptions: list[Subscription] = []
        self._tasks: set[asyncio.Task[None]] = set()
        self._closed = False
        self._on_error = on_error

    # --- publishing ------------------------------------------------------------------------

    @property
    def sim_time(self) -> float:
        """The sim time stamped on what this bus publishes (seconds, finite, ≥ 0)."""
        return self._sim_time

    @sim_time.setter
    def sim_time(self, value: float) -> None:
        # Checked once per tick here so that stamping, once per message, need not validate.
        if not (math.isfinite(value) and value >= 0.0):
            raise ValueError(f"sim_time must be finite and >= 0, not {value!r}")
        self._sim_time = float(value)

    def stamp(self, msg: M) -> M:
        """A copy of ``msg`` with this sender's header (next sequence number, sim/wall time)."""
        self._seq += 1
        return _with_header(msg, _header(self.sender, self._seq, self._sim_time, time.time()))

    def publish(self, topic: Topic[M], msg: M, *, id: str | None = None,
                droppable: bool = False) -> M:
        """Stamp and send ``msg`` on ``topic``; returns the message as sent."""
        if not isinstance(msg, topic.model):
            raise TypeError(f"{topic.suffix} carries {topic.model.__name__}, "
                            f"not {type(msg).__name__}")
        key, counters = self._routes.get((topic.suffix, id)) or self._route(topic, id)
        stamped = self.stamp(msg)
        self._transport.put(key, encode(stamped), droppable=droppable)
        counters.sent += 1
        return stamped

    def _route(self, topic: Topic[M], id: str | None) -> tuple[str, _Counters]:
        # Key and counters per (topic, id), computed once: building and checking the key costs
        # as much as a third of encoding a small message.
        key = topic.key(self.run, id)
        route = self._routes[(topic.suffix, id)] = (key, self._counter(key))
        return route

    def publish_raw(self, key: str, payload: bytes) -> None:
        """Send bytes as they are (replay and fault-injection tools)."""
        self._transport.put(key, payload)
        self._counter(key).sent += 1

    # --- subscribing -----------------------------------------------------------------------

    def subscribe(self, topic: Topic[M], handler: Handler[M], *, id: str | None = None,
                  capacity: int = DEFAULT_CAPACITY) -> Subscription:
        """Deliver every valid ``topic`` message (of agent ``id``, or of all) to ``handler``."""
        keyexpr = topic.key(self.run, id) if id is not None else topic.pattern(self.run)
        model = topic.model
        validate = model.__pydantic_validator__.validate_json

        async def deliver(batch: list[tuple[str, bytes]], counters: _Counters) -> None:
            for _key, payload in batch:
                try:
                    msg = validate(payload)
                except ValidationError as exc:
                    counters.invalid += 1
                    self._complain(keyexpr, model, exc)
                    continue
                result = handler(msg)
                if result is not None and inspect.isawaitable(result):
                    await result

        return self._start(keyexpr, deliver, capacity)

    def subscribe_raw(self, keyexpr: str, handler: RawHandler, *,
                      capacity: int = DEFAULT_CAPACITY) -> Subscription:
        """Deliver ``(key, payload)`` of everything on ``keyexpr`` (relative to the run prefix
        unless it starts with the prefix) without decoding: the recorder's path."""
        if not keyexpr.startswith(self.prefix):
            keyexpr = f"{self.prefix}/{keyexpr}"

        async def deliver(batch: list[tuple[str, bytes]], counters: _Counters) -> None:
            for key, payload in batch:
                result = handler(key, payload)
                if result is not None and inspect.isawaitable(result):
                    await result

        return self._start(keyexpr, deliver, capacity)

    def _start(self, keyexpr: str,
               deliver: Callable[[list[tuple[str, bytes]], _Counters], Awaitable[None]],
               capacity: int) -> Subscription:
        counters = self._counter(keyexpr)
        inbox: _Inbox[bytes] = _Inbox(self._loop, capacity, counters)

        async def pump() -> None:
            while True:
                await deliver(await inbox.batches(), counters)

        task = self._spawn(pump(), f"bus:{keyexpr}")
        return self._keep(Subscription(keyexpr, self._transport.subscribe(keyexpr, inbox.put),
                                       task, self._forget))

    # --- liveliness ------------------------------------------------------------------------

    def declare_alive(self) -> Handle:
        """Declare this sender's liveliness token ``boxpush/<run>/alive/<sender>``."""
        return self._transport.declare_token(alive_key(self.run, self.sender))

    def watch_alive(self, callback: Callable[[str, bool], Awaitable[None] | None]) -> Subscription:
        """Call ``callback(agent_id, alive)`` on the loop as agents' tokens come and go."""
        keyexpr = f"{self.prefix}/{ALIVE}/*"
        inbox: _Inbox[bool] = _Inbox(self._loop, DEFAULT_CAPACITY, self._counter(keyexpr))

        async def pump() -> None:
            while True:
                for key, alive in await inbox.batches():
                    result = callback(key.rsplit("/", 1)[-1], alive)
                    if result is not None and inspect.isawaitable(result):
                        await result

        task = self._spawn(pump(), f"bus:{keyexpr}")
        handle = self._transport.watch_liveliness(keyexpr, inbox.put)
        return self._keep(Subscription(keyexpr, handle, task, self._forget))

    # --- bookkeeping -----------------------------------------------------------------------

    def statistics(self) -> BusStatistics:
        """Sent, received, invalid and dropped counts per key expression."""
        return BusStatistics({k: c.freeze() for k, c in self._counters.items()})

    def close(self) -> None:
        """Stop every subscription and close the transport (idempotent)."""
        if self._closed:
            return
        self._closed = True
        try:
            for sub in list(self._subscriptions):
                sub.close()
        finally:
            self._transport.close()

    def _keep(self, sub: Subscription) -> Subscription:
        self._subscriptions.append(sub)
        return sub

    def _forget(self, sub: Subscription) -> None:
        # A closed subscription leaves the list, or an agent that resubscribes often would leak.
        with contextlib.suppress(ValueError):
            self._subscriptions.remove(sub)

    def _counter(self, key: str) -> _Counters:
        counters = self._counters.get(key)
        if counters is None:
            counters = self._counters[key] = _Counters()
        return counters

    def _complain(self, keyexpr: str, model: type[Message], exc: ValidationError) -> None:
        # Once per topic per second: a flood of garbage must not become a flood of log lines
        # (nor of error formatting, which costs more than the validation that failed).
        now = time.monotonic()
        if now - self._last_complaint.get(keyexpr, -_LOG_EVERY_S) >= _LOG_EVERY_S:
            self._last_complaint[keyexpr] = now
            total = self._counters[keyexpr].invalid
            log.warning("%s: dropped invalid payload on %s (%d so far): %s",
                        self.sender, keyexpr, total, DecodeError.of(model, exc))

    def _spawn(self, coro: Awaitable[None], name: str) -> asyncio.Task[None]:
        task: asyncio.Task[None] = asyncio.ensure_future(coro)
        task.set_name(name)
        self._tasks.add(task)
        task.add_done_callback(self._task_done)
        return task

    def _task_done(self, task: asyncio.Task[None]) -> None:
        self._tasks.discard(task)
        if not task.cancelled() and task.exception() is not None:
            # A handler raised: exceptions always propagate, so fail the agent loudly.
            exc = task.exception()
            assert exc is not None
            log.error("%s: subscription %s failed: %r", self.sender, task.get_name(), exc)
            if self._on_error is not None:
                self._on_error(exc)


# --- stamping without re-validation -------------------------------------------------------
# Stamping runs once per published message. Validating a Header and ``model_copy`` cost about
# as much as encoding the message; every value here is already valid (the message was
# validated when it was built, sender and sim_time when they were set), so build the objects
# the way pydantic's own ``model_construct``/``__copy__`` do: fill its four instance slots.

_setattr = object.__setattr__
_HEADER_FIELDS = frozenset(("sender", "seq", "sim_time", "wall_time"))
_WITH_HEADER = frozenset(("header",))


def _header(sender: str, seq: int, sim_time: float, wall_time: float) -> Header:
    header = Header.__new__(Header)
    _setattr(header, "__dict__",
             {"sender": sender, "seq": seq, "sim_time": sim_time, "wall_time": wall_time})
    _setattr(header, "__pydantic_fields_set__", set(_HEADER_FIELDS))
    _setattr(header, "__pydantic_extra__", None)
    _setattr(header, "__pydantic_private__", None)
    return header


def _with_header(msg: M, header: Header) -> M:
    cls = type(msg)
    copy = cls.__new__(cls)
    fields = msg.__dict__.copy()
    fields["header"] = header
    _setattr(copy, "__dict__", fields)
    _setattr(copy, "__pydantic_fields_set__", msg.__pydantic_fields_set__ | _WITH_HEADER)
    _setattr(copy, "__pydantic_extra__", msg.__pydantic_extra__)
    _setattr(copy, "__pydantic_private__", msg.__pydantic_private__)
    return copy
