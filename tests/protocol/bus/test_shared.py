"""A view of a shared transport: closing it undeclares only what went through it."""

from __future__ import annotations

import pytest

from protocol.bus.local import LocalHub
from protocol.bus.shared import TransportView
from protocol.bus.transport import MemoryNetwork


def test_closing_one_view_leaves_the_others_and_the_session() -> None:
    net = MemoryNetwork()
    shared = net.transport()
    a, b = TransportView(shared), TransportView(shared)
    got: list[tuple[str, str]] = []
    a.subscribe("k", lambda key, p: got.append(("a", p.decode())))
    b.subscribe("k", lambda key, p: got.append(("b", p.decode())))
    a.declare_token("alive/a")
    b.declare_token("alive/b")
    a.close()
    b.put("k", b"after")
    assert got == [("b", "after")]  # a's subscription went, b's stayed
    assert set(net.tokens) == {"alive/b"}  # and so did a's token only


def test_a_closed_view_declares_nothing_more() -> None:
    view = TransportView(MemoryNetwork().transport())
    view.close()
    with pytest.raises(RuntimeError, match="closed"):
        view.subscribe("k", lambda key, p: None)


def test_a_view_counts_the_subscribers_of_its_process_and_of_others() -> None:
    net = MemoryNetwork()
    hub = LocalHub()
    shared = net.transport()
    one, two = TransportView(shared, hub), TransportView(shared, hub)
    assert not one.subscribed("a/b")
    handle = two.subscribe("a/*", lambda key, payload: None)  # local: the hub's
    assert one.subscribed("a/b")
    handle.undeclare()
    assert not one.subscribed("a/b")
    net.transport().subscribe("a/**", lambda key, payload: None)  # another process's
    assert one.subscribed("a/b")
