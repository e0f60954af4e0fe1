"""The typed bus over the in-memory transport: stamping, delivery, validation, drops, liveliness.

Each test runs its own event loop (``asyncio.run``) and waits on what it expects to see, with a
generous deadline, never on a sleep.
"""

from __future__ import annotations

import asyncio
import dataclasses
import logging
import math
import threading
import time
from collections.abc import Callable, Coroutine
from contextvars import Context
from typing import Any, TypeVar, TypeVarTuple

import pytest

from protocol.bus import memo
from protocol.bus.bus import Bus, BusStatistics, TopicStatistics
from protocol.bus.transport import MemoryNetwork, MemoryTransport
from protocol.codec import decode, encode
from protocol.messages import Command, Drive, Header, Heartbeat, Ready
from protocol.topics import COMMAND, DRIVE, HEARTBEAT, READY
from tests.support import Collector, assert_on_grid, record_call_at

RUN = "unit"
DEADLINE_S = 10.0
T = TypeVar("T")
Ts = TypeVarTuple("Ts")


def run(coro: Coroutine[Any, Any, T]) -> T:
    """Run one test body in a fresh event loop."""
    return asyncio.run(asyncio.wait_for(coro, DEADLINE_S))


def ready(n: int) -> Ready:
    """A small valid message, distinguishable by ``round``."""
    return Ready(term=1, round=n, robot="robot-1")


async def settle(bus: Bus) -> None:
    """Let every pending wake-up and delivery run, by a round trip through a marker topic."""
    marker = Collector()
    sub = bus.subscribe(HEARTBEAT, marker, id="marker")
    bus.publish(HEARTBEAT, Heartbeat(agent="marker", kind="test"), id="marker")
    await marker.until(1)
    sub.close()


def pair() -> tuple[MemoryNetwork, Bus, Bus]:
    """A network with two buses on it (call inside a running loop)."""
    net = MemoryNetwork()
    return net, Bus(net.transport(), RUN, "alice"), Bus(net.transport(), RUN, "bob")


# --- publishing ------------------------------------------------------------------------------


def test_publish_stamps_the_header() -> None:
    async def body() -> None:
        _, alice, bob = pair()
        got = Collector()
        bob.subscribe(READY, got)
        alice.sim_time = 12.5
        before = time.time()
        sent = [alice.publish(READY, ready(i)) for i in range(3)]
        after = time.time()
        received = await got.until(3)
        assert received == sent
        assert [msg.header.seq for msg in received] == [1, 2, 3]
        for msg in received:
            assert msg.header.sender == "alice"
            assert msg.header.sim_time == 12.5
            assert before <= msg.header.wall_time <= after
        assert [msg.round for msg in received] == [0, 1, 2]

    run(body())


def test_stamped_messages_equal_validated_ones() -> None:
    # Stamping skips validation for speed: the result must be indistinguishable from a model
    # built the validated way, and survive the wire unchanged.
    async def body() -> None:
        _, alice, _ = pair()
        alice.sim_time = 3
        sent = alice.publish(COMMAND, Command(term=1, round=0, assignments=[]))
        header = Header(sender="alice", seq=1, sim_time=3.0, wall_time=sent.header.wall_time)
        expected = Command(term=1, round=0, assignments=[], header=header)
        assert sent == expected
        assert sent.model_fields_set == {"term", "round", "assignments", "header"}
        assert sent.header.model_fields_set == expected.header.model_fields_set
        assert decode(Command, encode(sent)) == sent
        assert type(sent.header.sim_time) is float

    run(body())


@pytest.mark.parametrize("bad", [math.nan, math.inf, -1.0])
def test_sim_time_must_be_finite_and_non_negative(bad: float) -> None:
    async def body() -> None:
        _, alice, _ = pair()
        with pytest.raises(ValueError, match="sim_time"):
            alice.sim_time = bad
        assert alice.sim_time == 0.0

    run(body())


def test_sequence_numbers_span_topics() -> None:
    async def body() -> None:
        _, alice, _ = pair()
        first = alice.publish(READY, ready(0))
        second = alice.publish(COMMAND, Command(term=1, round=0, assignments=[]))
        assert (first.header.seq, second.header.seq) == (1, 2)

    run(body())


def test_publish_leaves_the_message_unchanged() -> None:
    async def body() -> None:
        _, alice, _ = pair()
        original = ready(1)
        sent = alice.publish(READY, original)
        assert original.header.seq == 0 and original.header.sender == ""
        assert sent.model_dump(exclude={"header"}) == original.model_dump(exclude={"header"})

    run(body())


def test_publish_refuses_the_wrong_model() -> None:
    async def body() -> None:
        _, alice, _ = pair()
        with pytest.raises(TypeError, match="carries Ready"):
            # Deliberately the wrong model (mypy cannot solve M for it): publish must refuse it.
            alice.publish(READY, Command(term=1, round=0, assignments=[]))  # type: ignore[misc]
        assert alice.statistics().total().sent == 0

    run(body())


def test_per_agent_topics_need_an_id_and_filter_by_it() -> None:
    async def body() -> None:
        _, alice, bob = pair()
        mine, everyone = Collector(), Collector()
        bob.subscribe(DRIVE, mine, id="robot-2")
        bob.subscribe(DRIVE, everyone)
        with pytest.raises(ValueError, match="needs an id"):
            alice.publish(DRIVE, Drive(robot="robot-1", tick=0, vx=0, vy=0))
        for robot in ("robot-1", "robot-2", "robot-3"):
            alice.publish(DRIVE, Drive(robot=robot, tick=0, vx=0, vy=0), id=robot)
        assert [d.robot for d in await everyone.until(3)] == ["robot-1", "robot-2", "robot-3"]
        await settle(bob)
        assert [d.robot for d in mine.items] == ["robot-2"]

    run(body())


def test_subscribed_follows_subscribers_of_the_topic_and_id() -> None:
    async def body() -> None:
        _, alice, bob = pair()
        assert not alice.subscribed(DRIVE, id="robot-1")
        sub = bob.subscribe(DRIVE, Collector(), id="robot-2")
        assert not alice.subscribed(DRIVE, id="robot-1")  # another robot's key
        assert alice.subscribed(DRIVE, id="robot-2")
        sub.close()
        assert not alice.subscribed(DRIVE, id="robot-2")
        bob.subscribe(DRIVE, Collector())  # every robot's
        assert alice.subscribed(DRIVE, id="robot-1")
        assert not alice.subscribed(READY)

    run(body())


def test_publish_all_stamps_routes_and_sends_each_in_order() -> None:
    async def body() -> None:
        _, alice, bob = pair()
        mine, everyone = Collector(), Collector()
        bob.subscribe(DRIVE, mine, id="robot-2")
        bob.subscribe(DRIVE, everyone)
        alice.publish(READY, ready(0))  # sequence numbers go on across both ways of sending
        sent = alice.publish_all(DRIVE, [(r, Drive(robot=r, tick=4, vx=1, vy=0))
                                         for r in ("robot-1", "robot-2", "robot-3")])
        received = await everyone.until(3)
        assert received == sent
        assert [d.header.seq for d in received] == [2, 3, 4]
        assert [d.robot for d in received] == ["robot-1", "robot-2", "robot-3"]
        await settle(bob)
        assert [d.robot for d in mine.items] == ["robot-2"]
        assert alice.statistics().topics[DRIVE.key(alice.run, "robot-1")].sent == 1

    run(body())


def test_publish_all_sends_nothing_if_one_message_is_of_the_wrong_model() -> None:
    async def body() -> None:
        _, alice, bob = pair()
        everyone = Collector()
        bob.subscribe(DRIVE, everyone)
        good = Drive(robot="robot-1", tick=0, vx=0, vy=0)
        with pytest.raises(TypeError, match="carries Drive"):
            alice.publish_all(DRIVE, [("robot-1", good), ("robot-2", ready(1))])  # type: ignore[misc]
        await settle(bob)
        assert everyone.items == []

    run(body())


# --- subscribing -----------------------------------------------------------------------------


def test_sync_and_async_handlers_see_everything_in_order() -> None:
    async def body() -> None:
        _, alice, bob = pair()
        sync_got, async_got = Collector(), Collector()

        async def slow(msg: Ready) -> None:
            await asyncio.sleep(0)  # yields between messages: order must still hold
            async_got(msg)

        bob.subscribe(READY, sync_got)
        bob.subscribe(READY, slow)
        for i in range(50):
            alice.publish(READY, ready(i))
        assert [r.round for r in await sync_got.until(50)] == list(range(50))
        assert [r.round for r in await async_got.until(50)] == list(range(50))

    run(body())


def test_awaitables_from_plain_handlers_finish_in_order() -> None:
    # A plain function may return an awaitable: it finishes before the next message starts.
    async def body() -> None:
        _, alice, bob = pair()
        got, busy = Collector(), [0]

        async def work(msg: Ready) -> None:
            busy[0] += 1
            assert busy[0] == 1, "two handlers at once"
            await asyncio.sleep(0.001 if msg.round % 2 else 0)
            busy[0] -= 1
            got(msg)

        bob.subscribe(READY, lambda msg: work(msg))
        for i in range(30):
            alice.publish(READY, ready(i))
        await got.until(15)
        for i in range(30, 40):  # arrive while a task is delivering: it takes them on
            alice.publish(READY, ready(i))
        assert [r.round for r in await got.until(40)] == list(range(40))
        alice.publish(READY, ready(40))  # and back to the callbacks
        assert [r.round for r in await got.until(41)][-1] == 40

    run(body())


def test_a_handler_can_close_its_own_subscription() -> None:
    async def body() -> None:
        _, alice, bob = pair()
        got = Collector()

        def once(msg: Ready) -> None:
            got(msg)
            sub.close()

        sub = bob.subscribe(READY, once)
        for i in range(5):
            alice.publish(READY, ready(i))
        await settle(alice)
        assert [r.round for r in got.items] == [0]

    run(body())


def test_a_burst_wakes_the_loop_once() -> None:
    # Counted on both ways of scheduling a wake-up: the memory transport puts on the loop's own
    # thread, where the inbox uses call_soon (zenoh's thread would use call_soon_threadsafe).
    async def body() -> None:
        _, alice, bob = pair()
        got = Collector()
        bob.subscribe(READY, got)
        loop = asyncio.get_running_loop()
        wakes = 0
        originals = loop.call_soon, loop.call_soon_threadsafe

        def counting(original: Callable[..., asyncio.Handle]) -> Callable[..., asyncio.Handle]:
            def schedule(callback: Callable[[*Ts], object], *args: *Ts,
                         context: Context | None = None) -> asyncio.Handle:
                nonlocal wakes
                wakes += getattr(callback, "__name__", "") == "_wake"
                return original(callback, *args, context=context)
            return schedule

        loop.call_soon = counting(originals[0])  # type: ignore[method-assign, assignment]
        loop.call_soon_threadsafe = counting(originals[1])  # type: ignore[method-assign, assignment]
        try:
            for i in range(100):
                alice.publish(READY, ready(i))
            await got.until(100)
        finally:
            loop.call_soon, loop.call_soon_threadsafe = originals  # type: ignore[method-assign]
        assert wakes == 1

    run(body())


def test_delivery_from_a_foreign_thread() -> None:
    async def body() -> None:
        net, _, bob = pair()
        got = Collector()
        bob.subscribe(READY, got)
        sender = net.transport()
        payloads = [encode(ready(i)) for i in range(200)]

        def produce() -> None:
            for payload in payloads:
                sender.put(READY.key(RUN), payload)

        thread = threading.Thread(target=produce)
        thread.start()
        received = await got.until(200)
        thread.join()
        assert [r.round for r in received] == list(range(200))
        assert bob.statistics().topics[READY.pattern(RUN)].received == 200

    run(body())


def test_invalid_payloads_are_counted_and_skipped(caplog: pytest.LogCaptureFixture) -> None:
    async def body() -> None:
        net, _, bob = pair()
        got = Collector()
        bob.subscribe(READY, got)
        raw = net.transport()
        key = READY.key(RUN)
        garbage = [
            b"\x00\xffnot json",
            encode(Command(term=1, round=0, assignments=[])),
            b'{"term": 1, "round": 0, "robot": "r", "header": {"sim_time": NaN}}',
            b'{"term": 1, "round": 0, "robot": "r", "header": {"wall_time": 1e999}}',
        ]
        for payload in garbage:
            raw.put(key, payload)
        raw.put(key, encode(ready(7)))
        assert [r.round for r in await got.until(1)] == [7]
        stats = bob.statistics().topics[READY.pattern(RUN)]
        assert (stats.received, stats.invalid, stats.dropped) == (5, 4, 0)

    with caplog.at_level(logging.WARNING, logger="protocol.bus.bus"):
        run(body())
    # A flood of garbage within a second makes one log line, not one per payload.
    complaints = [r for r in caplog.records if "invalid payload" in r.getMessage()]
    assert len(complaints) == 1
    assert "invalid Ready" in complaints[0].getMessage()


def test_full_inbox_drops_the_oldest_and_counts() -> None:
    async def body() -> None:
        _, alice, bob = pair()
        got = Collector()
        bob.subscribe(READY, got, capacity=10)
        for i in range(25):  # all before the loop turns: the inbox overflows
            alice.publish(READY, ready(i))
        await got.until(10)
        await settle(bob)
        assert [r.round for r in got.items] == list(range(15, 25))
        stats = bob.statistics().topics[READY.pattern(RUN)]
        assert (stats.received, stats.dropped) == (25, 15)

    run(body())


@pytest.mark.parametrize("kind", ["plain", "async"])
def test_handler_failure_is_reported(kind: str) -> None:
    async def body() -> None:
        net = MemoryNetwork()
        failures: list[BaseException] = []
        failed = asyncio.Event()

        def on_error(exc: BaseException) -> None:
            failures.append(exc)
            failed.set()

        alice = Bus(net.transport(), RUN, "alice")
        bob = Bus(net.transport(), RUN, "bob", on_error=on_error)

        def broken(msg: Ready) -> None:
            raise RuntimeError(f"cannot handle round {msg.round}")

        async def broken_async(msg: Ready) -> None:
            broken(msg)

        bob.subscribe(READY, broken if kind == "plain" else broken_async)
        alice.publish(READY, ready(3))
        alice.publish(READY, ready(4))
        await failed.wait()
        await settle(alice)
        alice.publish(READY, ready(5))
        await settle(alice)
        assert [str(exc) for exc in failures] == ["cannot handle round 3"]  # then no more

    run(body())


def test_subscribe_raw_sees_keys_and_bytes() -> None:
    async def body() -> None:
        _, alice, bob = pair()
        relative, absolute = Collector(), Collector()
        bob.subscribe_raw("team/**", lambda key, payload: relative((key, payload)))
        bob.subscribe_raw(f"boxpush/{RUN}/**", lambda key, payload: absolute((key, payload)))
        sent = alice.publish(READY, ready(1))
        alice.publish_raw(COMMAND.key(RUN), b"opaque")
        expected = [(READY.key(RUN), encode(sent)), (COMMAND.key(RUN), b"opaque")]
        assert await relative.until(2) == expected
        assert await absolute.until(2) == expected
        assert alice.statistics().topics[COMMAND.key(RUN)].sent == 1

    run(body())


def test_raw_batches_come_a_burst_per_call_in_order_with_drops_counted() -> None:
    async def body() -> None:
        net, alice, bob = pair()
        failures: list[BaseException] = []
        carol = Bus(net.transport(), RUN, "carol", on_error=failures.append)
        bursts: list[list[tuple[str, bytes]]] = []
        got = Collector()

        def on_burst(samples: list[tuple[str, bytes]]) -> None:
            bursts.append(samples)
            for sample in samples:
                got(sample)

        carol.subscribe_raw_batches("team/**", on_burst, capacity=30)
        sent = [alice.publish(READY, ready(i)) for i in range(40)]  # one burst, overflowing
        await got.until(30)
        second = alice.publish(READY, ready(40))
        await got.until(31)
        assert bursts[0] == [(READY.key(RUN), encode(m)) for m in sent[10:]]  # the oldest dropped
        assert bursts[1:] == [[(READY.key(RUN), encode(second))]]
        stats = carol.statistics().topics[f"boxpush/{RUN}/team/**"]
        assert (stats.received, stats.dropped) == (41, 10)
        assert failures == []
        del bob

    run(body())


def test_a_failing_batch_handler_is_reported_and_hears_no_more() -> None:
    async def body() -> None:
        net = MemoryNetwork()
        failed = asyncio.Event()
        failures: list[BaseException] = []

        def on_error(exc: BaseException) -> None:
            failures.append(exc)
            failed.set()

        alice = Bus(net.transport(), RUN, "alice")
        bob = Bus(net.transport(), RUN, "bob", on_error=on_error)
        calls: list[int] = []

        def broken(samples: list[tuple[str, bytes]]) -> None:
            calls.append(len(samples))
            raise RuntimeError("disk full")

        bob.subscribe_raw_batches("**", broken)
        alice.publish(READY, ready(1))
        await failed.wait()
        alice.publish(READY, ready(2))
        await settle(alice)
        assert calls == [1] and [str(e) for e in failures] == ["disk full"]

    run(body())


def test_other_runs_are_not_heard() -> None:
    async def body() -> None:
        net, _, bob = pair()
        got = Collector()
        bob.subscribe(READY, got)
        Bus(net.transport(), "other", "eve").publish(READY, ready(0))
        await settle(bob)
        assert got.items == []

    run(body())


# --- liveliness ------------------------------------------------------------------------------


def test_watch_alive_reports_history_and_changes() -> None:
    async def body() -> None:
        net, alice, bob = pair()
        early = alice.declare_alive()
        events = Collector()
        bob.watch_alive(lambda agent, alive: events((agent, alive)))
        assert await events.until(1) == [("alice", True)]
        carol = Bus(net.transport(), RUN, "carol")
        carol.declare_alive()
        early.undeclare()
        carol.close()
        assert await events.until(4) == [
            ("alice", True), ("carol", True), ("alice", False), ("carol", False),
        ]

    run(body())


# --- bookkeeping -----------------------------------------------------------------------------


def test_statistics_are_an_immutable_snapshot() -> None:
    async def body() -> None:
        _, alice, _ = pair()
        alice.publish(READY, ready(0))
        snapshot = alice.statistics()
        alice.publish(READY, ready(1))
        assert isinstance(snapshot, BusStatistics)
        assert snapshot.topics[READY.key(RUN)].sent == 1
        assert alice.statistics().topics[READY.key(RUN)].sent == 2
        with pytest.raises(dataclasses.FrozenInstanceError):
            snapshot.topics[READY.key(RUN)].sent = 5  # type: ignore[misc]

    run(body())


def test_statistics_total_adds_up() -> None:
    stats = BusStatistics({
        "a": TopicStatistics(sent=1, received=2, invalid=3, dropped=4),
        "b": TopicStatistics(sent=10, received=20, invalid=30, dropped=40),
    })
    assert stats.total() == TopicStatistics(sent=11, received=22, invalid=33, dropped=44)
    assert BusStatistics({}).total() == TopicStatistics()


def test_close_is_idempotent_and_stops_delivery() -> None:
    async def body() -> None:
        net, alice, bob = pair()
        got = Collector()
        sub = bob.subscribe(READY, got)
        sub.close()
        sub.close()
        bob.close()
        bob.close()
        alice.publish(READY, ready(0))
        await settle(alice)
        assert got.items == []
        assert net.subscribers == []

    run(body())


def test_close_releases_the_transport() -> None:
    async def body() -> None:
        net = MemoryNetwork()
        bus = Bus(net.transport(), RUN, "alice")
        bus.subscribe(READY, Collector())
        alive = Collector()
        bus.watch_alive(lambda agent, up: alive((agent, up)))
        bus.declare_alive()
        bus.close()
        assert (net.subscribers, net.watchers, net.tokens) == ([], [], {})

    run(body())


def test_a_closed_subscription_does_not_break_close_of_a_real_transport() -> None:
    # zenoh raises on a second undeclare; Subscription.close must absorb that.
    class Once:
        def __init__(self) -> None:
            self.calls = 0

        def undeclare(self) -> None:
            self.calls += 1
            if self.calls > 1:
                raise RuntimeError("undeclared twice")

    class OnceTransport(MemoryTransport):
        def subscribe(self, keyexpr: str, callback: Callable[[str, bytes], None], *,
                      remote_only: bool = False) -> Once:
            super().subscribe(keyexpr, callback, remote_only=remote_only)
            return Once()

    async def body() -> None:
        bus = Bus(OnceTransport(MemoryNetwork()), RUN, "alice")
        sub = bus.subscribe(READY, Collector())
        sub.close()
        bus.close()

    run(body())



def test_subscribers_in_one_process_share_one_decoded_message() -> None:
    # A container's agents all hear the same payload: it is decoded once (protocol/bus/memo.py)
    # and every subscriber gets that frozen message; a bad payload is still counted by each.
    async def body() -> None:
        net = MemoryNetwork()
        sender = Bus(net.transport(), RUN, "alice")
        inboxes = [Collector() for _ in range(3)]
        buses = [Bus(net.transport(), RUN, f"robot-{k}") for k in range(3)]
        for bus, inbox in zip(buses, inboxes, strict=True):
            bus.subscribe(READY, inbox)
        sender.publish(READY, ready(7))
        got = [(await inbox.until(1))[0] for inbox in inboxes]
        assert got[0].round == 7 and all(msg is got[0] for msg in got)
        sender.publish_raw(READY.key(RUN), b'{"not": "a Ready"}')
        await settle(sender)
        for bus in buses:
            await settle(bus)
            assert bus.statistics().total().invalid == 1

    run(body())


def test_a_bus_alone_in_its_process_remembers_no_decoded_message(
        monkeypatch: pytest.MonkeyPatch) -> None:
    # Remembering pays only when several buses of the process hear one payload; alone, it only
    # kept the last 512 messages alive (the delivery cost twice the decode). Counted from zero
    # here: other tests may leave buses of their own open in this process.
    monkeypatch.setattr(memo, "_buses", 0)

    async def body() -> None:
        net = MemoryNetwork()
        alone = Bus(net.transport(), RUN, "robot-1")
        assert not memo.shared()
        payload = encode(ready(7))
        validate = Ready.__pydantic_validator__.validate_json
        first, second = (memo.decode(Ready, validate, payload) for _ in range(2))
        assert first == second and first is not second
        other = Bus(net.transport(), RUN, "robot-2")  # a container's second agent
        assert memo.shared()
        first, second = (memo.decode(Ready, validate, payload) for _ in range(2))
        assert first is second
        other.close()
        assert not memo.shared()
        assert memo.decode(Ready, validate, payload) is not first  # and it forgot
        alone.close()

    run(body())


def test_a_polled_subscription_never_wakes_the_loop_but_is_emptied_on_its_timer() -> None:
    # Heartbeats can wait a tenth of a second: zenoh's thread only queues them, and the loop
    # reads the queue on a timer, in order, each message decoded and counted as usual.
    async def body() -> None:
        _net, alice, bob = pair()
        later, soon = Collector(), Collector()
        bob.subscribe(READY, later, poll=3600.0)
        bob.subscribe(COMMAND, soon, poll=0.01)
        for k in range(3):
            alice.publish(READY, ready(k))
            alice.publish(COMMAND, Command(term=1, round=k, assignments=[]))
        got = await soon.until(3)
        await settle(bob)  # a woken subscription's round trip: the polled one was not woken
        assert [c.round for c in got] == [0, 1, 2]
        assert later.items == []
        assert bob.statistics().topics[READY.pattern(RUN)].received == 3

    run(body())


def test_a_polled_subscriptions_timer_sits_on_the_grid_of_its_period() -> None:
    # So that it shares the wake-up of the agent's other timers of that period (a robot's
    # heartbeat poll and its wall-clock checks, both every 0.1 s): each deadline asked for is
    # a point of the grid, not merely a period after the last firing.
    async def body() -> list[tuple[float, float]]:
        _net, alice, bob = pair()
        asked = record_call_at(asyncio.get_running_loop())
        polled = Collector()
        bob.subscribe(COMMAND, polled, poll=0.005)
        for k in range(2):
            alice.publish(COMMAND, Command(term=1, round=k, assignments=[]))
        await polled.until(2)
        return asked

    assert_on_grid(run(body()), 0.005)  # the first poll, and one more per firing


def test_draining_a_polled_subscription_delivers_what_waits_at_once_in_order() -> None:
    # The robot reads vision's WorldState when a Sense has woken it anyway, not an hour later.
    async def body() -> tuple[list[int], list[int]]:
        _net, alice, bob = pair()
        polled = Collector()
        sub = bob.subscribe(COMMAND, polled, poll=3600.0)
        for k in range(3):
            alice.publish(COMMAND, Command(term=1, round=k, assignments=[]))
        await settle(bob)
        before = [c.round for c in polled.items]
        sub.drain()
        after = [c.round for c in polled.items]
        sub.close()
        sub.drain()  # a closed subscription has nothing more to deliver, and says nothing
        return before, after

    before, after = run(body())
    assert before == []
    assert after == [0, 1, 2]
