"""Vision's estimate waits in the robot's inbox for the next Sense: read first in that Sense's
wake-up (not in a wake-up of its own), and still read on its poll when no Sense comes."""

from __future__ import annotations

import asyncio
import dataclasses

from agents.robot.params import BehaviourParams, Params
from protocol import messages as m
from tests.agents.robot.robot_harness import BOX, Bench, until


def bench_polling_vision_every(seconds: float) -> Bench:
    return Bench(params=Params(behaviour=dataclasses.replace(BehaviourParams(),
                                                             vision_poll=seconds)))


def test_a_world_state_is_read_first_when_the_next_sense_wakes_the_robot() -> None:
    async def body() -> tuple[m.WorldState | None, m.WorldState | None]:
        bench = await bench_polling_vision_every(3600.0).start()  # only a Sense reads it
        try:
            bench.world_state(box=BOX)
            for _ in range(10):
                await asyncio.sleep(0)  # turns of the loop: nothing wakes for vision alone
            before = bench.agent.beliefs.world
            await bench.sense()
            return before, bench.agent.beliefs.world
        finally:
            bench.close()

    before, after = asyncio.run(body())
    assert before is None
    assert after is not None and after.box == BOX


def test_without_a_sense_a_world_state_is_still_read_on_the_poll() -> None:
    async def body() -> m.WorldState | None:
        bench = await bench_polling_vision_every(0.01).start()
        try:
            bench.world_state(box=BOX)
            await until(lambda: bench.agent.beliefs.world is not None)
            return bench.agent.beliefs.world
        finally:
            bench.close()

    got = asyncio.run(body())
    assert got is not None and got.box == BOX
