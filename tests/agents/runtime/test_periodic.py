"""The one periodic loop: acts at once and on every tick, stops on its event without acting
again, ends its wait when stopped, runs until cancelled without one, and lets a failure out."""

from __future__ import annotations

import asyncio
from collections.abc import Coroutine
from typing import Any

import pytest

from agents.runtime.periodic import every
from tests.support import assert_on_grid, record_call_at

DEADLINE_S = 60.0  # a hang guard only: every test finishes on an event long before it


def run(coro: Coroutine[Any, Any, Any]) -> Any:
    async def guarded() -> Any:
        return await asyncio.wait_for(coro, DEADLINE_S)
    return asyncio.run(guarded())


def test_acts_until_its_stop_is_set_and_not_after() -> None:
    calls: list[int] = []

    async def main() -> None:
        stop = asyncio.Event()

        def act() -> None:
            calls.append(len(calls))
            if len(calls) == 3:
                stop.set()

        await every(0.001, act, stop)

    run(main())
    assert calls == [0, 1, 2]


def test_a_stop_ends_the_wait_at_once() -> None:
    async def main() -> int:
        stop, acted, calls = asyncio.Event(), asyncio.Event(), [0]

        def act() -> None:
            calls[0] += 1
            acted.set()

        loop = asyncio.create_task(every(3600.0, act, stop))  # an hour: only the stop ends it
        await acted.wait()
        stop.set()
        await loop
        return calls[0]

    assert run(main()) == 1


def test_without_a_stop_it_runs_until_cancelled() -> None:
    async def main() -> int:
        third, calls = asyncio.Event(), [0]

        def act() -> None:
            calls[0] += 1
            if calls[0] == 3:
                third.set()

        loop = asyncio.create_task(every(0.001, act))
        await third.wait()
        loop.cancel()
        with pytest.raises(asyncio.CancelledError):
            await loop
        return calls[0]

    assert run(main()) >= 3


def test_a_failing_action_ends_the_loop_with_its_error() -> None:
    def act() -> None:
        raise RuntimeError("timer broke")

    with pytest.raises(RuntimeError, match="timer broke"):
        run(every(0.001, act, asyncio.Event()))


def test_its_ticks_are_set_on_the_grid_so_equal_periods_share_a_wake_up() -> None:
    """Each wait is a ``call_at`` of a point of the period's grid, not a period after the last
    firing: so any two timers of one period, started whenever, ask for the same deadlines."""
    async def main() -> list[tuple[float, float]]:
        asked = record_call_at(asyncio.get_running_loop())
        stop, calls = asyncio.Event(), [0]

        def act() -> None:
            calls[0] += 1
            if calls[0] == 4:
                stop.set()

        await every(0.002, act, stop)
        return asked

    asked = run(main())
    assert len(asked) == 3  # a wait after each of the first three actions
    assert_on_grid(asked, 0.002)
