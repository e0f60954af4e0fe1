"""One decision end to end: determinism, valid output, learning, and a closed loop on a toy box."""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from agents.learner.decide import (
    RobotPush,
    RoundReport,
    TaskState,
    decide,
    learn,
    situate,
    yields,
)
from agents.learner.dynamics import PushResponse
from agents.learner.knowledge import KnowledgeBase, KnowledgeError
from agents.learner.params import LearnerParams, QParams
from agents.learner.qlearning import reward
from world.geometry import feasible
from world.paths import Rect

PARAMS = LearnerParams()
ROBOTS = ("robot-1", "robot-2", "robot-3")


def state(**changes: object) -> TaskState:
    base = TaskState(box=(200.0, 150.0, 0.4), box_size=(60.0, 40.0), goal=(340.0, 60.0),
                     robots=ROBOTS, robot_radius=10.0, max_force=3300.0, arena=(400.0, 400.0),
                     term=2, round=5)
    return dataclasses.replace(base, **changes)  # type: ignore[arg-type]


def test_same_request_and_seed_give_the_same_decision() -> None:
    kb = KnowledgeBase.fresh(PARAMS)
    a, b = decide(state(), kb, PARAMS, 11), decide(state(), kb, PARAMS, 11)
    assert a == b
    assert json.dumps(a.to_dict(), allow_nan=False) == json.dumps(b.to_dict(), allow_nan=False)
    others = {decide(state(), kb, PARAMS, s).ga.assignments for s in range(5)}
    others |= {decide(state(round=r), kb, PARAMS, 11).ga.assignments for r in range(5)}
    assert len(others) > 1  # the seed and the round feed the rng


def test_decision_is_a_valid_command() -> None:
    d = decide(state(), KnowledgeBase.fresh(PARAMS), PARAMS, 3)
    assert (d.term, d.round) == (2, 5)
    assert d.choice in ("ga", "rl")
    assert d.assignments == (d.ga.assignments if d.choice == "ga" else d.rl.assignments)
    for proposal in (d.ga.assignments, d.rl.assignments):
        assert [a.robot for a in proposal] == list(ROBOTS)
        beta = np.array([a.beta for a in proposal])
        theta = np.array([a.theta for a in proposal])
        assert ((beta >= 0) & (beta < 1)).all() and feasible(beta, theta, (60.0, 40.0)).all()
        assert all(a.force == 3300.0 for a in proposal)
    assert d.subgoal == (340.0, 60.0) and 0 <= d.state_bin < 16
    assert d.ga.prediction.reward > 0  # the GA pushes toward the goal under the prior model
    assert d.arbitration.p_ga + d.arbitration.p_rl == pytest.approx(1.0)


@pytest.mark.parametrize("case", ["goal at centre", "zero force", "obstacle", "two robots",
                                  "five robots", "goal angle"])
def test_degenerate_and_varied_requests_stay_finite(case: str) -> None:
    options: dict[str, dict[str, object]] = {
        "goal at centre": {"goal": (200.0, 150.0)},
        "zero force": {"max_force": 0.0},
        "obstacle": {"obstacles": (Rect(270.0, 105.0, 15.0, 15.0),)},
        "two robots": {"robots": ROBOTS[:2]},
        "five robots": {"robots": (*ROBOTS, "robot-4", "robot-5"), "robot_radius": 4.0},
        "goal angle": {"goal_theta": 1.0},
    }
    s = state(**options[case])
    d = decide(s, KnowledgeBase.fresh(PARAMS), PARAMS, 1)
    json.dumps(d.to_dict(), allow_nan=False)  # raises on NaN/inf anywhere
    if case in ("goal at centre", "zero force"):  # nothing can gain: the leader plans it
        assert d.assignments == () and yields(d.arbitration, d.rl.standable)
    else:
        assert len(d.assignments) == len(s.robots)
    if case == "obstacle":
        assert d.subgoal != s.goal


def test_learn_updates_every_part_and_leaves_the_old_base_alone() -> None:
    kb = KnowledgeBase.fresh(PARAMS)
    d = decide(state(), kb, PARAMS, 0)
    obs = PushResponse((100.0, 0.0), 5.0, 1.0, (8.0, 0.5), 0.01, (60.0, 40.0))
    exp = RoundReport(d.state_bin, d.action, d.choice, 4.0, d.state_bin, False, obs,
                      estimate=d.arbitration.estimate)
    kb2 = learn(kb, exp, PARAMS)
    assert kb2.q[d.state_bin, d.action] != 0 and kb2.visits.sum() == 1 and kb2.rounds == 1
    assert kb2.dynamics.observations == 1
    assert getattr(kb2.arbiter, d.choice).count == 1
    # The record holds the residual of the reward per second of push against the estimate.
    assert getattr(kb2.arbiter, d.choice).mean == pytest.approx(4.0 - d.arbitration.estimate)
    assert kb.visits.sum() == 0 and kb.rounds == 0  # immutable
    assert RoundReport.from_dict(exp.to_dict()) == exp
    with pytest.raises(ValueError, match="action"):
        learn(kb, dataclasses.replace(exp, action=99), PARAMS)


def test_requests_are_validated_and_round_trip() -> None:
    s = state(obstacles=(Rect(1.0, 2.0, 1.5, 2.0, 0.25),), goal_theta=0.5)
    assert TaskState.from_dict(json.loads(json.dumps(s.to_dict()))) == s
    for bad in ({"robots": ("a",)}, {"robots": ("a", "a")}, {"max_force": -1.0},
                {"box": (math.nan, 0.0, 0.0)}, {"round": -1}, {"box_size": (0.0, 1.0)}):
        with pytest.raises(ValueError):
            state(**bad)
    with pytest.raises(ValueError, match="seed"):
        decide(state(), KnowledgeBase.fresh(PARAMS), PARAMS, -1)


def test_a_knowledge_base_of_the_wrong_shape_is_refused() -> None:
    other = LearnerParams(q=QParams(n_bins=8))
    with pytest.raises(KnowledgeError, match="8 x 16"):
        decide(state(), KnowledgeBase.fresh(PARAMS), other, 0)


def toy_step(s: TaskState, d_assign: tuple[RobotPush, ...], gain: float) -> TaskState:
    """A frictionless toy box that moves gain·F·τ and turns like the model's prior."""
    pushes = [(a.theta, a.beta, a.force) for a in d_assign]
    obs = PushResponse.from_round(pushes, s.box_size, s.box, s.box, 1.0, PARAMS.push_cone)
    x, y, th = s.box
    dx, dy = gain * obs.force[0], gain * obs.force[1]
    turn = gain * obs.torque / ((60.0**2 + 40.0**2) / 12)
    c, si = math.cos(th), math.sin(th)
    return dataclasses.replace(s, box=(x + c * dx - si * dy, y + si * dx + c * dy, th + turn),
                               round=s.round + 1)


GAIN = 0.15 * 50.0 / 3300.0  # units per force·s: the prior's is 28/9900, about 1.25x this


def test_closed_loop_moves_the_box_to_the_goal_and_learns() -> None:
    kb, s = KnowledgeBase.fresh(PARAMS), state(box=(80.0, 320.0, 0.0), round=0)
    start = math.dist(s.box[:2], s.goal)
    executed = 0
    for _ in range(80):  # ~30 rounds needed at this gain
        d = decide(s, kb, PARAMS, 5)
        nxt = toy_step(s, d.assignments, GAIN)  # not the model's prior gain: it must learn
        r = reward(math.dist(s.box[:2], d.subgoal), math.dist(nxt.box[:2], d.subgoal))
        pushes = [(a.theta, a.beta, a.force) for a in d.assignments]
        obs = PushResponse.from_round(pushes, s.box_size, s.box, nxt.box, 1.0, PARAMS.push_cone)
        done = math.dist(nxt.box[:2], s.goal) < 10.0
        kb = learn(kb, RoundReport(d.state_bin, d.action, d.choice, r, situate(nxt, PARAMS)[2],
                                  done, obs), PARAMS)
        executed += d.action is not None
        s = nxt
        if done:
            break
    assert math.dist(s.box[:2], s.goal) < 10.0 < start
    # Full pushes make |F|·τ and τ nearly collinear, so gain and intercept trade off; what
    # must be learned is the travel they predict for a full push.
    k_f, c_f = kb.dynamics.translation.coef
    full = 3 * 3300.0
    assert k_f * full + c_f == pytest.approx(GAIN * full, rel=0.05)
    assert kb.visits.sum() == executed and kb.rounds > 0  # Q: executed actions only


def test_same_decision_in_a_fresh_process() -> None:
    """No hidden process state (hash seeds, cache order): another interpreter agrees exactly."""
    code = ("import json; from agents.learner.decide import TaskState, decide; "
            "from agents.learner.knowledge import KnowledgeBase; "
            "from agents.learner.params import LearnerParams; "
            "s = TaskState.from_dict(json.loads(input())); p = LearnerParams(); "
            "print(json.dumps(decide(s, KnowledgeBase.fresh(p), p, 11).to_dict()))")
    s = state(obstacles=(Rect(270.0, 105.0, 15.0, 15.0),))
    out = subprocess.run([sys.executable, "-c", code], input=json.dumps(s.to_dict()),
                         capture_output=True, text=True, check=True, timeout=60,
                         env={"PYTHONHASHSEED": "123", "PATH": ""})
    mine = decide(s, KnowledgeBase.fresh(PARAMS), PARAMS, 11).to_dict()
    assert json.loads(out.stdout) == json.loads(json.dumps(mine))


@pytest.mark.parametrize("robots", [ROBOTS, tuple(f"robot-{i}" for i in range(1, 7))])
def test_every_catalogue_formation_is_named_by_its_action_in_any_robot_order(
        robots: tuple[str, ...]) -> None:
    """The genes of the catalogue are made once per geometry; they are the GA's genes of each
    action's formation, and a formation is found again whatever order its robots come in."""
    from agents.learner import ga
    from agents.learner.proposals import catalogue, catalogue_genes, catalogued, tables

    s = state(robots=robots)
    t, cat, genes = tables(s, PARAMS), catalogue(s, PARAMS), catalogue_genes(s, PARAMS)
    assert catalogue_genes(s, PARAMS) is genes
    assert len(genes) == PARAMS.q.n_actions
    rng = np.random.default_rng(0)
    assert len({tuple(sorted(g)) for g in genes}) == len(genes)  # no two actions alike
    for a, g in enumerate(genes):
        assert g == ga.genes_of(t, cat.theta[a], cat.beta[a])
        assert catalogued(s, PARAMS, [g[i] for i in rng.permutation(len(g))]) == a
    assert catalogued(s, PARAMS, [0] * len(robots)) is None  # a formation of its own


def _codes(assignments: tuple[RobotPush, ...] | list[RobotPush]) -> set[int]:
    return {round(a.beta * 32) % 32 for a in assignments}


@pytest.mark.parametrize("seed", range(6))
def test_contacts_a_robot_could_not_get_to_are_left_out_of_both_proposals(seed: int) -> None:
    # Issue 13, obstacles seed 18: after a timeout at a contact on the wall side of the box,
    # both sources proposed it (or its neighbour) again, three timeouts in a row.
    kb = KnowledgeBase.fresh(PARAMS)
    first = decide(state(), kb, PARAMS, seed)
    failed = [a.beta for a in first.ga.assignments[:1] + first.rl.assignments[:1]]
    again = decide(state(unreached=tuple(failed)), kb, PARAMS, seed)
    near = {(round(b * 32) + k) % 32 for b in failed for k in (-1, 0, 1)}
    assert not _codes(again.ga.assignments) & near
    assert not _codes(again.rl.assignments) & near
    assert again.usable < first.usable


def test_when_every_usable_contact_failed_the_learner_still_proposes_one() -> None:
    everything = tuple(k / 32 for k in range(32))
    d = decide(state(unreached=everything), KnowledgeBase.fresh(PARAMS), PARAMS, 1)
    assert d.usable == decide(state(), KnowledgeBase.fresh(PARAMS), PARAMS, 1).usable
    assert len(d.assignments) == len(ROBOTS)


def test_unreached_contacts_round_trip_and_must_be_finite() -> None:
    s = state(unreached=(0.25, 0.5))
    assert TaskState.from_dict(json.loads(json.dumps(s.to_dict()))) == s
    with pytest.raises(ValueError, match="finite"):
        state(unreached=(math.nan,))


@pytest.mark.parametrize("box", [(31.0, 369.0, 0.0), (22.0, 356.0, -1.64), (369.0, 31.0, 0.2),
                                 (200.0, 21.0, 0.0)])
@pytest.mark.parametrize("seed", range(4))
def test_a_box_against_the_walls_gets_no_contact_nobody_can_stand_at(
        box: tuple[float, float, float], seed: int) -> None:
    # The leader refuses a whole Advice with such a contact: a box in a corner had every
    # round's advice refused, because the GA parked the robots it had no use for there.
    from agents.learner.reach import usable_codes

    s = state(box=box, goal=(200.0, 200.0))
    usable = usable_codes(s.box, s.box_size, s.robot_radius, s.arena, s.obstacles,
                          PARAMS.reach.stand_margin, PARAMS.reach.approach, 32)
    d = decide(s, KnowledgeBase.fresh(PARAMS), PARAMS, seed, "ga")
    assert d.ga.assignments, "at least one robot pushes"
    assert all(usable[c] for c in _codes(d.ga.assignments))
    assert len({a.robot for a in d.ga.assignments}) == len(d.ga.assignments)
    if len(d.ga.assignments) < len(ROBOTS):  # cut down: no catalogue action as executed
        assert d.action is None
    # The Q-learner's catalogue formations stay whole (Q learns them as such).
    assert len(d.rl.assignments) == len(ROBOTS)
