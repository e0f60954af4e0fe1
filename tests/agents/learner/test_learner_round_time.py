"""Issue 13, second pass: the learner counts a round's time, not only its push.

Each test failed on the code before its fix:

* a proposal that makes the robots walk to new contacts is worth less per second of round than
  one that keeps them where they stand (``formation``), in the GA's choice, the Q-learner's
  ranking and the arbitrator;
* the robots' current contacts, re-aimed, are kept while they still push toward the goal, and
  left when they cannot (or when the box is stagnant);
* rewards are learned per second of push, so a long round does not inflate its source's record
  or its Q value;
* ``decide.py`` was split into modules with one job each, re-exported from ``decide``.
"""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest

from agents.learner import decide as decide_module
from agents.learner import formation, ga
from agents.learner.arbitrator import ArbiterInputs, ArbiterStats, arbitrate
from agents.learner.decide import RoundReport, TaskState, decide, learn, stood
from agents.learner.dynamics import PushResponse
from agents.learner.knowledge import KnowledgeBase
from agents.learner.learning import push_rate
from agents.learner.params import ArbiterParams, FormationParams, GAParams, LearnerParams
from world.geometry import DEFAULT_PUSH_CONE
from world.scenario import Defaults

PARAMS = LearnerParams()
FORMATION = FormationParams()
SIZE, RADIUS = (60.0, 40.0), Defaults.ROBOT_RADIUS
ROBOTS = ("robot-1", "robot-2", "robot-3")


def state(**changes: object) -> TaskState:
    base = TaskState(box=(200.0, 200.0, 0.0), box_size=SIZE, goal=(350.0, 200.0), robots=ROBOTS,
                     robot_radius=RADIUS, max_force=Defaults.MAX_FORCE, arena=(400.0, 400.0),
                     term=1, round=3)
    return dataclasses.replace(base, **changes)  # type: ignore[arg-type]


def contacts(d: object) -> list[float]:
    return sorted(round(a.beta % 1.0, 6) for a in d.assignments)  # type: ignore[attr-defined]


#: Three contacts on the box's -x face (β codes 14, 16, 18 of 32): they push the box along +x.
BEHIND = (14 / 32, 16 / 32, 18 / 32)


# --- formation: what a walk costs ----------------------------------------------------------------

def test_a_walk_to_new_contacts_costs_a_share_of_the_round() -> None:
    stay, walk = formation.round_factor(False, FORMATION), formation.round_factor(True, FORMATION)
    assert 0.0 < walk < stay <= 1.0
    # 3 s push and 1 s overhead; the furthest walk charged 1.6 s: it must gain 1.4x.
    assert stay / walk == pytest.approx(1.4)
    quarter = formation.round_factor(0.5, FORMATION)  # a quarter of the way round: 0.8 s
    assert walk < quarter < stay and stay / quarter == pytest.approx(1.2)


def test_a_walk_is_charged_by_how_far_the_furthest_robot_goes() -> None:
    here = [0.1, 0.5, 0.9]
    assert formation.walk(here, [0.9, 0.1, 0.5], FORMATION) == 0.0  # the same, re-matched
    assert formation.walk(here, [0.1, 0.5, 0.85], FORMATION) == pytest.approx(0.1)
    # Best matching 0.9 → 0.1, 0.1 → 0.4, 0.5 → 0.5: the longest walk 0.3 of the perimeter.
    assert formation.walk(here, [0.1, 0.5, 0.4], FORMATION) == pytest.approx(0.6)
    far = formation.walk([0.0, 0.02, 0.04], [0.5, 0.52, 0.54], FORMATION)
    assert far == pytest.approx(0.96)  # everyone to the far side: 0.48 for the furthest
    assert formation.walk([0.0], [0.5], FORMATION) == pytest.approx(1.0)  # the longest there is
    assert formation.walk([], [0.1], FORMATION) == 1.0  # nowhere known: the longest
    near = formation.round_factor(formation.walk(here, [0.1, 0.5, 0.85], FORMATION), FORMATION)
    assert formation.round_factor(far, FORMATION) < near < formation.round_factor(0.0, FORMATION)


def test_the_walk_is_the_best_matching_for_any_team_size() -> None:
    # Against every order of the targets (n!), for teams of 1-7 robots, some targets near the
    # current contacts (across beta = 0 too), some anywhere.
    def gap(a: float, b: float) -> float:
        d = abs(a - b) % 1.0
        return min(d, 1.0 - d)

    rng = np.random.default_rng(7)
    for trial in range(140):
        n = 1 + trial % 7
        here = rng.random(n).tolist()
        there = (np.mod(here + rng.normal(0.0, 0.1, n), 1.0) if trial % 2
                 else rng.random(n)).tolist()
        best = min(max(gap(c, b) for c, b in zip(here, order, strict=True))
                   for order in itertools.permutations(there))
        expected = 0.0 if best <= FORMATION.tolerance else min(1.0, 2.0 * best)
        assert formation.walk(here, there, FORMATION) == pytest.approx(expected)


def test_a_large_team_shifted_across_beta_zero_barely_walks() -> None:
    # Twelve robots, every one a step of 0.03 along: sorting alone matched the robot at 0.995
    # to the target at 0.005's neighbour on the far side and charged a whole walk.
    here = [(0.995 + k / 12) % 1.0 for k in range(12)]
    there = [(b + 0.03) % 1.0 for b in here]
    assert formation.walk(here, there, FORMATION) == pytest.approx(0.06)


def test_moved_matches_contacts_whichever_robot_stands_where() -> None:
    assert not formation.moved([0.1, 0.5, 0.9], [0.9, 0.1, 0.5], FORMATION)
    assert not formation.moved([0.999, 0.5], [0.001, 0.5], FORMATION)  # across β = 0
    assert formation.moved([0.1, 0.5, 0.9], [0.1, 0.5, 0.7], FORMATION)
    assert formation.moved([], [0.1, 0.5], FORMATION)  # nowhere known: count the walk


def test_stay_genes_keep_the_contacts_and_aim_them() -> None:
    t = ga.tables(SIZE, RADIUS, 3, DEFAULT_PUSH_CONE, GAParams().clash_penalty)
    assert formation.codes_of(BEHIND, 3) == (14, 16, 18)
    assert formation.codes_of((0.5, 0.5, 0.1), 3) is None  # two robots on one code
    codes = formation.codes_of((11 / 32, 16 / 32, 21 / 32), 3)  # round the -x face: a triangle
    assert codes is not None
    lut = ga.goal_lut(t, np.array([math.cos(0.3), math.sin(0.3)]), True)  # 17 deg off +x
    genes, fit = formation.stay_genes(t, lut, codes, GAParams())
    assert tuple(g & (ga.CODES - 1) for g in genes) == codes
    normal = [(ga.CODES // 2) << 5 | c for c in codes]  # every robot along its face's normal
    combo = (codes[0] * ga.CODES + codes[1]) * ga.CODES + codes[2]
    assert fit > float(ga.fitness(t, lut, np.array([[*normal, combo]]), GAParams())[0])


# --- the decision keeps the robots where they stand while that pays ---------------------------

def test_the_current_contacts_are_kept_while_they_push_toward_the_goal() -> None:
    kb = stood(KnowledgeBase.fresh(PARAMS), BEHIND)
    d = decide(state(), kb, PARAMS, 7)
    assert d.ga.kept and contacts(d.ga) == sorted(round(b, 6) for b in BEHIND)
    assert d.ga.factor == pytest.approx(formation.round_factor(False, FORMATION))
    assert d.ga.prediction.reward > 15.0  # nearly the whole force along +x


def test_contacts_that_cannot_push_toward_the_goal_are_left() -> None:
    kb = stood(KnowledgeBase.fresh(PARAMS), BEHIND)
    d = decide(state(goal=(50.0, 200.0)), kb, PARAMS, 7)  # the goal is behind them now
    assert not d.ga.kept and contacts(d.ga) != sorted(round(b, 6) for b in BEHIND)
    assert d.ga.prediction.reward > 15.0


def test_a_stagnant_box_leaves_the_current_contacts() -> None:
    kb = stood(KnowledgeBase.fresh(PARAMS), BEHIND)
    assert not decide(state(stagnant=1), kb, PARAMS, 7).ga.kept


def test_the_q_learner_prefers_the_action_the_robots_stand_in() -> None:
    fresh = decide(state(), KnowledgeBase.fresh(PARAMS), PARAMS, 7)
    # Stand the robots in the formation of another catalogue action that still pushes along +x.
    from agents.learner.proposals import catalogue
    cat = catalogue(state(), PARAMS)
    near = [a for a in range(PARAMS.q.n_actions)
            if a != fresh.rl.action and math.cos(cat.heading[a]) > 0.9]
    assert near
    kb = stood(KnowledgeBase.fresh(PARAMS), cat.beta[near[0]].tolist())
    d = decide(state(), kb, PARAMS, 7)
    assert not d.rl.explored
    assert d.rl.action == near[0] and d.rl.factor > fresh.rl.factor


def test_the_arbitrator_marks_down_the_proposal_that_walks() -> None:
    stay, walk = formation.round_factor(False, FORMATION), formation.round_factor(True, FORMATION)
    # Equal predictions: the one that walks loses (it was a coin flip before) ... (an RL action
    # drawn at all: an untried one never overrules the GA, so the rule is off here)
    wins = [arbitrate(ArbiterInputs(18.0, 18.0, 0.0, 0, 0.9, ArbiterStats(), walk, stay),
                      ArbiterParams(min_visits=0), np.random.default_rng(k)).choice
            for k in range(50)]
    assert wins.count("rl") >= 45
    # ... and when neither walks the values stay on one round's scale.
    same = arbitrate(ArbiterInputs(18.0, 12.0, 0.0, 0, 0.9, ArbiterStats(), walk, walk),
                     ArbiterParams(), np.random.default_rng(0))
    assert same.ga_value == pytest.approx(18.0) and same.rl_value == pytest.approx(12.0)


# --- rewards per second of push ------------------------------------------------------------------

def _report(reward: float, duration: float) -> RoundReport:
    obs = PushResponse((9900.0, 0.0), 0.0, duration, (reward, 0.0), 0.0, SIZE)
    return RoundReport(0, 0, "rl", reward, 0, observation=obs, estimate=12.0)


def test_rewards_are_learned_per_second_of_push() -> None:
    assert push_rate(_report(60.0, 3.0)) == pytest.approx(20.0)
    long = learn(KnowledgeBase.fresh(PARAMS), _report(60.0, 3.0), PARAMS)
    short = learn(KnowledgeBase.fresh(PARAMS), _report(20.0, 1.0), PARAMS)
    assert long.q[0, 0] == pytest.approx(short.q[0, 0])
    # The record: 20 per second realised against an estimate of 12 per second.
    assert long.arbiter.rl.mean == pytest.approx(short.arbiter.rl.mean) == pytest.approx(8.0)


# --- decide.py split ---------------------------------------------------------------------------

def test_decide_is_split_into_modules_and_reexports_their_names() -> None:
    import inspect

    from agents.learner import learning, proposals, task
    assert decide_module.TaskState is task.TaskState
    assert decide_module.learn is learning.learn and decide_module.situate is proposals.situate
    for module in (decide_module, task, proposals, learning, formation):
        assert len(inspect.getsource(module).splitlines()) < 250, module.__name__
