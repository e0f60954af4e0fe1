"""The typed bus over a transport: what agents publish and subscribe with.

* :mod:`~protocol.bus.transport` — the seam: zenoh (:class:`ZenohTransport`) or an in-memory
  bus for unit tests (:class:`MemoryTransport`), and the endpoint conventions;
* :mod:`~protocol.bus.delivery` — the hand-over from zenoh's threads to the asyncio loop
  (bounded inboxes, batched wake-ups, counted drops);
* :mod:`~protocol.bus.bus` — :class:`Bus`: typed publish/subscribe, headers, liveliness,
  statistics;
* :mod:`~protocol.bus.shared` — :class:`TransportView`: one agent's share of a session that
  several agents of one process use;
* :mod:`~protocol.bus.local` — :class:`LocalHub`: delivery between the agents of one process
  on its loop's thread, without a trip through zenoh's.
"""

from __future__ import annotations

from protocol.bus.bus import Bus, BusStatistics, Subscription
from protocol.bus.transport import (
    DEFAULT_ENDPOINT,
    MemoryNetwork,
    MemoryTransport,
    Transport,
    TransportConfig,
    ZenohTransport,
)

__all__ = [
    "DEFAULT_ENDPOINT",
    "Bus",
    "BusStatistics",
    "MemoryNetwork",
    "MemoryTransport",
    "Subscription",
    "Transport",
    "TransportConfig",
    "ZenohTransport",
]
