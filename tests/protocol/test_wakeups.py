"""Timers on a shared grid: the next point is between half a period and one and a half away,
a timer firing a hair early or late moves on instead of firing twice, timers of one period
started apart share their deadline, and a period that is not positive is refused."""

from __future__ import annotations

import asyncio
import math

import pytest

from protocol.wakeups import call_on_grid, next_on_grid


@pytest.mark.parametrize("period", [0.1, 0.25, 0.5625, 1.0, 60.0])
@pytest.mark.parametrize("fraction", [0.0, 0.001, 0.3, 0.4999, 0.5, 0.7, 0.999])
def test_the_next_point_is_a_multiple_of_the_period_half_to_one_and_a_half_away(
        period: float, fraction: float) -> None:
    now = 12345.0 * period + fraction * period
    due = next_on_grid(now, period)
    assert math.isclose(due / period, round(due / period), abs_tol=1e-6)
    assert 0.5 * period - 1e-9 <= due - now <= 1.5 * period + 1e-9


@pytest.mark.parametrize("skew", [-0.002, -1e-9, 0.0, 1e-9, 0.002])
def test_a_timer_that_fires_a_hair_off_its_point_moves_on_to_the_next(skew: float) -> None:
    period, point = 0.1, 4711 * 0.1
    assert math.isclose(next_on_grid(point + skew, period), point + period, abs_tol=1e-9)


def test_timers_of_one_period_started_apart_share_their_deadline() -> None:
    async def main() -> tuple[float, float, float]:
        loop = asyncio.get_running_loop()
        first = call_on_grid(loop, 0.1, lambda: None)
        await asyncio.sleep(0)  # a turn of the loop between them
        second = call_on_grid(loop, 0.1, lambda: None)
        slower = call_on_grid(loop, 0.2, lambda: None)
        for handle in (first, second, slower):
            handle.cancel()
        return first.when(), second.when(), slower.when()

    first, second, slower = asyncio.run(main())
    assert first == second
    # A multiple of the period lies on its grid too: the 0.2 s timer's point is a 0.1 s one.
    assert math.isclose(slower / 0.1, round(slower / 0.1), abs_tol=1e-6)


@pytest.mark.parametrize("period", [0.0, -0.1, math.nan])
def test_a_period_that_is_not_positive_is_refused(period: float) -> None:
    with pytest.raises(ValueError, match="period must be > 0"):
        next_on_grid(1.0, period)
