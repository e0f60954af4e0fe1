"""One decode per payload per process, however many of its agents subscribe to it.

In a container of 24 robots every heartbeat, every ``WorldState`` and every team message reaches
24 subscriptions, and each decoded and judged it again: in a 24-robot episode that was a third of
the container's time (190,000 decodes of the same few thousand payloads). The messages are frozen
pydantic models, so one decoded instance can be handed to every subscriber. What the
:class:`~protocol.bus.guard.Guard` judges per receiver (owners, clocks, terms) is still judged
per receiver; only what depends on the message alone (decoding, the size of its numbers) is done
once.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TypeVar

from protocol.messages import Message

__all__ = ["RecentDecodes", "recent"]

M = TypeVar("M", bound=Message)

#: Payloads remembered: a burst reaches every subscriber within a few loop turns, so a short
#: memory suffices; when full it starts over (cheaper than keeping an order).
_SIZE = 512


class RecentDecodes:
    """The messages decoded from the last few payloads, per model; for the event loop's thread
    (each process's bus subscriptions decode there)."""

    def __init__(self, size: int = _SIZE) -> None:
        self._size = size
        self._items: dict[tuple[type[Message], bytes], Message] = {}

    def decode(self, model: type[M], validate: Callable[[bytes], M], payload: bytes) -> M:
        """``validate(payload)``, or the message it gave for an equal payload lately. A payload
        that fails validation is not remembered: each subscriber counts it as invalid."""
        key = (model, payload)
        found = self._items.get(key)
        if found is not None:
            return found  # type: ignore[return-value]  # stored under its own model
        msg = validate(payload)
        if len(self._items) >= self._size:
            self._items.clear()
        self._items[key] = msg
        return msg


#: This process's memory (every bus of the process shares it).
recent = RecentDecodes()
