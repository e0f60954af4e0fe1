"""The guard refuses messages that lie, and the bus counts each refusal (unit tests, memory bus)."""

from __future__ import annotations

import asyncio
from enum import IntEnum
from typing import Any

import pytest

from protocol import messages as m
from protocol import topics as t
from protocol.bus.bus import Bus
from protocol.bus.guard import HUGE, MAX_RATE, MAX_STEP, TERM_JUMP, Guard
from protocol.bus.transport import MemoryNetwork

TEAM = ("robot-1", "robot-2", "robot-3")
NOW = 1_800_000_000.0
POSE = m.Pose(x=100.0, y=100.0)


class Clock:
    """A wall clock the test moves."""

    def __init__(self) -> None:
        self.now = NOW

    def __call__(self) -> float:
        return self.now


def stamped(msg: m.Message, sender: str, seq: int = 1, sim: float = 10.0,
            wall: float = NOW) -> m.Message:
    header = m.Header(sender=sender, seq=seq, sim_time=sim, wall_time=wall)
    return msg.model_copy(update={"header": header})


def refuse(guard: Guard, topic: t.Topic[Any], msg: m.Message,
           key_id: str | None = None) -> str | None:
    key = topic.key("r", key_id) if topic.per_agent else topic.key("r")
    return guard.refuse(topic.suffix, key, key_id, msg)


def make() -> Guard:
    """A guard of the paper's team, on a wall clock that reads :data:`NOW`."""
    return Guard(TEAM, clock=Clock())


def command(term: int = 1, round: int = 1, robots: tuple[str, ...] = TEAM) -> m.Command:
    return m.Command(term=term, round=round,
                     assignments=[m.Assignment(robot=r, theta=0.0, beta=0.1) for r in robots])


@pytest.mark.parametrize(("topic", "msg", "sender", "key_id", "why"), [
    (t.GROUND_TRUTH, m.GroundTruth(tick=1, box=POSE, robots=[], goal=m.GoalPose(x=1, y=1)),
     "robot-1", None, "belongs to world"),
    (t.WORLD_STATE, m.WorldState(), "world", None, "belongs to vision"),
    (t.ADVICE, None, "robot-1", None, "belongs to learner"),
    (t.DRIVE, m.Drive(robot="robot-2", tick=1, vx=0, vy=0), "robot-1", "robot-2",
     "published by"),
    (t.DRIVE, m.Drive(robot="robot-2", tick=1, vx=0, vy=0), "robot-1", "robot-1", "sent by"),
    (t.SENSE, m.Sense(robot="robot-2", tick=1, odometry=POSE), "world", "robot-1",
     "on 'robot-1'"),
    (t.READY, m.Ready(term=1, round=1, robot="robot-9"), "robot-9", None, "not in the team"),
    (t.LEADER, m.Leader(term=1, leader="robot-2"), "robot-1", None, "announced by"),
    (t.COMMAND, command(), "mallory", None, "not a robot of the team"),
    (t.COMMAND, command(robots=("robot-1", "robot-7")), "robot-1", None, "outside the team"),
    (t.HEARTBEAT, m.Heartbeat(agent="world", kind="world"), "robot-1", "robot-1",
     "heartbeat of"),
    (t.GOAL, m.Goal(goal=m.GoalPose(x=1, y=1)), "robot-1", None, "a goal from"),
])
def test_a_message_from_anyone_but_its_owner_is_refused(
        topic: t.Topic[Any], msg: m.Message | None, sender: str, key_id: str | None,
        why: str) -> None:
    from tests.protocol.examples import EXAMPLES

    body = msg if msg is not None else EXAMPLES[topic.model.__name__]
    problem = refuse(make(), topic, stamped(body, sender), key_id)
    assert problem is not None and why in problem, problem


def test_the_owners_own_messages_pass() -> None:
    guard = make()
    assert refuse(guard, t.DRIVE, stamped(m.Drive(robot="robot-1", tick=1, vx=0, vy=0),
                                          "robot-1"), "robot-1") is None
    assert refuse(guard, t.SENSE, stamped(m.Sense(robot="robot-1", tick=1, odometry=POSE),
                                          "world"), "robot-1") is None
    assert refuse(guard, t.COMMAND, stamped(command(), "robot-1")) is None


def test_huge_numbers_are_refused() -> None:
    huge = m.Push(robot="robot-1", tick=1, beta=0.5, theta=0.0, force=10 * HUGE)
    problem = refuse(make(), t.PUSH, stamped(huge, "robot-1"), "robot-1")
    assert problem is not None and "force" in problem


class Level(IntEnum):
    """An int subclass, judged by its value."""

    LOW = 1
    ABSURD = 10**7


@pytest.mark.parametrize(("values", "named"), [
    ([1.0, -HUGE, HUGE, 0, "x" * 20, True, None, b"\x00" * 9], None),
    ([m.Pose(x=1.0, y=2.0), [m.SensedRobot(id="robot-1", x=3.0, y=4.0)], {"n": 5.0}], None),
    ([[m.SensedRobot(id="robot-1", x=3.0, y=4.0), m.SensedRobot(id="robot-2", x=3.0,
                                                                y=HUGE * 2)]], "y"),
    ([{"n": 1.0, "s": -HUGE * 3}], "s"),
    ([(1.0, (2.0, float("nan")))], "deep"),
    ([Level.LOW, [Level.ABSURD]], "deep"),
    ([2**70], "deep"),
])
def test_the_quick_check_finds_what_the_named_walk_finds(values: list[object],
                                                         named: str | None) -> None:
    """Nearly every message is judged by the quick check alone; it must miss nothing."""
    from protocol.bus.guard import _any_too_big, _too_big

    why = _too_big([("deep", v) for v in reversed(values)])
    assert _any_too_big(values) is (why is not None)
    if named is not None:
        assert why is not None and why.startswith(f"{named} = ")


def test_sim_time_may_not_leap_ahead_nor_go_back_on_a_world_key() -> None:
    clock = Clock()
    guard = Guard(TEAM, clock=clock)
    truth = m.GroundTruth(tick=1, box=POSE, robots=[], goal=m.GoalPose(x=1, y=1))
    assert refuse(guard, t.GROUND_TRUTH, stamped(truth, "world", seq=1, sim=10.0)) is None
    leap = refuse(guard, t.GROUND_TRUTH, stamped(truth, "world", seq=2, sim=1.0e5))
    assert leap is not None and "leaps" in leap
    back = refuse(guard, t.GROUND_TRUTH, stamped(truth, "world", seq=3, sim=5.0))
    assert back is not None and "went back" in back
    assert refuse(guard, t.GROUND_TRUTH, stamped(truth, "world", seq=4, sim=10.0 + MAX_STEP)
                  ) is None
    # A robot may not run ahead of the world's clock either.
    ahead = refuse(guard, t.READY, stamped(m.Ready(term=1, round=1, robot="robot-1"),
                                           "robot-1", sim=1.0e5))
    assert ahead is not None and "leaps ahead" in ahead


def test_a_restarted_world_starts_its_clock_over() -> None:
    guard = make()
    truth = m.GroundTruth(tick=1, box=POSE, robots=[], goal=m.GoalPose(x=1, y=1))
    assert refuse(guard, t.GROUND_TRUTH, stamped(truth, "world", seq=500, sim=50.0)) is None
    assert refuse(guard, t.GROUND_TRUTH, stamped(truth, "world", seq=1, sim=0.0)) is None


def test_a_clock_in_the_future_is_refused() -> None:
    problem = refuse(make(), t.READY, stamped(m.Ready(term=1, round=1, robot="robot-1"),
                                                   "robot-1", wall=NOW + 3600.0 * 24))
    assert problem is not None and "future" in problem



def test_a_clock_ahead_of_the_receivers_cannot_narrow_the_window_of_honest_senders() -> None:
    """A liar's wall clock 50 s ahead (inside the slack) is admitted as the receiver's now: the
    honest world, 2 s of wall time later and 2 s x MAX_RATE further in sim time, still passes
    (before, the liar's future clock made that look like a leap for the next 50 s)."""
    clock = Clock()
    guard = Guard(TEAM, clock=clock)
    truth = m.GroundTruth(tick=1, box=POSE, robots=[], goal=m.GoalPose(x=1, y=1))
    assert refuse(guard, t.GROUND_TRUTH, stamped(truth, "world", seq=1, sim=10.0)) is None
    liar = stamped(m.Ready(term=1, round=1, robot="robot-1"), "robot-1", sim=10.0 + MAX_STEP,
                   wall=NOW + 50.0)
    assert refuse(guard, t.READY, liar) is None
    clock.now += 2.0
    later = 10.0 + MAX_STEP + 2.0 * MAX_RATE
    assert refuse(guard, t.GROUND_TRUTH, stamped(truth, "world", seq=2, sim=later,
                                                 wall=clock.now)) is None


def test_a_receiver_that_was_busy_still_allows_the_time_that_passed_for_it() -> None:
    """A sender whose clock stands still (or runs slow) is judged by the receiver's clock too."""
    clock = Clock()
    guard = Guard(TEAM, clock=clock)
    truth = m.GroundTruth(tick=1, box=POSE, robots=[], goal=m.GoalPose(x=1, y=1))
    assert refuse(guard, t.GROUND_TRUTH, stamped(truth, "world", seq=1, sim=10.0)) is None
    clock.now += 1.0
    assert refuse(guard, t.GROUND_TRUTH, stamped(truth, "world", seq=2, sim=10.0 + MAX_RATE,
                                                 wall=NOW)) is None
    assert refuse(guard, t.GROUND_TRUTH, stamped(truth, "world", seq=3, sim=1.0e5,
                                                 wall=NOW)) is not None

def test_terms_are_fenced_and_have_one_leader() -> None:
    guard = make()
    assert refuse(guard, t.LEADER, stamped(m.Leader(term=2, leader="robot-1"), "robot-1")) \
        is None
    stale = refuse(guard, t.COMMAND, stamped(command(term=1), "robot-1"))
    assert stale is not None and "stale term" in stale
    rival = refuse(guard, t.COMMAND, stamped(command(term=2), "robot-2"))
    assert rival is not None and "led by robot-1" in rival
    far = refuse(guard, t.LEADER, stamped(m.Leader(term=3 + TERM_JUMP, leader="robot-2"),
                                          "robot-2"))
    assert far is not None and "skips far ahead" in far
    # A real successor, one term up, is the new leader.
    assert refuse(guard, t.LEADER, stamped(m.Leader(term=3, leader="robot-2"), "robot-2")) \
        is None
    assert refuse(guard, t.COMMAND, stamped(command(term=3, round=5), "robot-2")) is None


def test_rounds_that_were_never_commanded_are_refused() -> None:
    guard = make()
    assert refuse(guard, t.COMMAND, stamped(command(round=4), "robot-1")) is None
    assert refuse(guard, t.READY, stamped(m.Ready(term=1, round=4, robot="robot-2"),
                                          "robot-2")) is None
    ghost = refuse(guard, t.BEGIN, stamped(m.Begin(term=1, round=900), "robot-1"))
    assert ghost is not None and "never commanded" in ghost


def test_the_bus_counts_refusals_apart_from_invalid_payloads() -> None:
    async def body() -> None:
        net = MemoryNetwork()
        bus = Bus(net.transport(), "r", "robot-2", guard=make())
        liar = Bus(net.transport(), "r", "robot-3")
        got: list[m.Ready] = []
        bus.subscribe(t.READY, got.append)
        liar.publish(t.READY, m.Ready(term=1, round=1, robot="robot-1"))  # not its own name
        liar.publish(t.READY, m.Ready(term=1, round=1, robot="robot-3"))
        liar.publish_raw(t.READY.key("r"), b"{not json")
        for _ in range(20):
            await asyncio.sleep(0)
        stats = bus.statistics().topics[t.READY.pattern("r")]
        assert [r.robot for r in got] == ["robot-3"]
        assert (stats.received, stats.refused, stats.invalid) == (3, 1, 1)
        assert bus.statistics().total().refused == 1
        bus.close()
        liar.close()

    asyncio.run(body())


def test_a_late_message_a_hair_newer_does_not_reset_the_allowance() -> None:
    """After a router restart: the receiver last heard the world at 37 s; 2 s later a robot that
    was cut off too speaks, stamped with the last sim time it knew (37.05 s) and the wall clock
    of now, then the world's tick from 83.6 s arrives (it ran on alone). The world's clock may
    have run 2 s x MAX_RATE meanwhile, so the tick passes."""
    clock = Clock()
    guard = Guard(TEAM, clock=clock)
    truth = m.GroundTruth(tick=1, box=POSE, robots=[], goal=m.GoalPose(x=1, y=1))
    assert refuse(guard, t.GROUND_TRUTH, stamped(truth, "world", seq=1, sim=37.0)) is None
    clock.now += 2.0
    late = stamped(m.Ready(term=1, round=1, robot="robot-1"), "robot-1", sim=37.05,
                   wall=clock.now)
    assert refuse(guard, t.READY, late) is None
    tick = stamped(m.Ready(term=1, round=1, robot="robot-2"), "robot-2", sim=83.6,
                   wall=clock.now)
    assert refuse(guard, t.READY, tick) is None
    # ... and a clock further than that is still a leap.
    assert refuse(guard, t.READY, stamped(m.Ready(term=1, round=1, robot="robot-3"), "robot-3",
                                          sim=37.0 + MAX_STEP + 2.0 * MAX_RATE + 10.0,
                                          wall=clock.now)) is not None
