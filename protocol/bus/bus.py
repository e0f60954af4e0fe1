"""The typed bus: publish pydantic messages, subscribe with asyncio handlers.

Zenoh calls subscribers on its own threads, where blocking or calling zenoh is forbidden. So the
callback only appends the raw bytes to the subscription's bounded inbox and, if the event loop has
not been woken for this inbox yet, wakes it with one ``call_soon_threadsafe``: a burst of samples
costs one wake-up, not one per sample (:mod:`protocol.bus.delivery`). Decoding and validation happen
on the loop, per subscription and in order, each handler finished (awaited) before the next message;
a slow handler backs up only its own inbox. When an inbox is full the oldest sample is dropped and
counted: a robot wants the newest ``Sense``, not a stale backlog.

A payload that fails to decode or validate is counted (``invalid``), logged at most once per topic
per second, and never reaches the handler; so is a valid message that the bus's
:class:`~protocol.bus.guard.Guard` refuses as a lie (``refused``: a wrong sender, an absurd clock,
a stale term…). A handler that raises ends its subscription's delivery and is
reported to ``on_error`` (the runtime then fails the agent).

Publishing stamps the header (sender, per-sender sequence number, sim and wall time) on a copy
of the message; ``sim_time`` is checked when it is set, so stamping need not validate again.
"""

from __future__ import annotations

import asyncio
import contextlib
import inspect
import logging
import math
import time
from collections.abc import Awaitable, Callable, Sequence
from dataclasses import dataclass
from typing import Any, TypeVar

from pydantic import ValidationError

from protocol.bus import memo
from protocol.bus.delivery import BatchDelivery, Counters, Delivery, ItemHandler
from protocol.bus.guard import Guard
from protocol.bus.transport import Handle, Transport
from protocol.codec import DecodeError, encode
from protocol.messages import Header, Message
from protocol.topics import ALIVE, Topic, alive_key, run_prefix

__all__ = ["Bus", "BusStatistics", "RawBatchHandler", "RawHandler", "Subscription",
           "TopicStatistics"]

log = logging.getLogger(__name__)

M = TypeVar("M", bound=Message)
V = TypeVar("V")
Handler = Callable[[M], Awaitable[None] | None]
#: A raw handler receives the concrete key and the payload bytes.
RawHandler = Callable[[str, bytes], Awaitable[None] | None]
#: Handles one burst of ``(key, payload)`` samples, in arrival order (a plain function).
RawBatchHandler = Callable[[list[tuple[str, bytes]]], None]

#: Samples a subscription's inbox holds before it drops the oldest. When the event loop gives
#: up the GIL (every turn, in ``select``) zenoh's thread can keep it for a whole switch interval
#: (5 ms) and deliver ~2,000 small samples before the loop runs again: the inbox must absorb
#: that burst, or a loop that keeps up on average still drops (see benchmarks/bus.py).
DEFAULT_CAPACITY = 4096
_LOG_EVERY_S = 1.0


@dataclass(frozen=True)
class TopicStatistics:
    """Counts for one key expression, as seen by this process."""

    sent: int = 0
    received: int = 0
    invalid: int = 0
    dropped: int = 0
    refused: int = 0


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
            refused=sum(s.refused for s in t),
        )


class Subscription:
    """A live subscription; :meth:`close` stops delivery."""

    def __init__(self, keyexpr: str, handle: Handle, delivery: Delivery[Any] | BatchDelivery[Any],
                 on_close: Callable[[Subscription], None] | None = None) -> None:
        self.keyexpr = keyexpr
        self._handle = handle
        self._delivery = delivery
        self._on_close = on_close
        self._closed = False

    def drain(self) -> None:
        """Deliver what has arrived now, not at the next poll (for a subscription with
        ``poll``; on any other, whatever a wake-up is still to deliver). On the loop's thread."""
        if not self._closed:
            self._delivery.drain()

    def close(self) -> None:
        """Undeclare from the transport and stop delivering (idempotent)."""
        # zenoh raises on a second undeclare, so idempotence has to live here.
        if self._closed:
            return
        self._closed = True
        try:
            self._handle.undeclare()
        finally:
            self._delivery.stop()
            if self._on_close is not None:
                self._on_close(self)


class Bus:
    """Typed publish/subscribe for one agent (``sender``) in one run.

    Create it inside the agent's event loop. ``sim_time`` is the sender's latest sim time: the
    header of every published message is stamped with it. ``guard`` (if any) judges every valid
    message of a typed subscription before its handler does.
    """

    def __init__(self, transport: Transport, run: str, sender: str,
                 on_error: Callable[[BaseException], None] | None = None,
                 guard: Guard | None = None) -> None:
        self.run = run
        self.sender = sender
        self.prefix = run_prefix(run)
        self._sim_time = 0.0
        self._transport = transport
        self._loop = asyncio.get_running_loop()
        self._seq = 0
        self._counters: dict[str, Counters] = {}
        self._routes: dict[tuple[str, str | None], tuple[str, Counters]] = {}
        self._last_complaint: dict[str, float] = {}
        self._subscriptions: list[Subscription] = []
        self._tasks: set[asyncio.Task[None]] = set()
        self._closed = False
        self._on_error = on_error
        self.guard = guard
        memo.joined()  # a second bus in this process makes remembering decodes pay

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
        self._transport.put(key, encode(stamped), droppable=droppable, express=topic.express)
        counters.sent += 1
        return stamped

    def publish_all(self, topic: Topic[M], msgs: Sequence[tuple[str | None, M]]) -> list[M]:
        """Stamp and encode every ``(id, msg)``, then send them all back to back; returns the
        messages as sent.

        For a burst whose replies come back at once (the world's Senses, one per robot): every
        ``put`` releases the GIL, and a reply to the first arriving on zenoh's thread while the
        next is still being built takes it, at the cost of a thread switch per message. Sent
        together, the burst is out before the first reply is in.
        """
        out: list[tuple[str, bytes, Counters]] = []
        stamped: list[M] = []
        for id, msg in msgs:
            if not isinstance(msg, topic.model):
                raise TypeError(f"{topic.suffix} carries {topic.model.__name__}, "
                                f"not {type(msg).__name__}")
            key, counters = self._routes.get((topic.suffix, id)) or self._route(topic, id)
            sent = self.stamp(msg)
            stamped.append(sent)
            out.append((key, encode(sent), counters))
        put, express = self._transport.put, topic.express
        for key, payload, counters in out:
            put(key, payload, express=express)
            counters.sent += 1
        return stamped

    def _route(self, topic: Topic[M], id: str | None) -> tuple[str, Counters]:
        # Key and counters per (topic, id), computed once: building and checking the key costs
        # as much as a third of encoding a small message.
        key = topic.key(self.run, id)
        route = self._routes[(topic.suffix, id)] = (key, self._counter(key))
        return route

    def subscribed(self, topic: Topic[M], *, id: str | None = None) -> bool:
        """Whether anyone subscribes to what :meth:`publish` would send on ``topic`` now.

        For a publisher whose messages cost more to make than to send (the world's camera
        frames): like a ROS camera driver that renders only while it has subscribers, it may
        skip what nobody would receive. A subscriber that arrives is seen within a round trip.
        """
        key, _ = self._routes.get((topic.suffix, id)) or self._route(topic, id)
        return self._transport.subscribed(key)

    def publish_raw(self, key: str, payload: bytes) -> None:
        """Send bytes as they are (replay and fault-injection tools)."""
        self._transport.put(key, payload)
        self._counter(key).sent += 1

    # --- subscribing -----------------------------------------------------------------------

    def subscribe(self, topic: Topic[M], handler: Handler[M], *, id: str | None = None,
                  capacity: int = DEFAULT_CAPACITY, poll: float = 0.0) -> Subscription:
        """Deliver every valid ``topic`` message (of agent ``id``, or of all) to ``handler``.

        ``poll`` > 0 is for traffic that may wait that long (wall seconds), such as heartbeats:
        zenoh's thread only queues each message, and the loop takes the queue every ``poll``
        seconds instead of being woken for it. Every message is still decoded, judged and
        delivered in order, at most ``poll`` later. Heartbeats from many agents, each a
        wake-up of its own, cost far more than decoding them: with 24 robots, the heartbeats
        of 28 agents were 40% of each robot's CPU. The poll's timer sits on the grid of
        :mod:`protocol.wakeups`, sharing its wake-up with the agent's other timers of its period;
        :meth:`Subscription.drain` delivers what waits at once, when something else woke the
        loop anyway.
        """
        keyexpr = topic.key(self.run, id) if id is not None else topic.pattern(self.run)
        model = topic.model
        validate = model.__pydantic_validator__.validate_json
        decode = memo.decode
        counters = self._counter(keyexpr)
        suffix, guard = topic.suffix, self.guard
        # Where the key's {id} chunk sits, found once: a regex per message would cost more.
        id_at = (len(self.prefix.split("/")) + suffix.split("/").index("{id}")
                 if topic.per_agent else None)

        def one(key: str, payload: bytes) -> Awaitable[None] | None:
            try:
                msg = decode(model, validate, payload)
            except ValidationError as exc:
                counters.invalid += 1
                self._complain(keyexpr, model, exc)
                return None
            if guard is not None:
                key_id = key.split("/")[id_at] if id_at is not None else None
                why = guard.refuse(suffix, key, key_id, msg)
                if why is not None:
                    counters.refused += 1
                    self._complain(keyexpr, model, why)
                    return None
            return handler(msg)

        return self._start(keyexpr, one, capacity, self._transport.subscribe, handler, poll)

    def subscribe_raw(self, keyexpr: str, handler: RawHandler, *,
                      capacity: int = DEFAULT_CAPACITY) -> Subscription:
        """Deliver ``(key, payload)`` of everything on ``keyexpr`` (relative to the run prefix
        unless it starts with the prefix) without decoding: the recorder's path."""
        if not keyexpr.startswith(self.prefix):
            keyexpr = f"{self.prefix}/{keyexpr}"
        return self._start(keyexpr, handler, capacity, self._transport.subscribe, handler)

    def subscribe_raw_batches(self, keyexpr: str, handler: RawBatchHandler, *,
                              capacity: int = DEFAULT_CAPACITY) -> Subscription:
        """As :meth:`subscribe_raw`, but ``handler`` gets every burst that reached the loop as
        one list of ``(key, payload)``, in arrival order: one call per burst, not per sample."""
        if not keyexpr.startswith(self.prefix):
            keyexpr = f"{self.prefix}/{keyexpr}"
        name = f"bus:{keyexpr}"
        delivery: BatchDelivery[bytes] = BatchDelivery(
            self._loop, capacity, self._counter(keyexpr), handler,
            on_failure=lambda exc: self._failed(name, exc))
        sub = Subscription(keyexpr, self._transport.subscribe(keyexpr, delivery.inbox.put),
                           delivery, self._forget)
        self._subscriptions.append(sub)
        return sub

    # --- liveliness ------------------------------------------------------------------------

    def declare_alive(self) -> Handle:
        """Declare this sender's liveliness token ``boxpush/<run>/alive/<sender>``."""
        return self._transport.declare_token(alive_key(self.run, self.sender))

    def watch_alive(self, callback: Callable[[str, bool], Awaitable[None] | None]) -> Subscription:
        """Call ``callback(agent_id, alive)`` on the loop as agents' tokens come and go."""

        def one(key: str, alive: bool) -> Awaitable[None] | None:
            return callback(key.rsplit("/", 1)[-1], alive)

        return self._start(f"{self.prefix}/{ALIVE}/*", one, DEFAULT_CAPACITY,
                           self._transport.watch_liveliness, callback)

    def _start(self, keyexpr: str, one: ItemHandler[V], capacity: int,
               declare: Callable[[str, Callable[[str, V], None]], Handle],
               handler: Callable[..., object], poll: float = 0.0) -> Subscription:
        name = f"bus:{keyexpr}"
        delivery: Delivery[V] = Delivery(
            self._loop, capacity, self._counter(keyexpr), one,
            in_task=inspect.iscoroutinefunction(handler),
            spawn=lambda coro: self._spawn(coro, name),
            on_failure=lambda exc: self._failed(name, exc), poll=poll)
        sub = Subscription(keyexpr, declare(keyexpr, delivery.inbox.put), delivery, self._forget)
        self._subscriptions.append(sub)
        return sub

    # --- bookkeeping -----------------------------------------------------------------------

    def statistics(self) -> BusStatistics:
        """Sent, received, invalid, dropped and refused counts per key expression."""
        return BusStatistics({k: TopicStatistics(c.sent, c.received, c.invalid, c.dropped,
                                                 c.refused)
                              for k, c in self._counters.items()})

    def close(self) -> None:
        """Stop every subscription and close the transport (idempotent)."""
        if self._closed:
            return
        self._closed = True
        memo.left()
        try:
            for sub in list(self._subscriptions):
                sub.close()
        finally:
            self._transport.close()

    def _forget(self, sub: Subscription) -> None:
        # A closed subscription leaves the list, or an agent that resubscribes often would leak.
        with contextlib.suppress(ValueError):
            self._subscriptions.remove(sub)

    def _counter(self, key: str) -> Counters:
        counters = self._counters.get(key)
        if counters is None:
            counters = self._counters[key] = Counters()
        return counters

    def _complain(self, keyexpr: str, model: type[Message],
                  problem: ValidationError | str) -> None:
        # Once per topic per second: a flood of garbage must not become a flood of log lines
        # (nor of error formatting, which costs more than the validation that failed).
        now = time.monotonic()
        if now - self._last_complaint.get(keyexpr, -_LOG_EVERY_S) >= _LOG_EVERY_S:
            self._last_complaint[keyexpr] = now
            c = self._counters[keyexpr]
            if isinstance(problem, str):
                log.warning("%s: refused a %s on %s (%d so far): %s",
                            self.sender, model.__name__, keyexpr, c.refused, problem)
            else:
                log.warning("%s: dropped invalid payload on %s (%d so far): %s",
                            self.sender, keyexpr, c.invalid, DecodeError.of(model, problem))

    def _spawn(self, coro: Awaitable[None], name: str) -> asyncio.Task[None]:
        task: asyncio.Task[None] = asyncio.ensure_future(coro)
        task.set_name(name)
        self._tasks.add(task)
        task.add_done_callback(self._task_done)
        return task

    def _task_done(self, task: asyncio.Task[None]) -> None:
        self._tasks.discard(task)
        if not task.cancelled() and (exc := task.exception()) is not None:
            self._failed(task.get_name(), exc)

    def _failed(self, name: str, exc: BaseException) -> None:
        # A handler raised: exceptions always propagate, so fail the agent loudly.
        log.error("%s: subscription %s failed: %r", self.sender, name, exc)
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
    extra, private = msg.__pydantic_extra__, msg.__pydantic_private__  # None for our models
    _setattr(copy, "__pydantic_extra__", None if extra is None else dict(extra))
    _setattr(copy, "__pydantic_private__", None if private is None else dict(private))
    return copy
