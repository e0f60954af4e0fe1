"""The transport seam under the typed bus: zenoh for real, in-memory for unit tests.

A transport moves bytes between keys and tells who is alive; it knows nothing of message types.
Callbacks may run on a foreign thread (zenoh's): they must only copy and hand off, never block
or call back into the transport (zenoh-python's rule).
"""

from __future__ import annotations

import contextlib
import json
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal, Protocol

import zenoh

__all__ = [
    "DEFAULT_ENDPOINT",
    "DataCallback",
    "LivelinessCallback",
    "MemoryNetwork",
    "MemoryTransport",
    "Transport",
    "TransportConfig",
    "ZenohTransport",
    "free_loopback_endpoint",
]

#: Where ``boxpush run`` opens its embedded router, and where agents connect by default.
DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
#: How long a flush (an agent stopping, a lingering close) waits for a router's reply (a router
#: gone or cut off: the samples are lost anyway).
FLUSH_TIMEOUT_S = 1.0


def free_loopback_endpoint() -> str:
    """A TCP loopback endpoint on a port that was free a moment ago (for a router or agent
    that must not collide with another run's: tests, benchmarks)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


DataCallback = Callable[[str, bytes], None]
LivelinessCallback = Callable[[str, bool], None]
Mode = Literal["peer", "client", "router"]


class Handle(Protocol):
    """Something declared on a transport that can be undeclared."""

    def undeclare(self) -> None: ...


class Transport(Protocol):
    """Bytes pub/sub plus liveliness tokens."""

    def put(self, key: str, payload: bytes, *, droppable: bool = False,
            express: bool = False) -> None: ...

    def subscribe(self, keyexpr: str, callback: DataCallback, *,
                  remote_only: bool = False) -> Handle: ...

    def subscribed(self, key: str) -> bool: ...

    def declare_token(self, key: str) -> Handle: ...

    def watch_liveliness(self, keyexpr: str, callback: LivelinessCallback) -> Handle: ...

    def flush(self) -> None: ...

    def close(self) -> None: ...


@dataclass(frozen=True)
class TransportConfig:
    """How a process joins the zenoh network.

    The default is a client of a router on loopback, with multicast scouting off, so nothing
    leaves the machine unless an endpoint says so. ``config_file`` (a zenoh JSON5 config: TLS,
    access control…) is loaded first and the other fields override it.
    """

    mode: Mode = "client"
    connect: tuple[str, ...] = (DEFAULT_ENDPOINT,)
    listen: tuple[str, ...] = ()
    lease_ms: int | None = None
    multicast_scouting: bool = False
    config_file: str | None = None
    extra: dict[str, object] = field(default_factory=dict)

    def to_zenoh(self) -> zenoh.Config:
        """The zenoh ``Config`` for this transport."""
        cfg = zenoh.Config.from_file(self.config_file) if self.config_file else zenoh.Config()
        cfg.insert_json5("mode", json.dumps(self.mode))
        cfg.insert_json5("connect/endpoints", json.dumps(list(self.connect)))
        cfg.insert_json5("listen/endpoints", json.dumps(list(self.listen)))
        cfg.insert_json5("scouting/multicast/enabled", json.dumps(self.multicast_scouting))
        if self.lease_ms is not None:
            cfg.insert_json5("transport/link/tx/lease", json.dumps(self.lease_ms))
        for key, value in self.extra.items():
            cfg.insert_json5(key, json.dumps(value))
        return cfg


class ZenohTransport:
    """A :class:`Transport` over one zenoh session."""

    def __init__(self, config: TransportConfig) -> None:
        self._session = zenoh.open(config.to_zenoh())
        self._publishers: dict[tuple[str, bool, bool], zenoh.Publisher] = {}
        self._declared: list[Handle] = []
        self._lock = threading.Lock()

    @property
    def session(self) -> zenoh.Session:
        """The underlying session (for tools that need raw zenoh)."""
        return self._session

    def put(self, key: str, payload: bytes, *, droppable: bool = False,
            express: bool = False) -> None:
        """Publish ``payload``; reliable (blocking on congestion) unless ``droppable``.

        ``express`` sends at once instead of batching: lower latency for the control loop's
        request/reply traffic (Sense → Drive), at some cost in throughput.
        """
        self._publisher(key, droppable, express).put(payload)

    def subscribed(self, key: str) -> bool:
        """Whether any subscriber anywhere (this session's included) matches ``key`` now.

        Zenoh's matching status of the key's publisher: the router tells a client which
        subscriptions it has, so this is a local read (under 2 µs), not a query.
        """
        status = self._publisher(key, False, False).matching_status
        # zenoh's stubs call the property a bool; it is a MatchingStatus (zenoh 1.x).
        return bool(status.matching)  # type: ignore[attr-defined]

    def _publisher(self, key: str, droppable: bool, express: bool) -> zenoh.Publisher:
        publisher = self._publishers.get((key, droppable, express))
        if publisher is None:
            publisher = self._session.declare_publisher(
                key,
                congestion_control=(
                    zenoh.CongestionControl.DROP if droppable else zenoh.CongestionControl.BLOCK
                ),
                express=express,
            )
            self._publishers[(key, droppable, express)] = publisher
        return publisher

    def subscribe(self, keyexpr: str, callback: DataCallback, *,
                  remote_only: bool = False) -> Handle:
        """Call ``callback(key, payload)`` on zenoh's thread for every sample on ``keyexpr``;
        ``remote_only``: not for this session's own publications (a container delivers those
        itself, :mod:`protocol.bus.local`)."""

        def on_any(sample: zenoh.Sample) -> None:
            callback(str(sample.key_expr), sample.payload.to_bytes())

        def on_key(sample: zenoh.Sample) -> None:
            # Every sample of a key without wildcards has that key: not asking zenoh for it
            # (a string made per sample) saves a third of this thread's time per sample,
            # which is time the event loop waits for the GIL.
            callback(keyexpr, sample.payload.to_bytes())

        handler = on_any if "*" in keyexpr else on_key
        origin = zenoh.Locality.REMOTE if remote_only else zenoh.Locality.ANY
        return self._remember(self._session.declare_subscriber(keyexpr, handler,
                                                               allowed_origin=origin))

    def declare_token(self, key: str) -> Handle:
        """Declare a liveliness token: alive while this session is."""
        return self._remember(self._session.liveliness().declare_token(key))

    def watch_liveliness(self, keyexpr: str, callback: LivelinessCallback) -> Handle:
        """Report tokens on ``keyexpr`` appearing (True) and vanishing (False), history first."""

        def on_sample(sample: zenoh.Sample) -> None:
            callback(str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT)

        sub = self._session.liveliness().declare_subscriber(keyexpr, on_sample, history=True)
        return self._remember(sub)

    def _remember(self, handle: Handle) -> Handle:
        with self._lock:
            self._declared.append(handle)
        return handle

    def close(self, linger_s: float = 0.0) -> None:
        """Undeclare everything explicitly, then close the session (zenoh-python #434).

        ``linger_s`` > 0 first waits for the router to have read everything published (see
        :meth:`flush`) and then that long, as a socket's SO_LINGER does: closing the session
        discards what is still queued for the link or in the router's queues to slow
        subscribers. ``boxpush replay`` lost the last message of a log (the learner's 15 KB
        closing knowledge snapshot) that way, behind 3,000 others at ``--rate 0``: with the
        barrier alone in two runs of three, with a second of linger in none of five.
        """
        if linger_s > 0.0:
            self.flush()
            time.sleep(linger_s)  # no zenoh API says when the router's queues are empty
        with self._lock:
            declared, self._declared = self._declared, []
        for handle in reversed(declared):
            _quietly_undeclare(handle)
        for publisher in self._publishers.values():
            _quietly_undeclare(publisher)
        self._publishers.clear()
        if not self._session.is_closed():
            self._session.close()  # type: ignore[no-untyped-call]

    def flush(self) -> None:
        """Wait until each router this session is a client of has read everything published
        so far (bounded by :data:`FLUSH_TIMEOUT_S` each): a query to the router's admin space
        travels the same queue after the samples, and its reply comes once the router has read
        them. (A query to a key nobody serves is answered by the session itself and proves
        nothing.) An access-control list that denies the admin space makes it wait the bound.
        Closing the session right after a publication can otherwise lose it (an agent's last
        words, such as the learner's final knowledge).
        """
        if not self._publishers or self._session.is_closed():
            return
        routers = list(self._session.info.routers_zid())
        with contextlib.suppress(zenoh.ZError):
            for router in routers:
                for _ in self._session.get(f"@/{router}/router", timeout=FLUSH_TIMEOUT_S):
                    pass


def _quietly_undeclare(handle: Handle) -> None:
    # Undeclaring twice, or after the peer went away, raises; at shutdown that is no news.
    with contextlib.suppress(zenoh.ZError):
        handle.undeclare()


def _matches(keyexpr: str, key: str) -> bool:
    return bool(zenoh.KeyExpr(keyexpr).intersects(zenoh.KeyExpr(key)))


class MemoryNetwork:
    """An in-process stand-in for a zenoh network, shared by several MemoryTransports."""

    def __init__(self) -> None:
        self.lock = threading.RLock()
        #: (key expression, callback, the subscribing endpoint if it hears only others)
        self.subscribers: list[tuple[str, DataCallback, MemoryTransport | None]] = []
        self.tokens: dict[str, int] = {}
        self.watchers: list[tuple[str, LivelinessCallback]] = []

    def transport(self) -> MemoryTransport:
        """A new endpoint on this network."""
        return MemoryTransport(self)


class _MemoryHandle:
    def __init__(self, undo: Callable[[], None]) -> None:
        self._undo: Callable[[], None] | None = undo

    def undeclare(self) -> None:
        if self._undo is not None:
            undo, self._undo = self._undo, None
            undo()


class MemoryTransport:
    """A :class:`Transport` that delivers synchronously inside one process (unit tests only)."""

    def __init__(self, network: MemoryNetwork) -> None:
        self._net = network
        self._handles: list[_MemoryHandle] = []

    def put(self, key: str, payload: bytes, *, droppable: bool = False,
            express: bool = False) -> None:
        """Deliver ``payload`` to every matching subscriber, now, on this thread."""
        with self._net.lock:
            targets = [cb for expr, cb, deaf_to in self._net.subscribers
                       if deaf_to is not self and _matches(expr, key)]
        for callback in targets:
            callback(key, bytes(payload))

    def flush(self) -> None:
        """Nothing to wait for: :meth:`put` has delivered before it returns."""

    def subscribed(self, key: str) -> bool:
        """Whether a subscriber on this network (other than a deaf one of ours) matches."""
        with self._net.lock:
            return any(deaf_to is not self and _matches(expr, key)
                       for expr, _, deaf_to in self._net.subscribers)

    def subscribe(self, keyexpr: str, callback: DataCallback, *,
                  remote_only: bool = False) -> Handle:
        """Register ``callback`` for keys matching ``keyexpr`` (from other endpoints only, if
        ``remote_only``)."""
        entry = (keyexpr, callback, self if remote_only else None)
        with self._net.lock:
            self._net.subscribers.append(entry)
        return self._keep(lambda: self._net.subscribers.remove(entry))

    def declare_token(self, key: str) -> Handle:
        """Announce ``key`` as alive until undeclared or closed."""
        with self._net.lock:
            self._net.tokens[key] = self._net.tokens.get(key, 0) + 1
            watchers = [cb for expr, cb in self._net.watchers if _matches(expr, key)]
        for callback in watchers:
            callback(key, True)
        return self._keep(lambda: self._drop_token(key))

    def _drop_token(self, key: str) -> None:
        with self._net.lock:
            self._net.tokens[key] -= 1
            gone = self._net.tokens[key] == 0
            if gone:
                del self._net.tokens[key]
            watchers = [cb for expr, cb in self._net.watchers if _matches(expr, key)]
        if gone:
            for callback in watchers:
                callback(key, False)

    def watch_liveliness(self, keyexpr: str, callback: LivelinessCallback) -> Handle:
        """Report matching tokens now (history) and as they come and go."""
        entry = (keyexpr, callback)
        with self._net.lock:
            self._net.watchers.append(entry)
            present = [k for k in self._net.tokens if _matches(keyexpr, k)]
        for key in present:
            callback(key, True)
        return self._keep(lambda: self._net.watchers.remove(entry))

    def _keep(self, undo: Callable[[], None]) -> Handle:
        handle = _MemoryHandle(undo)
        self._handles.append(handle)
        return handle

    def close(self) -> None:
        """Undeclare everything this endpoint declared."""
        handles, self._handles = self._handles, []
        for handle in reversed(handles):
            handle.undeclare()
