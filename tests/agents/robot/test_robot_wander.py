"""Wandering: every Sense gets exactly one reply of its tick; turning away from walls and bumps;
the same seed gives the same moves."""

from __future__ import annotations

import asyncio
import itertools
import math

import numpy as np
import pytest

from agents.robot.params import BehaviourParams, RobotParams
from agents.robot.wander import WALL_AWAY, Wander
from protocol import messages as m
from tests.agents.robot.robot_harness import Bench, speed


def sense(**fields: object) -> m.Sense:
    """A Sense at (100, 100) with ``fields``."""
    return m.Sense(robot="robot-1", tick=1, odometry=m.Pose(x=100.0, y=100.0), **fields)


def unit(v: tuple[float, float]) -> tuple[float, float]:
    n = math.hypot(*v)
    return v[0] / n, v[1] / n


def test_every_sense_is_answered_exactly_once_with_its_tick() -> None:
    async def body() -> None:
        bench = await Bench().start()
        for _ in range(40):
            reply = await bench.sense()  # asserts the tick matches
            assert isinstance(reply, m.Drive) and speed(reply) > 0.0
        assert bench.replies.empty(), "a Sense was answered more than once"
        assert bench.agent.state == "wander"
        bench.close()

    asyncio.run(body())


def test_wander_is_deterministic_given_the_seed() -> None:
    async def moves(seed: int) -> list[tuple[float, float]]:
        bench = await Bench(seed=seed).start()
        out = []
        for i in range(60):
            reply = await bench.sense(x=100.0 + i, walls={"left": 15.0} if i % 7 == 0 else {})
            assert isinstance(reply, m.Drive)
            out.append((reply.vx, reply.vy))
        bench.close()
        return out

    assert asyncio.run(moves(3)) == asyncio.run(moves(3))
    assert asyncio.run(moves(3)) != asyncio.run(moves(4))


@pytest.mark.parametrize("wall", ["left", "right", "bottom", "top", "west", "north"])
@pytest.mark.parametrize("seed", range(8))
def test_turns_away_from_a_wall(wall: str, seed: int) -> None:
    w = Wander(np.random.default_rng(seed), RobotParams(), BehaviourParams())
    w.velocity(sense(), 0.0)
    v = w.velocity(sense(walls={wall: 12.0}), 0.1)  # 4 units of gap: inside the 10 margin
    away = WALL_AWAY[wall]
    assert unit(v)[0] * away[0] + unit(v)[1] * away[1] > 0.3


@pytest.mark.parametrize("seed", range(8))
def test_bump_turns_the_robot_around(seed: int) -> None:
    w = Wander(np.random.default_rng(seed), RobotParams(), BehaviourParams())
    before = unit(w.velocity(sense(), 0.0))
    after = unit(w.velocity(sense(bumped=True), 0.1))
    assert before[0] * after[0] + before[1] * after[1] < -0.4


@pytest.mark.parametrize("seed", range(8))
def test_turns_away_from_robots_and_obstacles(seed: int) -> None:
    w = Wander(np.random.default_rng(seed), RobotParams(), BehaviourParams())
    w.velocity(sense(), 0.0)
    near_robot = sense(robots=[m.SensedRobot(id="robot-2", x=120.0, y=100.0)])  # 4 units gap
    v = unit(w.velocity(near_robot, 0.1))
    assert v[0] < -0.3
    block = m.Obstacle(x=100.0, y=125.0, width=40.0, height=20.0)  # its face 15 units above
    v = unit(w.velocity(sense(obstacles=[block]), 0.2))
    assert v[1] < -0.3


def test_legs_last_a_random_sim_duration() -> None:
    params = BehaviourParams(leg_min=1.0, leg_max=1.0)
    w = Wander(np.random.default_rng(0), RobotParams(), params)
    headings = []
    for i in range(31):
        w.velocity(sense(), i * 0.1)
        headings.append(w.heading)
    changes = sum(1 for a, b in itertools.pairwise(headings) if a != b)
    assert changes == 3  # at t = 1.0, 2.0 and 3.0: sim time, not calls, sets the legs
