"""An agent's last words (published in its teardown) leave for the network before its session
closes: closing a zenoh session discards what is still queued."""

from __future__ import annotations

import asyncio

from agents.runtime.agent import Agent, AgentOptions, live
from protocol import messages as m
from protocol import topics as t
from protocol.bus.transport import DataCallback, Handle, LivelinessCallback, MemoryNetwork


class Recording:
    """A memory transport that writes down what it is asked to do, in order."""

    def __init__(self) -> None:
        self._inner = MemoryNetwork().transport()
        self.calls: list[str] = []

    def put(self, key: str, payload: bytes, *, droppable: bool = False,
            express: bool = False) -> None:
        self.calls.append(f"put {key.rsplit('/', 2)[-2]}/{key.rsplit('/', 1)[-1]}")
        self._inner.put(key, payload, droppable=droppable, express=express)

    def subscribe(self, keyexpr: str, callback: DataCallback, *,
                  remote_only: bool = False) -> Handle:
        return self._inner.subscribe(keyexpr, callback, remote_only=remote_only)

    def subscribed(self, key: str) -> bool:
        return self._inner.subscribed(key)

    def declare_token(self, key: str) -> Handle:
        return self._inner.declare_token(key)

    def watch_liveliness(self, keyexpr: str, callback: LivelinessCallback) -> Handle:
        return self._inner.watch_liveliness(keyexpr, callback)

    def flush(self) -> None:
        self.calls.append("flush")

    def close(self) -> None:
        self.calls.append("close")
        self._inner.close()


class Parting(Agent):
    """Runs no time at all, and says goodbye in its teardown (as the learner does)."""

    kind = "parting"

    async def run(self) -> None:
        return None

    async def teardown(self) -> None:
        self.bus.publish(t.GOAL, m.Goal(goal=m.GoalPose(x=1.0, y=2.0)))


def test_the_session_is_flushed_after_teardown_and_before_it_closes() -> None:
    transport = Recording()

    async def main() -> int:
        failure: asyncio.Future[BaseException] = asyncio.get_running_loop().create_future()
        return await live(Parting(AgentOptions(kind="parting", id="parting")), failure,
                          transport)

    assert asyncio.run(main()) == 0
    goodbye = transport.calls.index("put world/goal")
    assert transport.calls[goodbye + 1:] == ["flush", "close"]
