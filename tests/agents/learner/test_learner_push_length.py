"""Issue 13: the learner learns how long a round may push (agents/learner/pushlength.py).

A fresh learner advises the leader's own push (3 s, 0.8 of what is left near the goal); a learner
whose rounds showed that a longer push leaves less time to the goal advises it; training tries
every arm first; the record round-trips through the knowledge base and the pending file; the
leader times its push by the advice and keeps its own cap.
"""

from __future__ import annotations

import dataclasses
import math
from collections import OrderedDict
from pathlib import Path

import numpy as np
import pytest

from agents.learner import knowledge
from agents.learner.agent import advice_message
from agents.learner.decide import RoundReport, TaskState, decide, learn
from agents.learner.knowledge import KnowledgeBase, KnowledgeError
from agents.learner.params import LearnerParams, PushLengthParams, with_overrides
from agents.learner.pending import Pending, load_pending, save_pending
from agents.learner.pushlength import PushLengthStats, choose, push_context
from agents.robot import strategy
from agents.robot.params import BehaviourParams
from protocol import messages as m
from world.paths import Rect
from world.scenario import Defaults

PARAMS = LearnerParams()
P = PARAMS.push
ROBOTS = ("robot-1", "robot-2", "robot-3")
TURNS = len(P.turn_bands) + 1
FAR = 2 * TURNS  # the farthest band, nothing to turn (band · turn bands + turn band)
N = P.min_visits  # rounds that make an arm trusted
MID = TURNS


def state(**changes: object) -> TaskState:
    base = TaskState(box=(60.0, 200.0, 0.0), box_size=(60.0, 40.0), goal=(340.0, 200.0),
                     robots=ROBOTS, robot_radius=Defaults.ROBOT_RADIUS,
                     max_force=Defaults.MAX_FORCE, arena=(400.0, 400.0), term=1, round=1)
    return dataclasses.replace(base, **changes)  # type: ignore[arg-type]


def rng() -> np.random.Generator:
    return np.random.default_rng(0)


#: A typical distance to the goal in each band (the bands' edges are 60 and 160).
BAND_DISTANCE = (30.0, 100.0, 250.0)


def distance(context: int) -> float:
    return BAND_DISTANCE[(context // TURNS) % (len(P.bands) + 1)]


def taught(stats: PushLengthStats, context: int, arm: int, push: float, other: float,
           after: int | None, times: int, left: float | None = None) -> PushLengthStats:
    """``times`` rounds of ``arm`` from ``context`` that ended in ``after`` (None: the goal),
    ``left`` units from the goal (the band's typical distance unless given)."""
    start = distance(context)
    end = 0.0 if after is None else distance(after) if left is None else left
    for _ in range(times):
        stats = stats.updated(context, arm, push, other, (start, end), after)
    return stats


# --- contexts ------------------------------------------------------------------------------------

def context(box: tuple[float, float, float], goal: tuple[float, float],
            theta: float | None = None, subgoal: tuple[float, float] | None = None) -> int:
    return push_context(box, goal, theta, subgoal or goal, P)


def test_contexts_are_detour_distance_and_rotation_bands() -> None:
    assert context((0.0, 0.0, 0.0), (30.0, 0.0)) == 0
    assert context((0.0, 0.0, 0.0), (100.0, 0.0)) == MID
    assert context((0.0, 0.0, 0.0), (300.0, 0.0)) == FAR
    assert context((0.0, 0.0, 0.0), (300.0, 0.0), 0.3) == FAR + 1
    assert context((0.0, 0.0, 0.0), (300.0, 0.0), -1.0) == FAR + 2
    # A half turn is the same rectangle: nothing left to turn.
    assert context((0.0, 0.0, math.pi), (300.0, 0.0), 0.0) == FAR
    # Round an obstacle: its own contexts, and the way goes through the corner (40 + 50).
    bands = len(P.bands) + 1
    assert context((0.0, 0.0, 0.0), (30.0, 40.0), subgoal=(0.0, 40.0)) == (bands + 1) * TURNS
    assert P.contexts == 2 * bands * TURNS


# --- the choice ----------------------------------------------------------------------------------

def test_a_fresh_learner_advises_the_leaders_own_push() -> None:
    d = decide(state(), KnowledgeBase.fresh(PARAMS), PARAMS, seed=1)
    assert d.push is not None
    assert (d.push.length, d.push.approach) == (BehaviourParams().push_duration,
                                                 BehaviourParams().approach_fraction)
    assert d.push.arm == 0 and not d.push.explored


def test_a_longer_push_that_saves_a_round_is_chosen_once_trusted() -> None:
    long = P.arms.index((8.0, 0.8))
    fresh = PushLengthStats.fresh(P)
    # 3 s from far leaves the box in the middle band, then near, then the goal (three rounds);
    # 8 s leaves it near at once, then the goal (two rounds, though the push is longer).
    s = taught(fresh, FAR, 0, 3.0, 2.0, MID, N)
    s = taught(s, MID, 0, 3.0, 2.0, 0, N)
    s = taught(s, 0, 0, 1.5, 2.0, None, N)
    s = taught(s, FAR, long, 7.5, 2.0, 0, P.min_visits - 1)
    assert choose(s, FAR, P, rng()).arm == 0  # not yet tried enough to be trusted
    s = taught(s, FAR, long, 7.5, 2.0, 0, 1)
    pick = choose(s, FAR, P, rng())
    assert pick.arm == long and pick.length == 8.0
    assert pick.value == pytest.approx(7.5 + 2.0 + 1.5 + 2.0)  # its push, its rest, then near
    times = s.times(P.min_visits)
    assert times[FAR, 0] == pytest.approx(3.0 + 2.0 + 3.0 + 2.0 + 1.5 + 2.0)


def test_a_push_that_leaves_the_box_farther_within_the_band_costs_that_distance() -> None:
    # Both arms leave the box in the middle band, and the long one's rounds are quicker; but
    # it leaves the box 60 units farther from the goal than that band's rounds begin (it
    # turned the box, and carried it less far). Priced at the seconds a unit has cost, it loses.
    long = P.arms.index((12.0, 0.8))

    def record(farther: float) -> PushLengthStats:
        s = taught(PushLengthStats.fresh(P), MID, 0, 3.0, 2.0, None, N)
        s = taught(s, FAR, 0, 3.0, 2.0, MID, N)
        return taught(s, FAR, long, 2.0, 2.0, MID, N, left=distance(MID) + farther)

    level, away = record(0.0), record(60.0)
    assert away.per_unit > 0.0
    assert choose(level, FAR, P, rng()).arm == long  # as far as the others: quicker, chosen
    times = away.times(P.min_visits)
    assert times[FAR, long] > times[FAR, 0]
    assert choose(away, FAR, P, rng()).arm == 0


def test_the_first_arms_own_uncertainty_counts_against_leaving_it() -> None:
    # The first arm's few rounds were unlucky (half stayed far); the long arm's many looked
    # a little better. Judged against the first arm's mean alone it would win; against what the
    # first arm may well be (its mean less its error), it does not.
    long = P.arms.index((8.0, 0.8))
    s = taught(PushLengthStats.fresh(P), MID, 0, 3.0, 2.0, None, N)
    s = taught(s, FAR, 0, 3.0, 2.0, MID, N // 2)
    s = taught(s, FAR, 0, 3.0, 2.0, FAR, N - N // 2)
    s = taught(s, FAR, long, 7.0, 2.0, MID, 10 * N)
    times, errors = s.estimates(P.min_visits)
    assert times[FAR, long] < times[FAR, 0]
    assert times[FAR, long] + errors[FAR, long] > times[FAR, 0] - errors[FAR, 0]
    assert choose(s, FAR, P, rng()).arm == 0


def test_the_rest_of_a_round_is_pooled_over_the_arms() -> None:
    # The long arm's rounds happened to include a long walk: it is not charged for it alone.
    long = P.arms.index((8.0, 0.8))
    s = taught(PushLengthStats.fresh(P), FAR, 0, 3.0, 0.0, None, 3 * N)
    s = taught(s, FAR, long, 7.0, 9.0, None, N)
    times = s.times(P.min_visits)
    other = 9.0 * N / (4 * N)
    assert times[FAR, long] == pytest.approx(7.0 + other)
    assert times[FAR, 0] == pytest.approx(3.0 + other)


def test_a_longer_push_that_overshoots_is_not_chosen() -> None:
    long = P.arms.index((12.0, 0.9))
    s = taught(PushLengthStats.fresh(P), 0, 0, 1.0, 2.0, None, N)
    s = taught(s, 0, long, 2.0, 2.0, 0, 2 * N)  # overshot: still near, a round more to go
    s = taught(s, 0, long, 2.0, 2.0, None, N)
    assert choose(s, 0, P, rng()).arm == 0


def test_training_tries_every_arm_before_it_trusts_one() -> None:
    exploring = dataclasses.replace(P, explore=0.2)
    s, tried = PushLengthStats.fresh(P), []
    for _ in range(len(P.arms) * P.min_visits):
        pick = choose(s, FAR, exploring, rng())
        assert pick.explored
        tried.append(pick.arm)
        s = s.updated(FAR, pick.arm, 3.0, 1.0, (250.0, 0.0), None)
    assert sorted(set(tried)) == list(range(len(P.arms)))
    assert (s.counts[FAR] == P.min_visits).all()


# --- learning ------------------------------------------------------------------------------------

def test_learn_files_the_round_under_the_advised_arm() -> None:
    kb = KnowledgeBase.fresh(PARAMS)
    report = RoundReport(state_bin=0, action=None, chosen="ga", reward=50.0, next_state_bin=0,
                         push_context=FAR, push_arm=3, round_time=9.0, push_time=7.0,
                         push_next=0, goal_distances=(250.0, 40.0))
    after = learn(kb, report, PARAMS).push_stats(PARAMS)
    assert after.counts[FAR, 3] == 1 and after.counts.sum() == 1
    assert after.push[FAR, 3] == pytest.approx(7.0)
    assert after.other[FAR, 3] == pytest.approx(2.0)
    assert after.moves[FAR, 3, 0] == 1
    assert after.starts[FAR] == 1 and after.start_distance[FAR] == pytest.approx(250.0)
    assert (after.seconds, after.gained) == pytest.approx((9.0, 210.0))
    done = learn(kb, dataclasses.replace(report, done=True), PARAMS).push_stats(PARAMS)
    assert done.moves[FAR, 3, -1] == 1  # the goal reached: the last column


def test_a_round_without_its_times_teaches_the_push_lengths_nothing() -> None:
    kb = KnowledgeBase.fresh(PARAMS)
    report = RoundReport(state_bin=0, action=None, chosen="ga", reward=50.0, next_state_bin=0,
                         push_context=FAR, push_arm=3, round_time=None, push_time=7.0)
    assert learn(kb, report, PARAMS).push_stats(PARAMS).counts.sum() == 0


# --- persistence ---------------------------------------------------------------------------------

def test_the_record_round_trips_through_the_knowledge_base(tmp_path: Path) -> None:
    s = taught(PushLengthStats.fresh(P), FAR, 2, 5.0, 1.0, 0, N)
    s = taught(s, 0, 2, 5.0, 1.0, 0, 2, left=20.0)
    kb = dataclasses.replace(KnowledgeBase.fresh(PARAMS), push_lengths=s)
    path = tmp_path / "kb.json"
    knowledge.save(kb, path)
    back = knowledge.load(path, PARAMS).push_stats(PARAMS)
    assert (back.counts == s.counts).all() and (back.moves == s.moves).all()
    assert np.allclose(back.push, s.push) and np.allclose(back.other, s.other)
    assert np.allclose(back.excess, s.excess) and back.per_unit == pytest.approx(s.per_unit)


def test_a_base_written_before_push_lengths_loads_fresh(tmp_path: Path) -> None:
    data = KnowledgeBase.fresh(PARAMS).to_dict()
    del data["push_lengths"]
    kb = KnowledgeBase.from_dict(data)
    assert kb.push_lengths is None
    assert kb.push_stats(PARAMS).counts.sum() == 0


def test_a_base_with_other_arms_is_refused_by_name(tmp_path: Path) -> None:
    kb = KnowledgeBase.fresh(PARAMS)
    path = tmp_path / "kb.json"
    knowledge.save(kb, path)
    fewer = with_overrides(PARAMS, {"push.lengths": "3,5"})
    with pytest.raises(KnowledgeError, match=r"push lengths are .* arms"):
        knowledge.load(path, fewer)


def test_malformed_records_are_refused() -> None:
    s = PushLengthStats.fresh(P).to_dict()
    s["moves"][0][0][0] = 1  # a move that no count accounts for
    with pytest.raises(ValueError, match="add up"):
        PushLengthStats.from_dict(s)
    with pytest.raises(ValueError, match="out of"):
        PushLengthStats.fresh(P).updated(P.contexts, 0, 1.0, 1.0, (1.0, 0.0), None)


def test_the_pending_decision_keeps_its_arm(tmp_path: Path) -> None:
    req = m.StrategyRequest(term=1, round=2, leader="robot-1", robots=list(ROBOTS),
                            box=m.Pose(x=1.0, y=2.0, theta=0.0), goal=m.GoalPose(x=3.0, y=4.0))
    pending = Pending(req, (3.0, 4.0), 0, None, push_context=FAR, push_arm=5)
    kb = tmp_path / "kb.json"
    save_pending(OrderedDict({(1, 2): pending}), kb)
    back = load_pending(kb)[(1, 2)]
    assert (back.push_context, back.push_arm) == (FAR, 5)


def test_params_refuse_bad_arms() -> None:
    with pytest.raises(ValueError, match="push lengths"):
        PushLengthParams(lengths=())
    with pytest.raises(ValueError, match="approaches"):
        PushLengthParams(approaches=(1.5,))
    assert with_overrides(PARAMS, {"push.approaches": "0.8"}).push.arms == (
        (3.0, 0.8), (5.0, 0.8), (8.0, 0.8), (12.0, 0.8))


# --- the leader ----------------------------------------------------------------------------------

def test_the_leader_pushes_as_long_as_advised_within_its_cap() -> None:
    b = BehaviourParams()
    box, goal = m.Pose(x=0.0, y=0.0, theta=0.0), m.GoalPose(x=400.0, y=0.0)
    assert strategy.step_duration(box, goal, b) == b.push_duration
    assert strategy.step_duration(box, goal, b, longest=8.0) == 8.0
    assert strategy.step_duration(box, goal, b, longest=50.0) == b.max_push
    # Near the goal the approach still times the push, at the advised fraction.
    near = m.GoalPose(x=40.0, y=0.0)
    assert strategy.step_duration(box, near, b, speed=20.0, longest=8.0) == pytest.approx(1.6)
    assert strategy.step_duration(box, near, b, speed=20.0, longest=8.0,
                                  approach=0.9) == pytest.approx(1.8)


def test_advice_carries_the_push_and_old_messages_still_parse() -> None:
    # Logs written before the fields existed hold neither: they parse, as "not said".
    pose = m.Pose(x=1.0, y=2.0, theta=0.0)
    exp = m.Experience(term=1, round=1, source="ga", state=0, assignments=[], reward=1.0,
                       next_state=0, box_before=pose, box_after=pose,
                       goal=m.GoalPose(x=3.0, y=4.0), round_time=2.5)
    old = exp.model_dump(mode="json")
    del old["round_time"]
    assert m.Experience.model_validate(old).round_time is None
    with pytest.raises(ValueError, match="round_time"):
        m.Experience.model_validate({**old, "round_time": -1.0})
    advice = decide(state(), KnowledgeBase.fresh(PARAMS), PARAMS, seed=1)
    sent = advice_message(advice).model_dump(mode="json")
    assert (sent["push_length"], sent["approach"]) == (3.0, 0.8)
    del sent["push_length"], sent["approach"]
    back = m.Advice.model_validate(sent)
    assert back.push_length is None and back.approach is None


def test_rounds_that_turn_the_box_or_go_round_an_obstacle_keep_the_leaders_push() -> None:
    # Every context has learned that the 12 s push saves time; still, a round that must turn
    # the box toward the goal's angle, or aims at a corner round an obstacle, gets the first arm.
    long = P.arms.index((12.0, 0.8))
    s = PushLengthStats.fresh(P)
    for c in range(P.contexts):
        s = taught(s, c, 0, 3.0, 2.0, None, N)
        s = taught(s, c, long, 1.0, 2.0, None, 4 * N)
    kb = dataclasses.replace(KnowledgeBase.fresh(PARAMS), push_lengths=s)
    open_floor = decide(state(), kb, PARAMS, seed=1).push
    assert open_floor is not None and open_floor.arm == long
    turning = decide(state(goal_theta=1.2), kb, PARAMS, seed=1).push
    assert turning is not None and turning.arm == 0 and turning.context % TURNS
    detour = state(obstacles=(Rect(200.0, 200.0, 10.0, 80.0),))  # across the straight way
    around = decide(detour, kb, PARAMS, seed=1)
    assert around.subgoal != detour.goal and around.push is not None and around.push.arm == 0
    both = dataclasses.replace(PARAMS, push=dataclasses.replace(P, turning=True, detours=True))
    turned = decide(state(goal_theta=1.2), kb, both, seed=1).push
    assert turned is not None and turned.arm == long
