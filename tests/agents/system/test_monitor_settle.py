"""The end of an episode waits for the learner to take in every Experience, and only then: a run
with no learner (``--strategy plan``) does not wait for one."""

from __future__ import annotations

import asyncio
from pathlib import Path
from types import SimpleNamespace

from agents.system.launch import episode_spec
from agents.system.monitor import EpisodeMonitor, Summary
from protocol import messages as m
from protocol import topics as t
from protocol.bus.bus import Bus
from protocol.bus.transport import MemoryNetwork, MemoryTransport

POSE = m.Pose(x=100.0, y=100.0, theta=0.0)
EXPERIENCE = m.Experience(term=1, round=1, source="leader", state=0, assignments=[],
                          reward=5.0, next_state=0, box_before=POSE, box_after=POSE,
                          goal=m.GoalPose(x=300.0, y=300.0), duration=1.0)


def heartbeat(taken: int) -> m.Heartbeat:
    return m.Heartbeat(agent="learner", kind="learner", state="ready", info={"taken": taken})


async def monitor_of(strategy: str) -> tuple[EpisodeMonitor, Bus, Bus]:
    """The monitor of a run of ``strategy``, and the buses of a leader and of a learner."""
    spec = episode_spec("r", "tcp/127.0.0.1:1", robots=3, scenario=None, seed=1, speed="max",
                        out=Path("run.mcap"), strategy=strategy)  # type: ignore[arg-type]
    net = MemoryNetwork()
    monitor = EpisodeMonitor(Bus(MemoryTransport(net), "r", "supervisor"),
                             SimpleNamespace(spec=spec),  # type: ignore[arg-type]
                             Summary("r", "tcp/127.0.0.1:1", "run.mcap", 1, "paper"), [], 300.0)
    monitor.start()
    return monitor, Bus(MemoryTransport(net), "r", "robot-1"), Bus(MemoryTransport(net), "r",
                                                                    "learner")


async def turns(n: int = 5) -> None:
    """Let the loop run what is scheduled (the bus hands deliveries to the loop): turns of the
    loop, not a wait for time."""
    for _ in range(n):
        await asyncio.sleep(0)


async def settled(monitor: EpisodeMonitor) -> bool:
    """Whether ``learned_everything`` returns once the loop has delivered what was sent."""
    await turns()
    waiting = asyncio.ensure_future(monitor.learned_everything())
    await turns()
    done = waiting.done()
    waiting.cancel()
    return done


def test_a_run_without_a_learner_does_not_wait_for_one() -> None:
    async def body() -> None:
        monitor, leader, _ = await monitor_of("plan")
        leader.publish(t.EXPERIENCE, EXPERIENCE)  # the leader's own round still reports
        assert await settled(monitor)
    asyncio.run(body())


def test_a_run_with_a_learner_waits_until_it_has_taken_every_experience() -> None:
    async def body() -> None:
        monitor, leader, learner = await monitor_of("hybrid")
        leader.publish(t.EXPERIENCE, EXPERIENCE)
        learner.publish(t.HEARTBEAT, heartbeat(taken=0), id="learner")
        assert not await settled(monitor)
        learner.publish(t.HEARTBEAT, heartbeat(taken=1), id="learner")
        assert await settled(monitor)
    asyncio.run(body())


def test_a_learner_heard_from_another_host_is_waited_for_too() -> None:
    async def body() -> None:
        monitor, leader, learner = await monitor_of("plan")  # no learner in this host's spec
        learner.publish(t.HEARTBEAT, heartbeat(taken=0), id="learner")
        leader.publish(t.EXPERIENCE, EXPERIENCE)
        assert not await settled(monitor)
    asyncio.run(body())


def test_the_worlds_heartbeat_at_its_time_limit_ends_the_episode() -> None:
    # Its last GroundTruth may be lost (a cut link); its heartbeats keep saying "time-limit".
    async def body() -> None:
        monitor, leader, _ = await monitor_of("hybrid")
        for beat in ("running", "time-limit"):
            if beat == "time-limit":
                await turns()
                assert not monitor.finished.is_set()  # running: nothing ends
            leader.publish(t.HEARTBEAT, m.Heartbeat(agent="world", kind="world", state=beat),
                           id="world")
        await asyncio.wait_for(monitor.finished.wait(), 10.0)
        assert monitor.summary.success is False
        assert "time limit" in (monitor.summary.reason or "")

    asyncio.run(body())
