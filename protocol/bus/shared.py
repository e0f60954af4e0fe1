"""One zenoh session shared by several agents of one process: each gets its own view of it.

A container process (``agents.runtime.container``) runs several agents on one event loop over one
session. Each agent's :class:`~protocol.bus.bus.Bus` owns its transport and closes it when the
agent stops; a :class:`TransportView` makes that close undeclare only what *this* agent declared
(its subscriptions, its liveliness token), so the other agents keep the session. The session
itself is closed once, by whoever opened it, after every agent has stopped.

Agents in one process still hear each other, and their traffic still reaches every other
process. Given a :class:`~protocol.bus.local.LocalHub` (the container's), the views deliver to
each other through it, on the loop's thread, and zenoh only carries what crosses the process;
without one, zenoh delivers a session's own publications to its own subscribers (on its thread).
"""

from __future__ import annotations

import contextlib
import threading

import zenoh

from protocol.bus.local import LocalHub
from protocol.bus.transport import DataCallback, Handle, LivelinessCallback, Transport

__all__ = ["TransportView"]


class _ViewHandle:
    """A declaration made through a view: undeclared once, by its owner or by the view."""

    def __init__(self, inner: Handle) -> None:
        self._inner: Handle | None = inner

    def undeclare(self) -> None:
        inner, self._inner = self._inner, None
        if inner is not None:
            # The session may already have dropped it (closed, or the router went away).
            with contextlib.suppress(zenoh.ZError):
                inner.undeclare()


class _Both:
    """A subscription made of a zenoh one (remote samples) and a hub one (local samples)."""

    def __init__(self, remote: Handle, local: Handle) -> None:
        self._remote, self._local = remote, local

    def undeclare(self) -> None:
        try:
            self._local.undeclare()
        finally:
            self._remote.undeclare()


class TransportView:
    """A :class:`~protocol.bus.transport.Transport` over a shared one; ``close`` is local."""

    def __init__(self, shared: Transport, hub: LocalHub | None = None) -> None:
        self._shared = shared
        self._hub = hub
        self._handles: list[_ViewHandle] = []
        self._lock = threading.Lock()
        self._closed = False

    def put(self, key: str, payload: bytes, *, droppable: bool = False,
            express: bool = False) -> None:
        """Publish through the shared session (publishers are shared: one per key), and to
        this process's subscribers through the hub."""
        self._shared.put(key, payload, droppable=droppable, express=express)
        if self._hub is not None:
            self._hub.deliver(key, payload)

    def subscribed(self, key: str) -> bool:
        """Whether any subscriber, in this process or elsewhere, matches ``key``."""
        return (self._hub is not None and self._hub.subscribed(key)) or self._shared.subscribed(key)

    def subscribe(self, keyexpr: str, callback: DataCallback, *,
                  remote_only: bool = False) -> Handle:
        """Subscribe on the shared session (and the hub); undeclared when this view closes."""
        if self._hub is None or remote_only:
            return self._keep(self._shared.subscribe(keyexpr, callback, remote_only=remote_only))
        local = self._hub.subscribe(keyexpr, callback)
        try:
            remote = self._shared.subscribe(keyexpr, callback, remote_only=True)
        except BaseException:
            local.undeclare()
            raise
        return self._keep(_Both(remote, local))

    def declare_token(self, key: str) -> Handle:
        """This agent's own liveliness token on the shared session."""
        return self._keep(self._shared.declare_token(key))

    def watch_liveliness(self, keyexpr: str, callback: LivelinessCallback) -> Handle:
        """Watch tokens through the shared session; undeclared when this view closes."""
        return self._keep(self._shared.watch_liveliness(keyexpr, callback))

    def flush(self) -> None:
        """Wait until what the shared session published so far has reached its routers."""
        self._shared.flush()

    def _keep(self, inner: Handle) -> Handle:
        handle = _ViewHandle(inner)
        with self._lock:
            if self._closed:
                handle.undeclare()
                raise RuntimeError("this transport view is closed")
            self._handles.append(handle)
        return handle

    def close(self) -> None:
        """Undeclare everything declared through this view; the session stays open."""
        with self._lock:
            handles, self._handles, self._closed = self._handles, [], True
        for handle in reversed(handles):
            handle.undeclare()
