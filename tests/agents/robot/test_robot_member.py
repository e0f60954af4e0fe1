"""A follower's round: to its standing point, Ready once there, Push every tick for the step's
sim duration after Begin, then still; Blocked when it cannot get there; clear when unassigned."""

from __future__ import annotations

import asyncio
import math
from collections.abc import Awaitable, Callable

from protocol import messages as m
from protocol import topics as t
from tests.agents.robot.robot_harness import BOX, Bench, speed, until

MINE = m.Assignment(robot="robot-2", beta=0.5, theta=0.1, force=2500.0)
OTHER = m.Assignment(robot="robot-1", beta=0.0, theta=math.pi)


async def follower(bench: Bench) -> None:
    """robot-2 follows robot-1 (term 1) and gets a Command for round 4."""
    bench.send("robot-1", t.LEADER, m.Leader(term=1, leader="robot-1", box=BOX, found_at=1.0))
    await until(lambda: bench.agent.leadership.election.leader == "robot-1")
    await bench.sense(at=10.0, x=120.0, y=260.0, box=BOX)
    bench.send("robot-1", t.COMMAND, m.Command(term=1, round=4, assignments=[OTHER, MINE]))
    await until(lambda: bench.agent.member.round == 4)


def run(body: Callable[[Bench], Awaitable[None]]) -> None:
    async def main() -> None:
        bench = await Bench(robot="robot-2").start()
        try:
            await body(bench)
        finally:
            bench.close()

    asyncio.run(main())


def test_the_robot_walks_to_its_point_and_reports_ready_once() -> None:
    async def body(bench: Bench) -> None:
        await follower(bench)
        reply = await bench.sense(x=120.0, y=260.0, box=BOX)
        assert speed(reply) > 0.0 and bench.agent.state == "assemble"
        x, y = bench.stand(MINE.beta)
        reply = await bench.sense(x=x + 1.0, y=y + 1.0, box=BOX)  # within 2 units
        assert speed(reply) == 0.0
        ready = await bench.got(m.Ready).next()
        assert (ready.term, ready.round, ready.robot) == (1, 4, "robot-2")
        for _ in range(5):
            assert speed(await bench.sense(x=x, y=y, box=BOX)) == 0.0  # holds still
        assert not bench.got(m.Ready).fresh(), "Ready is sent once per round"
        assert bench.agent.state == "ready"

    run(body)


def test_after_begin_the_robot_pushes_for_the_duration_in_sim_time() -> None:
    async def body(bench: Bench) -> None:
        await follower(bench)
        x, y = bench.stand(MINE.beta)
        await bench.sense(x=x, y=y, box=BOX)
        await bench.got(m.Ready).next()
        bench.send("robot-1", t.BEGIN, m.Begin(term=1, round=3, duration=1.5))  # not this round
        bench.send("robot-1", t.BEGIN, m.Begin(term=1, round=4, duration=1.5))
        await until(lambda: bench.agent.member.phase == "push")
        pushes = []
        for _ in range(20):
            reply = await bench.sense(x=x, y=y, box=BOX, touching_box=True, pushing=True)
            pushes.append(isinstance(reply, m.Push))
            if isinstance(reply, m.Push):
                assert (reply.beta, reply.theta, reply.force) == (MINE.beta, MINE.theta, 2500.0)
            else:
                assert speed(reply) == 0.0
        assert pushes == [True] * 15 + [False] * 5  # 1.5 s at 10 Hz, then Drive(0, 0)
        assert bench.agent.state == "hold"

    run(body)


def test_no_progress_means_blocked() -> None:
    async def body(bench: Bench) -> None:
        await follower(bench)
        for _ in range(70):  # stuck at the same spot for 7 sim seconds
            await bench.sense(x=120.0, y=260.0, box=BOX, bumped=True)
        blocked = await bench.got(m.Blocked).next()
        assert (blocked.term, blocked.round, blocked.robot) == (1, 4, "robot-2")
        assert "no progress" in blocked.reason

    run(body)


def test_an_unassigned_robot_keeps_clear_of_the_standing_points() -> None:
    async def body(bench: Bench) -> None:
        bench.send("robot-1", t.LEADER, m.Leader(term=1, leader="robot-1", box=BOX))
        await until(lambda: bench.agent.leadership.election.leader == "robot-1")
        plan = [OTHER, m.Assignment(robot="robot-3", beta=0.5, theta=0.0)]
        bench.send("robot-1", t.COMMAND, m.Command(term=1, round=2, assignments=plan))
        await until(lambda: bench.agent.member.round == 2)
        p = bench.stand(0.5)  # start on robot-3's standing point
        stands = [bench.stand(a.beta) for a in plan]
        for _ in range(60):
            reply = await bench.sense(x=p[0], y=p[1], box=BOX)
            assert isinstance(reply, m.Drive)
            p = (p[0] + reply.vx * 0.1, p[1] + reply.vy * 0.1)
        assert bench.agent.state == "clear"
        assert all(math.dist(p, s) > 20.0 for s in stands)
        assert not bench.got(m.Ready).fresh()

    run(body)


def test_a_new_term_cancels_the_old_round() -> None:
    async def body(bench: Bench) -> None:
        await follower(bench)
        bench.send("robot-3", t.LEADER, m.Leader(term=2, leader="robot-3", box=BOX))
        await until(lambda: bench.agent.leadership.election.term == 2)
        x, y = bench.stand(MINE.beta)
        await bench.sense(x=x, y=y, box=BOX)
        assert not bench.got(m.Ready).fresh(), "a Ready for a round of a deposed leader"
        bench.send("robot-1", t.BEGIN, m.Begin(term=1, round=4))
        reply = await bench.sense(x=x, y=y, box=BOX)
        assert isinstance(reply, m.Drive)

    run(body)
