"""The world agent at ``--speed max`` over the in-memory transport: who it waits for, and when
it stops waiting.

Stand-in robots answer (or do not answer) each ``Sense``; the tests wait on ticks, never on
time, and shorten the reply timeout so that a silent robot costs milliseconds.
"""

from __future__ import annotations

import asyncio
from collections.abc import Coroutine
from typing import Any, TypeVar

import pytest

from agents.runtime.agent import AgentOptions
from agents.simulator import agent as simulator
from agents.simulator.agent import UNRESPONSIVE_AFTER, Simulator
from protocol import messages as m
from protocol import topics as t
from protocol.bus.bus import Bus
from protocol.bus.transport import MemoryNetwork

RUN = "unit"
ROBOTS = ("robot-1", "robot-2", "robot-3")
DEADLINE_S = 30.0
T = TypeVar("T")


def run(coro: Coroutine[Any, Any, T]) -> T:
    return asyncio.run(asyncio.wait_for(coro, DEADLINE_S))


class StandInRobot:
    """Declares its token and, while ``answering``, replies to every Sense with a Drive."""

    def __init__(self, net: MemoryNetwork, robot: str) -> None:
        self.robot, self.answering, self.ticks_seen = robot, True, 0
        self._waiters: list[tuple[int, asyncio.Event]] = []
        self.bus = Bus(net.transport(), RUN, robot)
        self.token = self.bus.declare_alive()
        self.bus.subscribe(t.SENSE, self._on_sense, id=robot)

    def _on_sense(self, msg: m.Sense) -> None:
        self.ticks_seen = msg.tick
        for tick, event in self._waiters:
            if msg.tick >= tick:
                event.set()
        if self.answering:
            self.bus.publish(t.DRIVE, m.Drive(robot=self.robot, tick=msg.tick, vx=5.0, vy=0.0),
                             id=self.robot)


    async def sensed(self, tick: int) -> None:
        """Return once this robot has been sent the ``Sense`` of ``tick``."""
        event = asyncio.Event()
        self._waiters.append((tick, event))
        if self.ticks_seen >= tick:
            event.set()
        await event.wait()


async def world_with(net: MemoryNetwork) -> tuple[Simulator, asyncio.Task[None]]:
    world = Simulator(AgentOptions(kind="world", id="world", run=RUN, seed=1, speed="max",
                                   params={"expect": ",".join(ROBOTS)}))
    world.attach(Bus(net.transport(), RUN, "world"))
    await world.setup()
    return world, asyncio.create_task(world.run())


def test_every_answering_robot_is_waited_for_and_none_times_out(
        monkeypatch: pytest.MonkeyPatch) -> None:
    # A timeout of a minute: were any tick to time out, the test would hit its deadline.
    monkeypatch.setattr(simulator, "REPLY_TIMEOUT_S", 60.0)

    async def body() -> None:
        net = MemoryNetwork()
        robots = [StandInRobot(net, r) for r in ROBOTS]
        world, task = await world_with(net)
        await robots[0].sensed(30)
        task.cancel()
        assert world.heartbeat_info()["unresponsive"] == ""
        assert all(n == 0 for n in world._missed.values())
        assert all(r.ticks_seen >= 29 for r in robots)  # everyone sensed every tick so far

    run(body())


def test_a_silent_robot_is_no_longer_waited_for_until_it_answers_again(
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(simulator, "REPLY_TIMEOUT_S", 0.01)

    async def body() -> None:
        net = MemoryNetwork()
        robots = {r: StandInRobot(net, r) for r in ROBOTS}
        robots["robot-3"].answering = False
        world, task = await world_with(net)
        await robots["robot-1"].sensed(UNRESPONSIVE_AFTER + 20)
        assert world.heartbeat_info()["unresponsive"] == "robot-3"
        assert world._missed["robot-3"] == UNRESPONSIVE_AFTER  # not counted once given up on
        robots["robot-3"].answering = True  # its next reply makes it waited for again
        resumed = world.world.tick
        await robots["robot-1"].sensed(resumed + 5)
        task.cancel()
        assert world.heartbeat_info()["unresponsive"] == ""

    run(body())


def test_camera_frames_are_rendered_only_while_someone_subscribes() -> None:
    async def body() -> None:
        net = MemoryNetwork()
        robots = [StandInRobot(net, r) for r in ROBOTS]
        world, task = await world_with(net)
        await robots[0].sensed(20)
        assert world.heartbeat_info()["frames"] == 0  # nobody listens: nothing drawn

        viewer = Bus(net.transport(), RUN, "viewer")
        frames: list[m.CameraFrame] = []
        got_three = asyncio.Event()

        def on_frame(msg: m.CameraFrame) -> None:
            frames.append(msg)
            if len(frames) >= 3:
                got_three.set()

        viewer.subscribe(t.CAMERA, on_frame)
        await got_three.wait()
        task.cancel()
        assert [f.frame for f in frames[:3]] == [0, 1, 2]  # numbered from the first drawn

    run(body())


def test_with_every_robot_gone_the_clock_holds_until_one_is_back(
        monkeypatch: pytest.MonkeyPatch) -> None:
    # A cut link takes the whole team's tokens: at --speed max the world used to run on alone
    # to its time limit, and the team came back to a world that would never tick again.
    monkeypatch.setattr(simulator, "REPLY_TIMEOUT_S", 0.01)

    async def body() -> None:
        net = MemoryNetwork()
        robots = [StandInRobot(net, r) for r in ROBOTS]
        world, task = await world_with(net)
        await robots[0].sensed(10)
        for r in robots:
            r.token.undeclare()
        for _ in range(10_000):  # turns of the loop until the tokens' loss is heard
            if world.state == "waiting":
                break
            await asyncio.sleep(0)
        assert world.state == "waiting"
        held = world.world.tick
        for _ in range(200):
            await asyncio.sleep(0)
        assert world.world.tick == held  # no tick without a team
        robots[1].token = robots[1].bus.declare_alive()
        await robots[1].sensed(held + 5)
        task.cancel()
        assert world.state == "running"

    run(body())
