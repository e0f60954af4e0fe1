"""``run_episode``'s waits: the first to end wins, the rest are cancelled, errors propagate."""

from __future__ import annotations

import asyncio

import pytest

from agents.system.episode import first_of


def test_the_first_wait_to_end_wins_and_the_others_are_cancelled() -> None:
    async def scenario() -> tuple[str, bool]:
        go, never = asyncio.Event(), asyncio.Event()
        cancelled = asyncio.Event()

        async def forever() -> None:
            try:
                await never.wait()
            except asyncio.CancelledError:
                cancelled.set()
                raise

        go.set()
        first = await first_of({"go": go.wait, "forever": forever})
        return first, cancelled.is_set()

    assert asyncio.run(scenario()) == ("go", True)


def test_an_error_in_any_wait_propagates() -> None:
    async def broken() -> None:
        raise OSError("the status line could not be written")

    async def scenario() -> str:
        return await first_of({"never": asyncio.Event().wait, "status": broken})

    with pytest.raises(ExceptionGroup) as caught:
        asyncio.run(scenario())
    assert caught.group_contains(OSError, match="status line could not be written")


def test_no_waits_is_an_error() -> None:
    with pytest.raises(ValueError, match="at least one wait"):
        asyncio.run(first_of({}))


class FakeSupervisor:
    """The two things ``world_gone`` asks of a supervisor: the spec's agents, and liveliness
    with ``until`` re-checking on every change (as the real one does on process events)."""

    def __init__(self, kinds: dict[str, str]) -> None:
        from types import SimpleNamespace
        self.spec = SimpleNamespace(agents=[SimpleNamespace(id=i, kind=k)
                                            for i, k in kinds.items()])
        self._alive: set[str] = set()
        self._changed = asyncio.Condition()

    def alive(self, agent: str) -> bool:
        return agent in self._alive

    async def set_alive(self, agent: str, alive: bool) -> None:
        (self._alive.add if alive else self._alive.discard)(agent)
        async with self._changed:
            self._changed.notify_all()

    async def until(self, predicate: object) -> None:
        async with self._changed:
            await self._changed.wait_for(predicate)  # type: ignore[arg-type]


def test_a_host_gives_up_once_the_world_has_been_gone_past_the_grace() -> None:
    from agents.system.episode import world_gone

    async def scenario() -> list[str]:
        sup = FakeSupervisor({"world": "world", "robot-1": "robot"})
        seen: list[str] = []
        watch = asyncio.ensure_future(world_gone(sup, grace=0.05))  # type: ignore[arg-type]
        await asyncio.sleep(0)
        seen.append("not yet up: waits" if not watch.done() else "ended early")
        await sup.set_alive("world", True)
        await sup.set_alive("world", False)  # a cut: gone ...
        await sup.set_alive("world", True)  # ... and back within the grace
        await asyncio.sleep(0)
        seen.append("back in time: waits" if not watch.done() else "ended early")
        await sup.set_alive("world", False)  # gone for good
        await asyncio.wait_for(watch, 5.0)
        seen.append("gone: ended")
        return seen

    assert asyncio.run(scenario()) == ["not yet up: waits", "back in time: waits", "gone: ended"]


def test_a_run_without_a_world_never_gives_up_for_it() -> None:
    from agents.system.episode import world_gone

    async def scenario() -> bool:
        watch = asyncio.ensure_future(world_gone(FakeSupervisor({"a": "idle"}), grace=0.0))  # type: ignore[arg-type]
        for _ in range(20):
            await asyncio.sleep(0)
        done = watch.done()
        watch.cancel()
        return done

    assert asyncio.run(scenario()) is False
