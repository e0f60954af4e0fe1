"""The leader's rounds: request after a fresh WorldState, Command after Advice, Begin only after
every assigned robot's Ready of this round, re-planning on Blocked, the reward's sign, Done at the
goal, the fallback when the learner is silent or gone, stagnation."""

from __future__ import annotations

import asyncio
from collections.abc import Awaitable, Callable

import pytest

from agents.robot.coordinator import Coordinator
from protocol import messages as m
from protocol import topics as t
from tests.agents.robot.robot_harness import BOX, GOAL, Bench, FakeClock, advice, until

TEAM = ["robot-1", "robot-2", "robot-3"]
# Side by side on the box's -x face, a robot's diameter (16) apart: 0.08 of its 200 perimeter.
PLAN = [m.Assignment(robot="robot-1", beta=0.5, theta=0.0, force=3000.0),
        m.Assignment(robot="robot-2", beta=0.42, theta=0.0, force=3000.0),
        m.Assignment(robot="robot-3", beta=0.58, theta=0.0, force=3000.0)]
ME = PLAN[0]


async def make_leader(bench: Bench) -> Coordinator:
    """Bring robot-1 to lead term 1 with a goal and a team of three; its coordinator."""
    bench.alive("robot-2", "robot-3", "learner")
    bench.goal()
    await until(lambda: bench.agent.beliefs.goal == GOAL)
    x, y = bench.stand(0.0)
    await bench.sense(at=5.0, x=x, y=y, box=BOX, touching_box=True)
    for _ in range(6):
        await bench.sense(x=x, y=y, box=BOX, touching_box=True)
    await bench.got(m.Leader).next()
    coordinator = bench.agent.leadership.coordinator
    assert coordinator is not None
    return coordinator


async def command(bench: Bench, plan: list[m.Assignment] = PLAN, choice: str = "ga",
                  box: m.Pose = BOX) -> m.Command:
    """A fresh WorldState → the request → Advice → the leader's Command."""
    bench.world_state(box)
    request = await bench.got(m.StrategyRequest).next()
    bench.send("learner", t.ADVICE, advice(request.term, request.round, plan, choice))
    return await bench.got(m.Command).next()


async def all_ready(bench: Bench, cmd: m.Command, box: m.Pose = BOX) -> m.Begin:
    """Every robot reports Ready (the leader by standing at its point); the Begin."""
    for robot in ("robot-2", "robot-3"):
        bench.send(robot, t.READY, m.Ready(term=cmd.term, round=cmd.round, robot=robot))
    x, y = bench.stand(ME.beta, box)
    await bench.sense(x=x, y=y, box=box, touching_box=True)
    return await bench.got(m.Begin).next()


async def push_and_settle(bench: Bench, box_after: m.Pose) -> m.Experience:
    """The leader pushes out the step; then vision reports ``box_after``; the Experience."""
    x, y = bench.stand(ME.beta)
    while isinstance(await bench.sense(x=x, y=y, box=BOX, touching_box=True), m.Push):
        pass
    for _ in range(3):
        await bench.sense(x=x, y=y, box=BOX)
    bench.world_state(box_after)
    return await bench.got(m.Experience).next()


def run(body: Callable[[Bench], Awaitable[None]], clock: FakeClock | None = None) -> None:
    async def main() -> None:
        bench = await Bench(clock=clock).start()
        try:
            await body(bench)
        finally:
            bench.close()

    asyncio.run(main())


def test_the_leader_asks_for_a_strategy_after_a_fresh_world_state() -> None:
    async def body(bench: Bench) -> None:
        await make_leader(bench)
        bench.world_state(m.Pose(x=1.0, y=1.0), stale=True)
        bench.world_state(None)
        bench.world_state(BOX)
        request = await bench.got(m.StrategyRequest).next()
        assert (request.term, request.round, request.leader) == (1, 1, "robot-1")
        assert request.robots == TEAM and request.box == BOX and request.goal == GOAL
        assert request.stagnant == 0 and request.unreached == []
        assert bench.agent.state == "lead:advice"

    run(body)


def test_advice_becomes_the_command_and_wrong_rounds_are_ignored() -> None:
    async def body(bench: Bench) -> None:
        await make_leader(bench)
        bench.world_state(BOX)
        request = await bench.got(m.StrategyRequest).next()
        bench.send("learner", t.ADVICE, advice(1, request.round + 5, PLAN[:1], "rl"))
        bench.send("learner", t.ADVICE, advice(1, request.round, PLAN, "rl"))
        cmd = await bench.got(m.Command).next()
        assert (cmd.term, cmd.round, cmd.source, cmd.assignments) == (1, 1, "rl", PLAN)
        assert not bench.got(m.Command).fresh()

    run(body)


def test_begin_waits_for_every_assigned_robot_of_this_round() -> None:
    async def body(bench: Bench) -> None:
        coordinator = await make_leader(bench)
        cmd = await command(bench)
        bench.send("robot-2", t.READY, m.Ready(term=1, round=cmd.round, robot="robot-2"))
        bench.send("robot-3", t.READY, m.Ready(term=1, round=cmd.round - 1, robot="robot-3"))
        bench.send("robot-9", t.READY, m.Ready(term=1, round=cmd.round, robot="robot-9"))
        x, y = bench.stand(ME.beta)
        await bench.sense(x=x, y=y, box=BOX, touching_box=True)
        ready = await bench.got(m.Ready).next()
        assert (ready.round, ready.robot) == (cmd.round, "robot-1")
        await until(lambda: {"robot-1", "robot-2"} <= coordinator.ready)
        assert not bench.got(m.Begin).fresh(), "Begin before robot-3's Ready of this round"
        bench.send("robot-3", t.READY, m.Ready(term=1, round=cmd.round, robot="robot-3"))
        begin = await bench.got(m.Begin).next()
        assert (begin.term, begin.round) == (1, cmd.round)
        assert begin.header.wall_time >= ready.header.wall_time

    run(body)


def test_blocked_replans_with_a_new_round() -> None:
    async def body(bench: Bench) -> None:
        await make_leader(bench)
        cmd = await command(bench)
        bench.send("robot-2", t.BLOCKED, m.Blocked(term=1, round=cmd.round, robot="robot-2"))
        await until(lambda: bench.agent.state == "lead:observe")
        await bench.sense(box=BOX)
        bench.world_state(BOX)
        request = await bench.got(m.StrategyRequest).next()
        assert request.round == cmd.round + 1

    run(body)


def test_each_request_names_the_last_round_whose_experience_was_sent() -> None:
    # A failed round sends no Experience: the learner must not wait for it (it used to wait
    # a wall second for round - 1's, while a world at --speed max ran on).
    async def body(bench: Bench) -> None:
        await make_leader(bench)
        bench.world_state(BOX)
        first = await bench.got(m.StrategyRequest).next()
        assert (first.round, first.last_experience) == (1, 0)
        bench.send("learner", t.ADVICE, advice(first.term, first.round, PLAN, "ga"))
        cmd = await bench.got(m.Command).next()
        await all_ready(bench, cmd)
        await push_and_settle(bench, m.Pose(x=215.0, y=200.0))
        second = await bench.got(m.StrategyRequest).next()
        assert (second.round, second.last_experience) == (2, 1)
        bench.send("learner", t.ADVICE, advice(second.term, second.round, PLAN, "ga"))
        cmd = await bench.got(m.Command).next()
        bench.send("robot-2", t.BLOCKED, m.Blocked(term=1, round=cmd.round, robot="robot-2"))
        await until(lambda: bench.agent.state == "lead:observe")
        await bench.sense(box=BOX)
        bench.world_state(BOX)
        third = await bench.got(m.StrategyRequest).next()
        assert (third.round, third.last_experience) == (3, 1)

    run(body)


def beta_of(cmd: m.Command, robot: str) -> float:
    """The contact ``robot`` was sent to (the leader matches robots to contacts itself)."""
    return next(a.beta for a in cmd.assignments if a.robot == robot)


def test_a_contact_blocked_twice_is_named_to_the_learner_until_the_box_moves() -> None:
    # The learner used to hear nothing of it, and kept sending a robot back to the wall side
    # of a box whose way round was shut (issue 13, obstacles seed 18). One Blocked is not
    # enough: the same contact asked again is mostly reached.
    async def body(bench: Bench) -> None:
        await make_leader(bench)
        cmd = await command(bench)
        blocked = beta_of(cmd, "robot-2")
        for times in (1, 2):
            who = next(a.robot for a in cmd.assignments if a.beta == blocked)
            bench.send(who, t.BLOCKED, m.Blocked(term=1, round=cmd.round, robot=who))
            await until(lambda: bench.agent.state == "lead:observe")
            await bench.sense(box=BOX)
            bench.world_state(BOX)
            if times == 1:
                request = await bench.got(m.StrategyRequest).next()
                assert request.unreached == []
                bench.send("learner", t.ADVICE, advice(request.term, request.round, PLAN, "ga"))
            cmd = await bench.got(m.Command).next()
        # Two failures in a row: the leader's own round, away from the contact.
        assert cmd.source == "leader" and blocked not in [a.beta for a in cmd.assignments]
        await all_ready(bench, cmd)
        await push_and_settle(bench, BOX)  # pushed, but the box did not move: still shut
        request = await bench.got(m.StrategyRequest).next()
        assert request.unreached == [blocked]
        bench.send("learner", t.ADVICE, advice(request.term, request.round, PLAN, "ga"))
        cmd = await bench.got(m.Command).next()
        await all_ready(bench, cmd)
        await push_and_settle(bench, m.Pose(x=215.0, y=200.0))
        request = await bench.got(m.StrategyRequest).next()
        assert request.unreached == []

    run(body)


def test_the_contacts_of_robots_not_ready_at_the_assemble_timeout_are_named() -> None:
    async def body(bench: Bench) -> None:
        coordinator = await make_leader(bench)
        cmd = await command(bench)
        first = bench.sim_time
        bench.send("robot-2", t.READY, m.Ready(term=cmd.term, round=cmd.round, robot="robot-2"))
        x, y = bench.stand(beta_of(cmd, "robot-1"))
        await bench.sense(x=x, y=y, box=BOX, touching_box=True)
        await until(lambda: {"robot-1", "robot-2"} <= coordinator.ready)
        timeout = bench.agent.params.behaviour.assemble_timeout
        await bench.sense(at=first + timeout + 1.0, x=x, y=y, box=BOX, touching_box=True)
        await until(lambda: bench.agent.state == "lead:observe")
        await bench.sense(x=x, y=y, box=BOX)
        bench.world_state(BOX)
        request = await bench.got(m.StrategyRequest).next()
        assert request.round == cmd.round + 1
        assert request.unreached == [beta_of(cmd, "robot-3")]

    run(body)


@pytest.mark.parametrize(("after", "sign"), [(m.Pose(x=215.0, y=200.0), 1.0),
                                             (m.Pose(x=190.0, y=200.0), -1.0)])
def test_experience_rewards_getting_closer(after: m.Pose, sign: float) -> None:
    async def body(bench: Bench) -> None:
        await make_leader(bench)
        cmd = await command(bench, choice="rl")
        await all_ready(bench, cmd)
        experience = await push_and_settle(bench, after)
        assert experience.reward * sign > 0.0
        assert abs(experience.reward - (120.0 - abs(GOAL.x - after.x))) < 1e-9
        assert (experience.round, experience.source, experience.action) == (1, "rl", 3)
        assert experience.box_before == BOX and experience.box_after == after
        assert experience.assignments == PLAN and experience.goal == GOAL
        next_request = await bench.got(m.StrategyRequest).next()  # the next round starts at once
        assert next_request.round == 2 and next_request.box == after

    run(body)


def test_done_when_the_box_is_within_the_tolerance() -> None:
    async def body(bench: Bench) -> None:
        await make_leader(bench)
        bench.world_state(m.Pose(x=GOAL.x - 9.0, y=GOAL.y))  # inside 10, outside 0.8 x 10
        request = await bench.got(m.StrategyRequest).next()
        assert request.round == 1
        bench.send("robot-1", t.GOAL, m.Goal(goal=m.GoalPose(x=GOAL.x - 4.0, y=GOAL.y)))
        await until(lambda: bench.agent.beliefs.goal != GOAL)
        await bench.sense(box=BOX)
        bench.world_state(m.Pose(x=GOAL.x - 9.0, y=GOAL.y))
        done = await bench.got(m.Done).next()
        assert done.term == 1 and done.success
        reply = await bench.sense(box=BOX)
        assert isinstance(reply, m.Drive) and (reply.vx, reply.vy) == (0.0, 0.0)
        assert bench.agent.state == "done"

    run(body)


def test_a_silent_learner_is_asked_again_then_the_leader_plans_itself() -> None:
    clock = FakeClock()

    async def body(bench: Bench) -> None:
        await make_leader(bench)
        bench.world_state(BOX, robots=[m.RobotPose(id=r, x=150.0, y=200.0) for r in TEAM])
        first = await bench.got(m.StrategyRequest).next()
        for _ in range(2):
            bench.pass_wall(2.1)
            again = await bench.got(m.StrategyRequest).next()
            assert (again.term, again.round) == (first.term, first.round)
        bench.pass_wall(2.1)
        cmd = await bench.got(m.Command).next()
        assert cmd.source == "leader" and cmd.round == first.round
        assert {a.robot for a in cmd.assignments} <= set(TEAM) and cmd.assignments
        assert all(abs(a.theta) < 0.2 or abs(a.theta - 6.283) < 0.2 for a in cmd.assignments)

    run(body, clock)


def test_a_vanished_learner_means_the_fallback_at_once() -> None:
    async def body(bench: Bench) -> None:
        await make_leader(bench)
        bench.kill("learner")
        await until(lambda: bench.agent.leadership.team.gone("learner"))
        bench.world_state(BOX)
        cmd = await bench.got(m.Command).next()
        assert cmd.source == "leader"
        assert not bench.got(m.StrategyRequest).fresh()

    run(body)


def test_stagnation_is_reported_and_a_repeated_answer_perturbed() -> None:
    async def body(bench: Bench) -> None:
        coordinator = await make_leader(bench)
        for _ in range(4):  # four rounds in which the box does not move at all
            cmd = await command(bench, box=BOX) if _ == 0 else await answer(bench)
            assert cmd.source == "ga"
            await all_ready(bench, cmd)
            await push_and_settle(bench, BOX)
        request = await bench.got(m.StrategyRequest).next()
        assert request.stagnant >= 1 and coordinator.stagnant >= 1
        bench.send("learner", t.ADVICE, advice(1, request.round, PLAN))
        cmd = await bench.got(m.Command).next()
        assert cmd.source == "leader" and cmd.assignments != PLAN

    async def answer(bench: Bench) -> m.Command:
        request = await bench.got(m.StrategyRequest).next()
        bench.send("learner", t.ADVICE, advice(1, request.round, PLAN))
        return await bench.got(m.Command).next()

    run(body)


def test_a_goal_change_replans_a_round_still_gathering() -> None:
    async def body(bench: Bench) -> None:
        await make_leader(bench)
        cmd = await command(bench)
        new_goal = m.GoalPose(x=60.0, y=340.0)
        bench.send("world", t.GOAL, m.Goal(goal=new_goal))
        await until(lambda: bench.agent.state == "lead:observe")
        await bench.sense(box=BOX)
        bench.world_state(BOX)
        request = await bench.got(m.StrategyRequest).next()
        assert request.round == cmd.round + 1 and request.goal == new_goal

    run(body)


def test_the_leader_pushes_with_the_team_for_the_step() -> None:
    async def body(bench: Bench) -> None:
        await make_leader(bench)
        cmd = await command(bench)
        await all_ready(bench, cmd)
        ticks = round(cmd.duration * 10)  # the step's length at 10 Hz
        x, y = bench.stand(ME.beta)
        replies = [await bench.sense(x=x, y=y, box=BOX, touching_box=True)
                   for _ in range(ticks + 2)]
        pushes = [r for r in replies if isinstance(r, m.Push)]
        assert ticks >= 2 and len(pushes) == ticks
        assert all(isinstance(r, m.Push) for r in replies[:ticks])
        assert (pushes[0].beta, pushes[0].theta, pushes[0].force) == (ME.beta, ME.theta, ME.force)
        assert bench.agent.state == "lead:settle"

    run(body)


def test_a_leader_hearing_a_newer_term_steps_down() -> None:
    async def body(bench: Bench) -> None:
        await make_leader(bench)
        bench.send("robot-2", t.LEADER, m.Leader(term=2, leader="robot-2", box=BOX))
        await until(lambda: bench.agent.leadership.coordinator is None)
        assert bench.agent.state == "follow"
        bench.world_state(BOX)
        await bench.sense(box=BOX)
        assert not bench.got(m.StrategyRequest).fresh()
        bench.agent.on_wall_tick()
        assert not bench.got(m.Leader).fresh(), "a deposed leader kept announcing itself"

    run(body)


def test_with_vision_silent_the_leader_trusts_its_own_sensor() -> None:
    clock = FakeClock()

    async def body(bench: Bench) -> None:
        await make_leader(bench)
        seen = m.Pose(x=201.0, y=199.0, theta=0.01)
        await bench.sense(box=seen)
        assert not bench.got(m.StrategyRequest).fresh()  # vision may still report
        clock.advance(2.5)
        await bench.sense(box=seen)
        request = await bench.got(m.StrategyRequest).next()
        assert request.box == seen

    run(body, clock)


def test_the_heartbeat_carries_term_leader_and_found_at() -> None:
    async def body(bench: Bench) -> None:
        await make_leader(bench)
        info = bench.agent.heartbeat_info()
        assert (info["term"], info["leader"], info["found_at"]) == (1, "robot-1", 5.0)
        assert info["lead"] == "observe"

    run(body)


def test_advice_with_a_contact_nobody_can_reach_gets_the_leaders_plan() -> None:
    async def body(bench: Bench) -> None:
        await make_leader(bench)
        low = m.Pose(x=200.0, y=21.0)  # its -y face is one unit off the wall
        wall_push = [m.Assignment(robot="robot-2", beta=0.72, theta=1.57), *PLAN[:1]]
        cmd = await command(bench, wall_push, box=low)
        assert cmd.source == "leader"
        assert all(not 0.6 < a.beta < 0.9 for a in cmd.assignments)

    run(body)


def test_the_leaders_plan_goes_back_to_a_failed_contact_rather_than_stand_still() -> None:
    # With every contact that pushes toward the goal failed once, avoiding them all left the
    # leader no plan at all, round after round, while the box (and so the list) stayed put.
    async def body(bench: Bench) -> None:
        coordinator = await make_leader(bench)
        coordinator._missed = {k / 64: 1 for k in range(64)}  # every candidate failed
        bench.kill("learner")
        await until(lambda: bench.agent.leadership.team.gone("learner"))
        bench.world_state(BOX)
        cmd = await bench.got(m.Command).next()
        assert cmd.source == "leader" and len(cmd.assignments) == len(TEAM)

    run(body)


def test_robots_are_matched_to_the_nearest_contacts() -> None:
    async def body(bench: Bench) -> None:
        await make_leader(bench)
        far_side = {"robot-1": bench.stand(0.0), "robot-2": bench.stand(0.5),
                    "robot-3": bench.stand(0.25)}
        robots = [m.RobotPose(id=r, x=p[0], y=p[1]) for r, p in far_side.items()]
        bench.world_state(BOX, robots=robots)
        request = await bench.got(m.StrategyRequest).next()
        plan = [m.Assignment(robot="robot-1", beta=0.5, theta=0.0),
                m.Assignment(robot="robot-2", beta=0.0, theta=3.14159),
                m.Assignment(robot="robot-3", beta=0.25, theta=-1.5708)]
        bench.send("learner", t.ADVICE, advice(1, request.round, plan))
        cmd = await bench.got(m.Command).next()
        assert {(a.robot, a.beta) for a in cmd.assignments} == {
            ("robot-1", 0.0), ("robot-2", 0.5), ("robot-3", 0.25)}
        assert cmd.source == "ga"  # the same pushes: still the learner's strategy

    run(body)


def test_the_leader_pushes_as_long_as_the_learner_advises() -> None:
    # 120 units from the goal at the prior 20 units/s: its own rule pushes 3 s (of 0.8 · 6 s);
    # advised 8 s, the approach still cuts it to 0.8 of the way, and advised 0.9, to 0.9 of it.
    async def body(bench: Bench) -> None:
        await make_leader(bench)
        bench.world_state(BOX)
        request = await bench.got(m.StrategyRequest).next()
        longer = advice(request.term, request.round, PLAN).model_copy(
            update={"push_length": 8.0, "approach": 0.9})
        bench.send("learner", t.ADVICE, longer)
        cmd = await bench.got(m.Command).next()
        assert cmd.duration == pytest.approx(0.9 * 120.0 / 20.0)

    run(body)


def test_an_experience_times_its_round_from_the_first_attempt_since_the_last() -> None:
    # A round that failed sends no Experience: its time counts in the next one's round_time, as
    # the learner needs it to price the push that left the box where robots could not get to.
    async def body(bench: Bench) -> None:
        await make_leader(bench)
        bench.world_state(BOX)
        first = await bench.got(m.StrategyRequest).next()
        opened = first.header.sim_time
        bench.send("learner", t.ADVICE, advice(first.term, first.round, PLAN))
        cmd = await bench.got(m.Command).next()
        bench.send("robot-2", t.BLOCKED, m.Blocked(term=1, round=cmd.round, robot="robot-2"))
        await until(lambda: bench.agent.state == "lead:observe")
        for _ in range(20):  # two seconds pass before the next round
            await bench.sense(box=BOX)
        bench.world_state(BOX)
        second = await bench.got(m.StrategyRequest).next()
        assert second.header.sim_time >= opened + 2.0
        bench.send("learner", t.ADVICE, advice(second.term, second.round, PLAN))
        cmd = await bench.got(m.Command).next()
        await all_ready(bench, cmd)
        exp = await push_and_settle(bench, m.Pose(x=215.0, y=200.0))
        assert exp.round == second.round and exp.round_time is not None
        assert exp.round_time == pytest.approx(exp.header.sim_time - opened, abs=0.15)
        assert exp.round_time > exp.header.sim_time - second.header.sim_time + 1.9

    run(body)
