"""Wall-clock timers on a shared grid, so that a process's periodic work shares its wake-ups.

On the project's VM a wake-up from ``epoll`` costs a process about 200 µs of CPU however little
it then does (a timer that does nothing, 100 times a second, costs 2% of a core), and a robot
alone with nothing to do spent 17 ms a wall second on its three timers (the wall-clock checks
and the heartbeat poll at 10 Hz, the heartbeat) apart from what it received. Those timers were
each set ``period`` after their last firing, so they drifted apart and each woke the process on
its own. Timers set on a grid instead (the multiples of their period on the loop's monotonic
clock) fire together when their periods are equal or multiples: a robot's two 10 Hz timers then
wake it ten times a second, not twenty. This is what the kernel's ``round_jiffies`` does for
its own timers.

Every process's loop reads the same monotonic clock, so the grid is shared across processes,
too: the agents of a run send their heartbeats in the same few milliseconds, and the router
passes several in one batch to each receiver, which wakes once for them. RTCP (RFC 3550 §6.3)
randomises its report times to avoid exactly that synchrony, on networks where bursts cost
queueing; on a loopback or a LAN a burst of 28 heartbeats (about 9 KB) costs less than 28
separate wake-ups in every receiver.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable

__all__ = ["call_on_grid", "next_on_grid"]


def next_on_grid(now: float, period: float) -> float:
    """The time of the next tick of a timer of ``period`` on the grid, seen at ``now``.

    That is the grid point after the one nearest ``now``: between half a period and one and a
    half periods away. A timer that fires a little early or late (a loop's clock has
    millisecond resolution) so moves on to the next point instead of firing twice at one, and
    a timer started between two points waits at least half a period.
    """
    if not period > 0.0:
        raise ValueError(f"a timer's period must be > 0, got {period!r}")
    return (round(now / period) + 1) * period


def call_on_grid(loop: asyncio.AbstractEventLoop, period: float,
                 callback: Callable[[], object]) -> asyncio.TimerHandle:
    """``loop.call_at`` the next grid point of ``period`` (see :func:`next_on_grid`)."""
    return loop.call_at(next_on_grid(loop.time(), period), callback)
