"""The zenoh transport hands every sample's own key to its callback, wildcards or not."""

from __future__ import annotations

import queue
from collections.abc import Iterator

import pytest

from protocol.bus.transport import TransportConfig, ZenohTransport
from tests.support import EVENT_TIMEOUT_S


@pytest.fixture
def transport() -> Iterator[ZenohTransport]:
    # A peer that neither listens nor dials: it hears its own publications, nothing else.
    t = ZenohTransport(TransportConfig(mode="peer", connect=(), listen=()))
    yield t
    t.close()


@pytest.mark.parametrize("keyexpr, expected", [
    ("boxpush/t/sense/robot-1", ["boxpush/t/sense/robot-1"]),  # no wildcard: the key is known
    ("boxpush/t/sense/*", ["boxpush/t/sense/robot-1", "boxpush/t/sense/robot-2"]),
    ("boxpush/t/**", ["boxpush/t/sense/robot-1", "boxpush/t/sense/robot-2", "boxpush/t/drive"]),
    ("boxpush/t/sense/$*-2", ["boxpush/t/sense/robot-2"]),
])
def test_each_sample_reaches_the_callback_with_its_own_key(
        transport: ZenohTransport, keyexpr: str, expected: list[str]) -> None:
    got: queue.Queue[tuple[str, bytes]] = queue.Queue()
    transport.subscribe(keyexpr, lambda key, payload: got.put((key, payload)))
    sent = ["boxpush/t/sense/robot-1", "boxpush/t/sense/robot-2", "boxpush/t/drive"]
    for i, key in enumerate(sent):
        transport.put(key, str(i).encode())
    # A subscription hears its samples in order: once this last one is in, so is the rest.
    transport.put(expected[-1], b"end")
    heard = []
    while (sample := got.get(timeout=EVENT_TIMEOUT_S))[1] != b"end":
        heard.append(sample)
    assert heard == [(key, str(sent.index(key)).encode()) for key in expected]
