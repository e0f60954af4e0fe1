"""A container's hub: its agents hear each other once, without zenoh's thread; others still hear."""

from __future__ import annotations

import threading
from collections.abc import Iterator

import pytest

from protocol.bus.local import LocalHub
from protocol.bus.shared import TransportView
from protocol.bus.transport import MemoryNetwork, TransportConfig, ZenohTransport


def test_views_with_a_hub_hear_each_other_once_and_others_still_hear() -> None:
    net = MemoryNetwork()
    shared, outside = net.transport(), net.transport()
    hub = LocalHub()
    a, b = TransportView(shared, hub), TransportView(shared, hub)
    got: list[tuple[str, str]] = []
    a.subscribe("k/*", lambda key, p: got.append(("a", p.decode())))
    b.subscribe("k/1", lambda key, p: got.append(("b", p.decode())))
    outside.subscribe("k/**", lambda key, p: got.append(("out", p.decode())))
    b.put("k/1", b"x")
    assert sorted(got) == [("a", "x"), ("b", "x"), ("out", "x")]  # each once
    got.clear()
    outside.put("k/1", b"y")  # from another process: through the transport, once each
    assert sorted(got) == [("a", "y"), ("b", "y"), ("out", "y")]


def test_closing_a_view_ends_its_hub_subscriptions() -> None:
    shared = MemoryNetwork().transport()
    hub = LocalHub()
    a, b = TransportView(shared, hub), TransportView(shared, hub)
    got: list[str] = []
    a.subscribe("k", lambda key, p: got.append("a"))
    b.subscribe("k", lambda key, p: got.append("b"))
    a.put("k", b"1")
    a.close()
    b.put("k", b"2")
    assert got == ["a", "b", "b"]


def test_a_hub_matches_key_expressions_and_forgets_when_subscriptions_change() -> None:
    hub = LocalHub()
    got: list[str] = []
    first = hub.subscribe("r/**", lambda key, p: got.append(f"all {key}"))
    hub.deliver("r/x/1", b"")
    hub.subscribe("r/x/*", lambda key, p: got.append(f"x {key}"))
    hub.deliver("r/x/1", b"")  # the new subscription is heard at once (the cache was dropped)
    first.undeclare()
    hub.deliver("r/x/1", b"")
    hub.deliver("r/y", b"")
    assert got == ["all r/x/1", "all r/x/1", "x r/x/1", "x r/x/1"]


@pytest.fixture
def session_transport(router_endpoint: str) -> Iterator[ZenohTransport]:
    transport = ZenohTransport(TransportConfig(connect=(router_endpoint,)))
    yield transport
    transport.close()


def test_over_zenoh_a_view_hears_its_own_session_only_through_the_hub(
        session_transport: ZenohTransport, router_endpoint: str) -> None:
    # The local subscriber is declared remote-only: zenoh must not hand it the session's own
    # publication a second time. An outside session's sample proves the subscription is live
    # and, arriving after the local put, that zenoh had nothing else queued for it.
    hub = LocalHub()
    view = TransportView(session_transport, hub)
    got: list[bytes] = []
    arrived = threading.Event()

    def on_sample(key: str, payload: bytes) -> None:
        got.append(payload)
        if payload == b"remote":
            arrived.set()

    view.subscribe("bench/local/k", on_sample)
    outside = ZenohTransport(TransportConfig(connect=(router_endpoint,)))
    try:
        view.put("bench/local/k", b"local")
        assert got == [b"local"]  # delivered by the hub, synchronously
        # The outside session may not have heard of the subscription yet: repeat until heard.
        for _ in range(400):
            outside.put("bench/local/k", b"remote")
            if arrived.wait(0.05):
                break
        else:
            pytest.fail("the outside session's samples never arrived")
    finally:
        outside.close()
    assert got[0] == b"local" and set(got[1:]) == {b"remote"}
