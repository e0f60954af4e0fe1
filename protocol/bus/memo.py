"""One decode per payload per process, however many of its agents subscribe to it.

In a container of 24 robots every heartbeat, every ``WorldState`` and every team message reaches
24 subscriptions, and each decoded and judged it again: in a 24-robot episode that was a third of
the container's time (190,000 decodes of the same few thousand payloads). The messages are frozen
pydantic models, so one decoded instance can be handed to every subscriber. What the
:class:`~protocol.bus.guard.Guard` judges per receiver (owners, clocks, terms) is still judged
per receiver; only what depends on the message alone (decoding, the size of its numbers) is done
once, each remembered in a :class:`Recent`.

Only while the process has more than one bus, though (:func:`joined`, :func:`left`): an agent
alone in its process (the default placement) hears each payload once, and remembering the last
512 messages only kept them alive. That cost more than it could save: the bus's delivery of a
``Sense`` took 10-11 µs with the memory against 5 µs without (decoding alone is 4 µs), as the
remembered messages and their parts crowd the caches and the collector's older generations.
"""

from __future__ import annotations

import weakref
from collections.abc import Callable, Hashable
from typing import Any, Generic, TypeVar

from protocol.messages import Message

__all__ = ["Recent", "decode", "joined", "left", "shared"]

K = TypeVar("K", bound=Hashable)
V = TypeVar("V")
M = TypeVar("M", bound=Message)

#: Entries remembered: a burst reaches every subscriber within a few loop turns, so a short
#: memory suffices; when full it starts over (cheaper than keeping an order).
SIZE = 512


class Recent(Generic[K, V]):
    """The values made for the last few keys; for the event loop's thread (each process's bus
    subscriptions decode and judge there)."""

    def __init__(self, size: int = SIZE) -> None:
        self._size = size
        self._items: dict[K, V] = {}
        _memories.add(self)

    def get(self, key: K) -> V | None:
        """The value remembered for ``key``, if any."""
        return self._items.get(key)

    def put(self, key: K, value: V) -> None:
        """Remember ``value`` for ``key`` (forgetting everything when full)."""
        if len(self._items) >= self._size:
            self._items.clear()
        self._items[key] = value

    def clear(self) -> None:
        """Forget everything."""
        self._items.clear()


#: Every Recent (weakly: one dropped is gone), all forgotten when sharing ends.
_memories: weakref.WeakSet[Recent[Any, Any]] = weakref.WeakSet()
_decoded: Recent[tuple[type[Message], bytes], Message] = Recent()
#: The buses open in this process (on its event loop's thread, like everything here).
_buses = 0


def joined() -> None:
    """A bus opened in this process."""
    global _buses
    _buses += 1


def left() -> None:
    """A bus of this process closed; with one or none left, nothing is remembered any more."""
    global _buses
    _buses = max(0, _buses - 1)
    if _buses < 2:
        for memory in _memories:
            memory.clear()


def shared() -> bool:
    """Whether several buses of this process may hear the same payload (remembering pays)."""
    return _buses > 1


def decode(model: type[M], validate: Callable[[bytes], M], payload: bytes) -> M:
    """``validate(payload)``, or, while the process has several buses, the message it gave for
    an equal payload lately (this process's memory, shared by all its buses). A payload that
    fails validation is not remembered: each subscriber counts it as invalid."""
    if _buses < 2:
        return validate(payload)
    key = (model, payload)
    found = _decoded.get(key)
    if found is not None:
        return found  # type: ignore[return-value]  # stored under its own model
    msg = validate(payload)
    _decoded.put(key, msg)
    return msg
