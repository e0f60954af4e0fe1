"""The runtime's one "every N seconds until stopped" loop (heartbeats, wall-clock timers,
flushes, the status line all turn on it).

Its ticks sit on the grid of :mod:`protocol.wakeups`, so that a process's timers of equal
periods share a wake-up, and each wait is one future and one timer handle: ``asyncio.wait_for``
on the stop event, as before, made a task per tick and cost twice a bare timer's CPU.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import Callable

from protocol.wakeups import call_on_grid

__all__ = ["every"]


async def every(period: float, action: Callable[[], object],
                stop: asyncio.Event | None = None) -> None:
    """Call ``action`` now, then on every tick of a ``period`` (wall seconds) grid, until
    ``stop`` is set.

    A set ``stop`` ends the wait at once (not at the next tick) and ``action`` is not called
    again; without a ``stop`` the loop runs until its task is cancelled. An exception from
    ``action`` ends the loop and propagates: a timer that fails must not go quiet.
    """
    loop = asyncio.get_running_loop()
    waiting: list[asyncio.Future[None]] = []  # the current tick's wait, for the stop watcher

    def wake(_: object = None) -> None:
        for waiter in waiting:
            if not waiter.done():
                waiter.set_result(None)

    watcher = None if stop is None else asyncio.ensure_future(stop.wait())
    if watcher is not None:
        watcher.add_done_callback(wake)
    try:
        while stop is None or not stop.is_set():
            action()
            if stop is not None and stop.is_set():
                break  # the action stopped it: no wait, no further tick
            waiter: asyncio.Future[None] = loop.create_future()
            waiting[:] = [waiter]
            timer = call_on_grid(loop, period, wake)
            try:
                await waiter  # a timer's period, not synchronisation
            finally:
                timer.cancel()
    finally:
        if watcher is not None:
            watcher.remove_done_callback(wake)
            watcher.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await watcher
