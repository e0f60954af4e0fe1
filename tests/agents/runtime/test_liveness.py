"""The heartbeat period grows with the team so that each agent hears a bounded number of beats,
a receiver times a sender's silence by the period that sender announced, and every agent of a
run announces the period of its run's size."""

from __future__ import annotations

import asyncio

import pytest
from pydantic import ValidationError

from agents.robot.team import Team
from agents.runtime.agent import OTHER_AGENTS, Agent, AgentOptions
from agents.system.health import HealthWatch
from protocol import messages as m
from protocol import topics as t
from protocol.bus.bus import Bus
from protocol.bus.transport import MemoryNetwork, MemoryTransport
from protocol.liveness import (
    BASE_PERIOD_S,
    BEATS_PER_RECEIVER_HZ,
    MAX_PERIOD_S,
    MISSED_BEATS,
    heartbeat_period,
    silence_timeout,
)
from world.scenario import load_scenario
from world.scenarios import shipped_scenarios


@pytest.mark.parametrize("agents", [1, 3, 7, 10])
def test_a_small_team_beats_at_the_base_rate(agents: int) -> None:
    assert heartbeat_period(agents) == BASE_PERIOD_S


@pytest.mark.parametrize("agents", range(1, 400, 7))
def test_no_agent_hears_more_than_the_budget(agents: int) -> None:
    beats_per_second = agents / heartbeat_period(agents)
    assert beats_per_second <= BEATS_PER_RECEIVER_HZ + 1e-9


def test_the_period_grows_linearly_past_ten_agents_up_to_its_cap() -> None:
    assert heartbeat_period(28) == pytest.approx(28 / BEATS_PER_RECEIVER_HZ)
    assert heartbeat_period(20) == pytest.approx(2 * heartbeat_period(10))
    assert heartbeat_period(10**6) == MAX_PERIOD_S


def test_a_run_without_agents_is_an_error() -> None:
    with pytest.raises(ValueError, match="at least one agent"):
        heartbeat_period(0)


def test_silence_timeout_is_missed_beats_never_below_the_floor() -> None:
    assert silence_timeout(BASE_PERIOD_S, 0.8) == 0.8
    assert silence_timeout(0.56, 0.8) == pytest.approx(MISSED_BEATS * 0.56)


@pytest.mark.parametrize("period", [0.0, -0.2, MAX_PERIOD_S * 2])
def test_a_heartbeat_with_an_impossible_period_is_invalid(period: float) -> None:
    assert m.Heartbeat(agent="robot-1", kind="robot", period=0.56).period == 0.56
    with pytest.raises(ValidationError, match="period"):
        m.Heartbeat(agent="robot-1", kind="robot", period=period)


def test_a_heartbeat_of_an_older_log_reads_as_the_base_rate() -> None:
    old = b'{"agent":"robot-1","kind":"robot","state":"running","info":{}}'
    assert m.Heartbeat.model_validate_json(old).period == BASE_PERIOD_S


@pytest.mark.parametrize("name", ["paper", "swarm-6", "swarm-12", "swarm-24"])
def test_every_agent_of_a_run_announces_its_run_size(name: str) -> None:
    path = shipped_scenarios()[name]
    robots = load_scenario(path).robots.count
    for kind, agent in (("robot", "robot-1"), ("world", "world"), ("learner", "learner")):
        options = AgentOptions(kind=kind, id=agent, scenario=path)
        assert Agent(options).heartbeat_period == heartbeat_period(robots + OTHER_AGENTS)
    assert Agent(AgentOptions(kind="probe", id="probe")).heartbeat_period == BASE_PERIOD_S


class Clock:
    """A wall clock the test moves."""

    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def beat(agent: str, period: float) -> m.Heartbeat:
    return m.Heartbeat(agent=agent, kind="robot", period=period)


def test_a_peer_is_hung_after_missing_four_of_its_own_beats() -> None:
    clock = Clock()
    team = Team("robot-1", 0.8, clock)
    team.on_heartbeat(beat("robot-2", BASE_PERIOD_S))
    team.on_heartbeat(beat("robot-3", 0.56))
    clock.now += 1.0  # past four base beats, within four slow ones
    assert not team.alive("robot-2")
    assert team.alive("robot-3")
    clock.now += 1.3  # 2.3 s: past 4 x 0.56
    assert not team.alive("robot-3")
    team.on_heartbeat(beat("robot-3", 0.56))
    assert team.robots() == ["robot-1", "robot-3"]


async def turns(n: int = 5) -> None:
    """Let the loop run what is scheduled (the bus hands deliveries to the loop): turns of the
    loop, not a wait for time."""
    for _ in range(n):
        await asyncio.sleep(0)


def test_the_supervisor_times_each_agent_by_its_own_period() -> None:
    async def body() -> None:
        net, clock = MemoryNetwork(), Clock()
        watch = HealthWatch(Bus(MemoryTransport(net), "r", "supervisor"), clock=clock)
        watch.start()
        watch.stop()  # the test checks at times of its own, not on the watch's timer
        sender = Bus(MemoryTransport(net), "r", "robot-1")
        heard = clock.now
        sender.publish(t.HEARTBEAT, beat("robot-1", BASE_PERIOD_S), id="robot-1")
        sender.publish(t.HEARTBEAT, beat("robot-2", 0.56), id="robot-2")
        await turns()
        watch.check_silence(heard + 1.0)
        assert [d.agent for d in watch.detections] == ["robot-1"]
        watch.check_silence(heard + 2.5)
        assert [(d.agent, d.how) for d in watch.detections] == [("robot-1", "silent"),
                                                                ("robot-2", "silent")]

    asyncio.run(body())
