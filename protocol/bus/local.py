"""In-process delivery between the agents of one container, without a trip through zenoh.

Zenoh hands a session's own publications to its own subscribers on one of its threads, so an
agent talking to another agent of the same process paid what a remote one does: a wake-up of
zenoh's thread, a hand-over of the GIL to it and back (every ``put`` releases the GIL), and a
cross-thread wake-up of the event loop — with the world and its robots in one process, most of
a tick. A :class:`LocalHub` delivers them itself: the views of a shared session
(:class:`~protocol.bus.shared.TransportView`) register their subscriptions here and declare
them in zenoh as ``remote_only``; a put through a view is handed to the matching local
callbacks right away, on the publisher's thread, and still sent through zenoh to everyone else.
Each sample reaches each subscriber once, by one path or the other.
"""

from __future__ import annotations

import threading
from collections.abc import Callable

import zenoh

from protocol.bus.transport import DataCallback

__all__ = ["LocalHub"]


class _HubHandle:
    def __init__(self, undo: Callable[[], None]) -> None:
        self._undo: Callable[[], None] | None = undo

    def undeclare(self) -> None:
        undo, self._undo = self._undo, None
        if undo is not None:
            undo()


class LocalHub:
    """The subscriptions of one process's agents, and delivery to them of what they publish."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._subscribers: list[tuple[zenoh.KeyExpr, DataCallback]] = []
        # Callbacks per concrete key, found once: matching key expressions costs more than
        # delivering. Cleared whenever a subscription comes or goes.
        self._targets: dict[str, tuple[DataCallback, ...]] = {}

    def subscribe(self, keyexpr: str, callback: DataCallback) -> _HubHandle:
        """Hand ``callback`` every local put on a key matching ``keyexpr`` until undeclared."""
        entry = (zenoh.KeyExpr(keyexpr), callback)
        with self._lock:
            self._subscribers.append(entry)
            self._targets = {}
        return _HubHandle(lambda: self._remove(entry))

    def _remove(self, entry: tuple[zenoh.KeyExpr, DataCallback]) -> None:
        with self._lock:
            self._subscribers.remove(entry)
            self._targets = {}

    def deliver(self, key: str, payload: bytes) -> None:
        """Call every local subscriber of ``key`` with ``payload``, now, on this thread."""
        for callback in self._targets_of(key):
            callback(key, payload)

    def subscribed(self, key: str) -> bool:
        """Whether an agent of this process subscribes to ``key``."""
        return bool(self._targets_of(key))

    def _targets_of(self, key: str) -> tuple[DataCallback, ...]:
        targets = self._targets.get(key)
        if targets is None:
            concrete = zenoh.KeyExpr(key)
            with self._lock:
                targets = tuple(cb for expr, cb in self._subscribers if expr.intersects(concrete))
                self._targets[key] = targets
        return targets
