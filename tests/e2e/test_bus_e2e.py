"""The typed bus between real agent processes over a real router on loopback.

Every wait is for an event (a liveliness token coming or going, a message arriving, a process
exiting) with a generous deadline; the only time limit asserted is the 2 s in which an agent that
is up must exit after SIGTERM. The probe agents are in ``probe_agents.py`` beside this file.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import queue
import signal
import subprocess
import threading
import time
from collections.abc import Awaitable, Callable, Iterator
from pathlib import Path
from types import TracebackType
from typing import Any

import pytest
import zenoh

from agents.runtime.process import KINDS
from protocol.bus.bus import Bus
from protocol.bus.transport import Handle, TransportConfig, ZenohTransport
from protocol.codec import decode, encode
from protocol.messages import Assignment, Begin, Command, Heartbeat, Ready
from protocol.topics import BEGIN, COMMAND, HEARTBEAT, READY, alive_key
from tests.support import EVENT_TIMEOUT_S, Processes, wait_for_sample

RUN = "bus-e2e"
PROBES = "tests.e2e.probe_agents"
COMMANDER, ECHO, STUBBORN, FAULTY = (
    f"{PROBES}:{name}" for name in ("Commander", "Echo", "Stubborn", "Faulty"))
#: SIGTERM → exit: a guard against a hang, not a speed limit (this machine is shared; how fast
#: agents stop is not something a test may time).
EXIT_WITHIN_S = EVENT_TIMEOUT_S
#: How long one attempt of a handshake waits before it sends again.
RETRY_S = 1.0


class TokenWatch:
    """Watches one liveliness key through the router, history first."""

    def __init__(self, session: zenoh.Session, key: str) -> None:
        self.key = key
        self.events: list[bool] = []
        self._changed = threading.Condition()
        # ``Handle``: zenoh's stubs leave ``undeclare`` unannotated; the protocol types the call.
        self._sub: Handle = session.liveliness().declare_subscriber(
            key, self._on_sample, history=True)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        with self._changed:
            self.events.append(sample.kind == zenoh.SampleKind.PUT)
            self._changed.notify_all()

    def wait(self, present: bool, timeout: float = EVENT_TIMEOUT_S) -> None:
        """Return once the token is (``present``) or is no longer there."""
        with self._changed:
            if not self._changed.wait_for(lambda: self.events[-1:] == [present], timeout):
                state = "appear" if present else "vanish"
                raise TimeoutError(f"token {self.key} did not {state} within {timeout} s")

    def __enter__(self) -> TokenWatch:
        return self

    def __exit__(self, *exc: type[BaseException] | BaseException | TracebackType | None) -> None:
        self._sub.undeclare()


@pytest.fixture
def watch(zenoh_session: zenoh.Session) -> Iterator[Callable[[str], TokenWatch]]:
    """Make :class:`TokenWatch`es of agent ids on the test's session; undeclared at teardown."""
    watches: list[TokenWatch] = []

    def make(agent_id: str) -> TokenWatch:
        watches.append(TokenWatch(zenoh_session, alive_key(RUN, agent_id)))
        return watches[-1]

    yield make
    for w in watches:
        w.__exit__(None, None, None)


def start(processes: Processes, watch: Callable[[str], TokenWatch], kind: str, agent_id: str,
          *args: str) -> tuple[subprocess.Popen[bytes], TokenWatch]:
    """Start an agent and return once its token is there (setup done, ready for traffic)."""
    token = watch(agent_id)
    proc = processes.agent(kind, run=RUN, agent_id=agent_id, args=args)
    try:
        token.wait(present=True)
    except TimeoutError:
        pytest.fail(f"{agent_id} never came up; exit {proc.poll()}; log:\n"
                    f"{processes.log(agent_id)}")
    return proc, token


def group_is_gone(proc: subprocess.Popen[bytes]) -> bool:
    """True when no process is left in the agent's process group (it leads its own)."""
    try:
        os.killpg(proc.pid, 0)
    except ProcessLookupError:
        return True
    return False


# --- typed traffic between processes -----------------------------------------------------


class Inbox:
    """Messages a test-side bus handler received, waitable by predicate."""

    def __init__(self) -> None:
        self.items: list[Any] = []
        self._changed = asyncio.Event()

    def __call__(self, msg: Any) -> None:
        self.items.append(msg)
        self._changed.set()

    async def until(self, done: Callable[[list[Any]], bool]) -> None:
        """Wait until ``done(items)`` (the caller bounds the wait)."""
        while not done(self.items):
            self._changed.clear()
            await self._changed.wait()


async def handshake(send: Callable[[], object], answered: Callable[[], Awaitable[None]]) -> None:
    """Send until the first answer arrives: the agents' publishers may not have learned of
    the newest subscriber yet, and a first message can go nowhere."""
    deadline = time.monotonic() + EVENT_TIMEOUT_S
    while time.monotonic() < deadline:
        send()
        with contextlib.suppress(TimeoutError):
            async with asyncio.timeout(RETRY_S):
                await answered()
                return
    raise TimeoutError("no answer to the handshake")


def test_typed_messages_round_trip_between_agents(
    processes: Processes, watch: Callable[[str], TokenWatch], router_endpoint: str
) -> None:
    start(processes, watch, COMMANDER, "commander")
    start(processes, watch, ECHO, "echo")
    rounds = list(range(1, 21))

    async def scenario() -> tuple[list[Command], list[Begin], float, float]:
        transport = await asyncio.to_thread(
            ZenohTransport, TransportConfig(connect=(router_endpoint,)))
        bus = Bus(transport, RUN, "tester")
        commands, begins = Inbox(), Inbox()
        try:
            bus.subscribe(COMMAND, commands)
            bus.subscribe(BEGIN, begins)
            await handshake(lambda: bus.publish(READY, Ready(term=1, round=0, robot="robot-1")),
                            lambda: begins.until(lambda b: len(b) > 0))
            before = time.time()
            for n in rounds:
                bus.publish(READY, Ready(term=2, round=n, robot=f"robot-{n}"))
            for inbox in (commands, begins):  # two streams: either may be complete first
                try:
                    async with asyncio.timeout(EVENT_TIMEOUT_S):
                        await inbox.until(
                            lambda ms: [m.round for m in ms if m.term == 2] == rounds)
                except TimeoutError:
                    pytest.fail(f"received only {[(m.term, m.round) for m in inbox.items]}")
            return commands.items, begins.items, before, time.time()
        finally:
            bus.close()

    all_commands, all_begins, before, after = asyncio.run(scenario())
    commands = [c for c in all_commands if c.term == 2]
    begins = [b for b in all_begins if b.term == 2]
    assert [c.round for c in commands] == rounds
    for c in commands:
        assert c.header.sender == "commander"
        assert c.header.sim_time == float(c.round)
        assert before <= c.header.wall_time <= after
        assert c.assignments == [Assignment(robot=f"robot-{c.round}", theta=0.25 * c.round,
                                            beta=0.5)]
    for b in begins:
        assert b.header.sender == "echo"
        assert b.header.sim_time == float(b.round)  # carried over from the command
        assert before <= b.header.wall_time <= after
    for stream in (all_commands, all_begins):
        seqs = [m.header.seq for m in stream]
        assert seqs == sorted(set(seqs)) and seqs[0] >= 1, seqs  # strictly increasing


# --- invalid payloads --------------------------------------------------------------------


INVALID_COMMANDS = [
    b"\x00\xff not json at all",
    encode(Ready(term=1, round=1, robot="robot-1")),  # valid JSON, wrong schema
    b'{"term": 1, "round": 1, "assignments": [], "duration": NaN}',
    b'{"term": 1, "round": 1, "assignments": [{"robot": "r", "theta": 1e999, "beta": 0.5}]}',
]


def test_invalid_payloads_are_counted_and_the_agent_goes_on(
    processes: Processes, watch: Callable[[str], TokenWatch], zenoh_session: zenoh.Session
) -> None:
    proc, _ = start(processes, watch, ECHO, "echo")
    begins: queue.Queue[Begin] = queue.Queue()
    replies: Handle = zenoh_session.declare_subscriber(  # typed undeclare, as in TokenWatch
        BEGIN.key(RUN), lambda s: begins.put(decode(Begin, s.payload.to_bytes())))
    publisher = zenoh_session.declare_publisher(
        COMMAND.key(RUN), congestion_control=zenoh.CongestionControl.BLOCK)
    try:
        def command(n: int) -> bytes:
            return encode(Command(term=1, round=n, assignments=[]))

        deadline = time.monotonic() + EVENT_TIMEOUT_S
        while not answered(begins, 0, RETRY_S):  # handshake: the raw session is new
            assert time.monotonic() < deadline, "echo never answered"
            publisher.put(command(0))
        for payload in INVALID_COMMANDS:
            publisher.put(payload)
        publisher.put(command(1))
        assert answered(begins, 1, EVENT_TIMEOUT_S), "echo stopped answering"
        beat = decode(Heartbeat, wait_for_sample(
            zenoh_session, HEARTBEAT.key(RUN, "echo"),
            lambda p: _info(p).get("invalid", 0) >= len(INVALID_COMMANDS)))
        assert beat.info["invalid"] == len(INVALID_COMMANDS)
        assert proc.poll() is None
    finally:
        publisher.undeclare()  # type: ignore[no-untyped-call]  # zenoh's stub: unannotated
        replies.undeclare()
    assert "dropped invalid payload" in processes.log("echo")


def answered(begins: queue.Queue[Begin], round_: int, timeout: float) -> bool:
    """Wait for the ``Begin`` of ``round_`` (skipping others); False after ``timeout``."""
    deadline = time.monotonic() + timeout
    while (left := deadline - time.monotonic()) > 0:
        try:
            if begins.get(timeout=left).round == round_:
                return True
        except queue.Empty:
            return False
    return False


def _info(payload: bytes) -> dict[str, Any]:
    return dict(decode(Heartbeat, payload).info)


# --- stopping ----------------------------------------------------------------------------


#: Every kind the process entry knows, and the probes. Registered kinds start with defaults.
KINDS_TO_STOP = [
    *sorted(KINDS), COMMANDER, ECHO, STUBBORN,
]


@pytest.mark.parametrize("kind", KINDS_TO_STOP)
def test_sigterm_exits_0_and_cleanly(
    kind: str, processes: Processes, watch: Callable[[str], TokenWatch], tmp_path: Path
) -> None:
    agent_id = kind.rsplit(":", 1)[-1].lower()
    out = tmp_path / f"{agent_id}.out"
    proc, token = start(processes, watch, kind, agent_id, "--out", str(out))
    proc.send_signal(signal.SIGTERM)
    try:
        code = proc.wait(timeout=EXIT_WITHIN_S)
    except subprocess.TimeoutExpired:
        pytest.fail(f"{kind} still running {EXIT_WITHIN_S} s after SIGTERM")
    assert code == 0, processes.log(agent_id)
    token.wait(present=False)
    assert group_is_gone(proc), f"{kind} left a process behind"
    if kind == STUBBORN:  # the runtime ended run() before teardown began
        assert json.loads(out.read_text()) == {"run_ended_first": True}


def test_a_second_sigterm_does_not_break_the_shutdown(
    processes: Processes, watch: Callable[[str], TokenWatch]
) -> None:
    proc, token = start(processes, watch, ECHO, "echo")
    proc.send_signal(signal.SIGTERM)
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=EXIT_WITHIN_S) == 0, processes.log("echo")
    token.wait(present=False)
    assert "Traceback" not in processes.log("echo")


@pytest.mark.parametrize("kind", ["idle", ECHO])
def test_sigkill_makes_the_token_vanish(
    kind: str, processes: Processes, watch: Callable[[str], TokenWatch]
) -> None:
    agent_id = kind.rsplit(":", 1)[-1].lower()
    proc, token = start(processes, watch, kind, agent_id)
    proc.send_signal(signal.SIGKILL)
    token.wait(present=False)
    assert proc.wait(timeout=EVENT_TIMEOUT_S) == -signal.SIGKILL


def test_a_failing_heartbeat_fails_the_agent(processes: Processes) -> None:
    # A heartbeat task that died silently would leave a healthy-looking token and no heartbeat.
    proc = processes.agent(FAULTY, run=RUN, agent_id="faulty")
    assert proc.wait(timeout=EVENT_TIMEOUT_S) == 1
    assert "heartbeat_info is broken" in processes.log("faulty")


def test_a_publisher_learns_of_a_subscriber_in_another_process_through_the_router(
        router_endpoint: str) -> None:
    # What the world's camera relies on to draw frames only for someone: the router tells a
    # client session which subscriptions exist, and withdraws them when they go.
    config = TransportConfig(connect=(router_endpoint,))
    publisher, subscriber = ZenohTransport(config), ZenohTransport(config)
    key = f"boxpush/{RUN}/camera"
    # Synchronised on zenoh's own event: a matching listener of the same key in the same
    # session hears the subscription come and go when the publisher's status changes.
    changes: queue.Queue[bool] = queue.Queue()
    witness = publisher.session.declare_publisher(key)
    # ``Handle``: zenoh's stubs leave ``undeclare`` unannotated; the protocol types the call.
    listener: Handle = witness.declare_matching_listener(
        lambda status: changes.put(status.matching))
    witness_handle: Handle = witness
    try:
        assert not publisher.subscribed(key)
        handle = subscriber.subscribe(f"boxpush/{RUN}/**", lambda k, p: None)
        assert changes.get(timeout=EVENT_TIMEOUT_S) is True
        assert publisher.subscribed(key)
        handle.undeclare()
        assert changes.get(timeout=EVENT_TIMEOUT_S) is False
        assert not publisher.subscribed(key)
    finally:
        listener.undeclare()
        witness_handle.undeclare()
        subscriber.close()
        publisher.close()
