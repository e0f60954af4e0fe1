"""benchmarks.world reads its rate from enough of the world's heartbeats, however fast it runs."""

from __future__ import annotations

import pytest

from benchmarks.world import MIN_WALL_S, WARMUP_S, Marks


def beat(marks: Marks, wall: float, sim: float, running: bool = True) -> bool:
    return marks.add(wall, sim, {"tick": int(sim * 10)}, running, sim_seconds=30.0)


def test_a_fast_world_is_measured_over_the_shortest_wall_stretch_not_one_beat() -> None:
    # 300 sim s per wall s: 30 sim s pass between two 5 Hz heartbeats (60 sim s apart).
    marks = Marks([])
    assert not beat(marks, 0.0, WARMUP_S)
    assert not beat(marks, 0.2, WARMUP_S + 60.0)  # past the sim seconds, not the wall stretch
    wall, done = 0.2, False
    while not done:
        wall += 0.2
        done = beat(marks, wall, WARMUP_S + 300.0 * wall)
    assert wall >= MIN_WALL_S
    assert marks.rate() == pytest.approx(300.0)


def test_a_world_that_reaches_its_time_limit_ends_the_measurement_with_what_ran() -> None:
    marks = Marks([])
    beat(marks, 0.0, WARMUP_S)
    beat(marks, 0.2, WARMUP_S + 50.0)
    assert beat(marks, 0.4, 300.0, running=False)
    assert marks.rate() == pytest.approx(250.0)


def test_one_heartbeat_after_the_warm_up_is_no_rate_and_says_why() -> None:
    marks = Marks([])
    beat(marks, 0.0, 0.5)  # still warming up
    beat(marks, 0.2, WARMUP_S + 1.0)
    with pytest.raises(RuntimeError, match="too few"):
        marks.rate()


def test_a_stop_before_the_warm_up_ends_nothing() -> None:
    assert not beat(Marks([]), 0.0, 0.5, running=False)
