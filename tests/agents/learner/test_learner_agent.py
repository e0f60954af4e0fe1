"""The learner agent over an in-memory bus: requests get deterministic advice, experience is
learned and persisted atomically, a restarted learner keeps what it learned."""

from __future__ import annotations

import asyncio
from collections.abc import Awaitable
from pathlib import Path

import pytest

from agents.learner import knowledge
from agents.learner.agent import LearnerAgent
from agents.learner.arbitrator import SourceStats
from agents.runtime.agent import AgentOptions
from protocol import messages as m
from protocol import topics as t
from protocol.bus.bus import Bus
from protocol.bus.transport import MemoryNetwork
from tests.agents.robot.robot_harness import until

REQUEST = m.StrategyRequest(
    term=1, round=1, leader="robot-1", robots=["robot-1", "robot-2", "robot-3"],
    box=m.Pose(x=200.0, y=200.0, theta=0.3), goal=m.GoalPose(x=320.0, y=90.0),
)


async def learner_and_leader(kb_path: Path, seed: int = 0
                             ) -> tuple[LearnerAgent, Bus, asyncio.Queue[m.Advice]]:
    """A learner set up on an in-memory bus, a leader's bus beside it, and the leader's inbox of
    Advice."""
    net = MemoryNetwork()
    options = AgentOptions(kind="learner", id="learner", run="unit", seed=seed,
                           params={"knowledge": str(kb_path)})
    agent = LearnerAgent(options)
    agent.attach(Bus(net.transport(), "unit", "learner"))
    await agent.setup()
    leader = Bus(net.transport(), "unit", "robot-1")
    got: asyncio.Queue[m.Advice] = asyncio.Queue()
    leader.subscribe(t.ADVICE, got.put_nowait)
    return agent, leader, got


async def ask(kb_path: Path, request: m.StrategyRequest, seed: int = 7,
              experience: m.Experience | None = None) -> tuple[m.Advice, LearnerAgent]:
    agent, leader, got = await learner_and_leader(kb_path, seed)
    leader.publish(t.STRATEGY_REQUEST, request)
    advice = await asyncio.wait_for(got.get(), 30)
    if experience is not None:
        leader.publish(t.EXPERIENCE, experience)
        await asyncio.wait_for(agent.learned_one.wait(), 30)
    leader.close()
    agent.bus.close()
    return advice, agent


def test_same_request_same_seed_same_advice(tmp_path: Path) -> None:
    a, _ = asyncio.run(ask(tmp_path / "a.json", REQUEST))
    b, _ = asyncio.run(ask(tmp_path / "b.json", REQUEST))
    assert a.model_dump(exclude={"header"}) == b.model_dump(exclude={"header"})
    assert abs(a.p_ga + a.p_rl - 1.0) < 1e-9
    assert {x.robot for x in a.assignments} == set(REQUEST.robots)
    assert a.choice in ("ga", "rl") and a.ga.generations > 0


def test_experience_is_learned_and_survives_a_restart(tmp_path: Path) -> None:
    path = tmp_path / "kb.json"
    advice, _ = asyncio.run(ask(path, REQUEST))
    experience = m.Experience(
        term=1, round=1, source=advice.choice, state=advice.state, assignments=advice.assignments,
        reward=12.0, next_state=advice.state, box_before=REQUEST.box,
        box_after=m.Pose(x=210.0, y=192.0, theta=0.3), goal=REQUEST.goal, duration=1.0)
    _, agent = asyncio.run(ask(path, REQUEST, experience=experience))
    assert agent.learned == 1
    restored = knowledge.load(path)
    assert restored.rounds == 1 and restored.visits.sum() == 1
    assert restored.q.any(), "the Q-table did not move after a rewarded round"


def test_unservable_and_stale_requests_get_no_advice_and_do_not_kill_it(tmp_path: Path) -> None:
    async def body() -> None:
        agent, leader, got = await learner_and_leader(tmp_path / "kb.json")
        lonely = REQUEST.model_copy(update={"term": 2, "robots": ["robot-1"]})
        stale = REQUEST.model_copy(update={"term": 1, "round": 5})
        fine = REQUEST.model_copy(update={"term": 2, "round": 6})
        for req in (lonely, stale, fine):
            leader.publish(t.STRATEGY_REQUEST, req)
        advice = await asyncio.wait_for(got.get(), 30)
        assert (advice.term, advice.round) == (2, 6)
        assert got.empty()
        assert (agent.refused, agent.fenced, agent.answered) == (1, 1, 1)
        leader.close()
        agent.bus.close()

    asyncio.run(body())


def test_a_rejection_by_the_leader_widens_the_learned_margin(tmp_path: Path) -> None:
    path = tmp_path / "kb.json"
    advice, _ = asyncio.run(ask(path, REQUEST))
    refused = m.Experience(
        term=1, round=1, source="leader", state=advice.state, assignments=advice.assignments,
        reward=5.0, next_state=advice.state, box_before=REQUEST.box, box_after=REQUEST.box,
        goal=REQUEST.goal, duration=1.0, rejected=[advice.assignments[0].beta])
    _, agent = asyncio.run(ask(path, REQUEST, experience=refused))
    assert agent.kb.wall_margin > 0.0 and agent.kb.rounds == 0  # no Q update from it
    assert knowledge.load(path).wall_margin == agent.kb.wall_margin


def test_the_strategy_parameter_fixes_the_choice_and_is_in_the_advice(tmp_path: Path) -> None:
    for mode in ("ga", "rl"):
        options = AgentOptions(kind="learner", id="learner", run="unit", seed=3,
                               params={"knowledge": str(tmp_path / f"{mode}.json"),
                                       "strategy": mode})
        agent = LearnerAgent(options)
        assert agent.strategy == mode
    advice, _ = asyncio.run(ask(tmp_path / "h.json", REQUEST))
    assert advice.strategy == "hybrid" and advice.temperature > 0
    assert {"ga_predicted", "rl_predicted", "discount", "scale_mean"} <= set(advice.arbitration)
    with pytest.raises(ValueError, match="magic"):
        LearnerAgent(AgentOptions(kind="learner", id="learner", run="unit",
                                  params={"knowledge": str(tmp_path / "x.json"),
                                          "strategy": "magic"}))


def test_the_learner_remembers_where_the_robots_stand_within_an_episode(tmp_path: Path) -> None:
    path = tmp_path / "kb.json"
    advice, _ = asyncio.run(ask(path, REQUEST))
    # A round of the leader's own plan: nothing to learn, but the robots now stand there.
    own = [m.Assignment(robot=r, theta=3.1, beta=b) for r, b in
           zip(REQUEST.robots, (0.45, 0.5, 0.55), strict=True)]
    exp = m.Experience(
        term=1, round=1, source="leader", state=advice.state, assignments=own, reward=5.0,
        next_state=advice.state, box_before=REQUEST.box, box_after=REQUEST.box,
        goal=REQUEST.goal, duration=1.0)
    _, agent = asyncio.run(ask(path, REQUEST, experience=exp))
    assert agent.kb.formation == (0.45, 0.5, 0.55)
    assert knowledge.load(path).formation == (0.45, 0.5, 0.55)
    # A new episode starts with the robots nowhere known (a carried base keeps its knowledge).
    options = AgentOptions(kind="learner", id="learner", run="unit", seed=7,
                           params={"knowledge": str(path), "episode": "next"})
    assert LearnerAgent(options).kb.formation == ()


def test_setup_builds_the_lookup_tables_before_the_world_starts(tmp_path: Path) -> None:
    # The first decision used to build them while the world ran on at --speed max (~5 s of sim
    # time in a loaded run); setup runs before the liveliness token the world waits for.
    from agents.learner import ga, qlearning
    ga.tables.cache_clear()
    qlearning.catalogue.cache_clear()

    async def body() -> None:
        options = AgentOptions(kind="learner", id="learner", run="unit", seed=7,
                               params={"knowledge": str(tmp_path / "kb.json")})
        agent = LearnerAgent(options)
        agent.attach(Bus(MemoryNetwork().transport(), "unit", "learner"))
        await agent.setup()
        agent.bus.close()

    asyncio.run(body())
    assert ga.tables.cache_info().currsize >= 1 and qlearning.catalogue.cache_info().currsize >= 1


def test_an_advised_round_that_never_pushed_counts_against_its_source_once(
        tmp_path: Path) -> None:
    # Round 1 is advised and never finishes (no Experience); round 2's request says the last
    # Experience sent was round 0's: round 1 failed, and the source chosen for it pays for it.
    async def body() -> None:
        agent, leader, got = await learner_and_leader(tmp_path / "kb.json", seed=7)

        def ask(n: int) -> Awaitable[m.Advice]:
            leader.publish(t.STRATEGY_REQUEST, REQUEST.model_copy(
                update={"round": n, "last_experience": 0}))
            return asyncio.wait_for(got.get(), 30)

        def record(source: str) -> SourceStats:
            return agent.kb.arbiter.rl if source == "rl" else agent.kb.arbiter.ga

        first = await ask(1)
        assert agent.failures == 0
        before = record(first.choice).count
        await ask(2)
        assert agent.failures == 1 and record(first.choice).count == before + 1
        assert record(first.choice).mean < 0.0  # it gained nothing against a positive estimate
        await ask(3)  # names round 0 again: round 2 failed too, round 1 is not counted twice
        assert agent.failures == 2
        leader.close()
        agent.bus.close()

    asyncio.run(body())


def test_a_request_after_a_failed_round_is_answered_without_waiting_for_its_experience(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # Round 1 is answered; round 2 failed (Blocked: no Experience); round 3's request says the
    # last Experience sent was round 1's, which is in. The learner used to wait for round 2's
    # (EXPERIENCE_WAIT_S wall, made endless here), while a world at --speed max ran on.
    from agents.learner import agent as learner_agent
    monkeypatch.setattr(learner_agent, "EXPERIENCE_WAIT_S", 3600.0)

    async def body() -> None:
        agent, leader, got = await learner_and_leader(tmp_path / "kb.json", seed=7)

        def request(n: int, last: int | None) -> m.StrategyRequest:
            return REQUEST.model_copy(update={"round": n, "last_experience": last})

        def experience(advice: m.Advice) -> m.Experience:
            return m.Experience(
                term=1, round=advice.round, source=advice.choice, state=advice.state,
                assignments=advice.assignments, reward=8.0, next_state=advice.state,
                box_before=REQUEST.box, box_after=m.Pose(x=206.0, y=196.0, theta=0.3),
                goal=REQUEST.goal, duration=1.0)

        leader.publish(t.STRATEGY_REQUEST, request(1, 0))
        first = await asyncio.wait_for(got.get(), 30)
        leader.publish(t.EXPERIENCE, experience(first))
        await asyncio.wait_for(agent.learned_one.wait(), 30)
        leader.publish(t.STRATEGY_REQUEST, request(2, 1))
        second = await asyncio.wait_for(got.get(), 30)
        assert second.round == 2  # round 2 is never finished: no Experience of it comes
        leader.publish(t.STRATEGY_REQUEST, request(3, 1))
        third = await asyncio.wait_for(got.get(), 30)
        assert third.round == 3
        # A request naming an Experience that is on its way still waits for it (the two
        # subscriptions' samples may arrive swapped), and is answered once it is in.
        leader.publish(t.STRATEGY_REQUEST, request(4, 3))
        await until(lambda: agent._deferred is not None)
        assert got.empty()
        leader.publish(t.EXPERIENCE, experience(third))
        fourth = await asyncio.wait_for(got.get(), 30)
        assert fourth.round == 4 and agent.learned == 2
        leader.close()
        agent.bus.close()

    asyncio.run(body())



def test_a_round_left_to_the_leader_that_fails_counts_against_neither_source(
        tmp_path: Path) -> None:
    # A box in the arena's corner, the goal far off: neither proposal is predicted to gain, so
    # the advice has no assignments (decide.yields) and the leader plans that round itself. If
    # its plan then fails, that is not the GA's or the RL's failure.
    cornered = REQUEST.model_copy(update={"box": m.Pose(x=31.0, y=369.0, theta=0.0),
                                          "goal": m.GoalPose(x=300.0, y=100.0)})

    async def body() -> None:
        agent, leader, got = await learner_and_leader(tmp_path / "kb.json", seed=1)
        leader.publish(t.STRATEGY_REQUEST, cornered)
        first = await asyncio.wait_for(got.get(), 30)
        assert first.assignments == [] and first.arbitration["yielded"] == 1.0
        counts = (agent.kb.arbiter.ga.count, agent.kb.arbiter.rl.count)
        leader.publish(t.STRATEGY_REQUEST, cornered.model_copy(
            update={"round": 2, "last_experience": 0}))
        await asyncio.wait_for(got.get(), 30)
        assert agent.failures == 0
        assert (agent.kb.arbiter.ga.count, agent.kb.arbiter.rl.count) == counts
        leader.close()
        agent.bus.close()

    asyncio.run(body())
