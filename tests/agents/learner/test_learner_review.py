"""One test (or a few) per finding of the learner's review (issue 13); each failed before its fix.

* eq. 4's guards and spread must not make pushes cancel: the fitness optimum pushes with nearly
  the robots' whole force along the goal direction, diagonal headings included;
* a seeded GA reaches the neighbourhood of the exhaustive optimum;
* Q-learning files an outcome only under the action that was executed;
* the arbitrator never executes a proposal predicted to lose ground over one predicted to gain;
* the dynamic model's prior is of the order of what a push really does;
* the arbitrator's inputs and temperature are in every Advice (its choice can be recomputed);
* stagnation asks for a different strategy; contacts the leader cannot reach are avoided and a
  rejection is learned from; an oriented goal asks for the rotation still needed.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import statistics

import numpy as np
import pytest

from agents.learner import ga, qlearning
from agents.learner.agent import advice_message
from agents.learner.arbitrator import ArbiterInputs, ArbiterStats, SourceStats, arbitrate
from agents.learner.decide import RoundReport, TaskState, decide, learn, learn_rejection
from agents.learner.dynamics import DynamicModel, predict
from agents.learner.knowledge import KnowledgeBase
from agents.learner.params import ArbiterParams, GAParams, LearnerParams
from world.geometry import DEFAULT_PUSH_CONE, robot_positions
from world.scenario import Defaults

PARAMS = LearnerParams()
GA = GAParams()
SIZE, RADIUS = (60.0, 40.0), Defaults.ROBOT_RADIUS
ROBOTS = ("robot-1", "robot-2", "robot-3")
DIAGONALS = (30, 45, 60, 120, 135, 150, 210, 225, 240, 300, 315, 330)


def tables() -> ga.Tables:
    return ga.tables(SIZE, RADIUS, 3, DEFAULT_PUSH_CONE, GA.clash_penalty)


def lut_toward(heading_deg: float) -> np.ndarray:
    a = math.radians(heading_deg)
    return ga.goal_lut(tables(), np.array([math.cos(a), math.sin(a)]), True)


def exhaustive(t: ga.Tables, lut: np.ndarray) -> tuple[float, tuple[int, ...]]:
    """The best eq. 4 fitness over every formation of a coarse grid (θ codes 0, 4, …, 28 and
    even β codes: 128 genes per robot, 341 376 unordered formations), by brute force."""
    genes = [k for k in range(ga.CODES * ga.CODES) if (k >> 5) % 4 == 0 and k % 2 == 0]
    combos = np.array(list(itertools.combinations(genes, 3)), dtype=np.int64)
    b = combos & (ga.CODES - 1)
    codes = np.column_stack([combos, (b[:, 0] * ga.CODES + b[:, 1]) * ga.CODES + b[:, 2]])
    fit = ga.fitness(t, lut, codes, GA)
    best = int(fit.argmax())
    return float(fit[best]), tuple(int(g) for g in combos[best])


def along(lut: np.ndarray, genes: tuple[int, ...]) -> float:
    """The fraction of the robots' combined force that pushes along the goal direction."""
    return float(lut[0, list(genes)].sum())


def state(**changes: object) -> TaskState:
    base = TaskState(box=(200.0, 150.0, 0.4), box_size=SIZE, goal=(340.0, 60.0), robots=ROBOTS,
                     robot_radius=RADIUS, max_force=Defaults.MAX_FORCE, arena=(400.0, 400.0),
                     term=2, round=5)
    return dataclasses.replace(base, **changes)  # type: ignore[arg-type]


# --- eq. 4: the spread/torque balance ------------------------------------------------------------

@pytest.mark.parametrize("heading", DIAGONALS)
def test_fitness_optimum_pushes_with_nearly_full_force_on_diagonal_headings(heading: int) -> None:
    lut = lut_toward(heading)
    _, genes = exhaustive(tables(), lut)
    assert along(lut, genes) >= 0.9
    assert abs(float(lut[2, list(genes)].sum())) <= 0.05  # ... and a small torque


def test_fitness_optimum_on_axis_headings_loses_little_to_the_spread_term() -> None:
    fractions = [along(lut, exhaustive(tables(), lut)[1])
                 for lut in (lut_toward(h) for h in (0, 90, 180, 270))]
    assert min(fractions) >= 0.85


# --- the GA: seeded, it reaches the optimum's neighbourhood -------------------------------------

def test_seeded_ga_reaches_the_exhaustive_optimum_neighbourhood() -> None:
    t = tables()
    cat = qlearning.catalogue(SIZE, RADIUS, 3, DEFAULT_PUSH_CONE, PARAMS.q.n_actions, GA)
    ratios = []
    for k, heading in enumerate(range(7, 360, 29)):
        lut = lut_toward(heading)
        best, _ = exhaustive(t, lut)
        a = qlearning.nearest_action(math.radians(heading), PARAMS.q.n_actions)
        seed = ga.genes_of(t, cat.theta[a], cat.beta[a])
        result = ga.evolve(t, lut, GA, np.random.default_rng(k), seeds=(seed,))
        ratios.append(result.fitness / best)
    assert statistics.median(ratios) >= 0.9
    assert min(ratios) >= 0.7


def test_seeds_enter_the_first_generation() -> None:
    t, lut = tables(), lut_toward(40)
    _, genes = exhaustive(t, lut)
    result = ga.evolve(t, lut, dataclasses.replace(GA, generations=0),
                       np.random.default_rng(0), seeds=(genes,))
    assert result.fitness >= exhaustive(t, lut)[0] * (1 - 1e-9)


# --- Q-learning: only executed actions ----------------------------------------------------------

def _ga_favoured() -> KnowledgeBase:
    kb = KnowledgeBase.fresh(PARAMS)
    return dataclasses.replace(kb, arbiter=ArbiterStats(ga=SourceStats(500, 30.0),
                                                        rl=SourceStats(500, -30.0),
                                                        scale=SourceStats(500, 20.0)))


def test_a_ga_round_is_not_filed_under_a_catalogue_action_it_was_not() -> None:
    kb = _ga_favoured()
    d = next(d for d in (decide(state(round=r), kb, PARAMS, 3) for r in range(40))
             if d.choice == "ga")
    cat = qlearning.catalogue(SIZE, RADIUS, 3, DEFAULT_PUSH_CONE, PARAMS.q.n_actions, GA)
    executed = sorted((round(a.beta, 6), round(a.theta, 6)) for a in d.assignments)
    catalogued = [sorted(zip(np.round(cat.beta[i], 6).tolist(), np.round(cat.theta[i], 6).tolist(),
                             strict=True)) for i in range(PARAMS.q.n_actions)]
    assert executed not in catalogued  # the GA found its own formation ...
    after = learn(kb, RoundReport(d.state_bin, d.action, "ga", 15.0, d.state_bin), PARAMS)
    assert int(after.visits.sum()) == 0  # ... so no catalogue action's Q may take its reward
    assert np.array_equal(after.q, kb.q)
    assert after.rounds == kb.rounds + 1  # the round still counts (model, arbitrator)


def test_an_rl_round_updates_exactly_its_own_entry() -> None:
    kb = KnowledgeBase.fresh(PARAMS)
    d = decide(state(), kb, PARAMS, 3, strategy="rl")
    assert d.choice == "rl" and d.action == d.rl.action
    after = learn(kb, RoundReport(d.state_bin, d.action, "rl", 15.0, d.state_bin), PARAMS)
    assert np.flatnonzero(after.visits).tolist() == [d.state_bin * PARAMS.q.n_actions + d.action]


def test_an_unvisited_state_proposes_the_action_toward_the_goal() -> None:
    d = decide(state(), KnowledgeBase.fresh(PARAMS), PARAMS, 3, strategy="rl")
    heading = math.atan2(math.sin(d.rl.heading - d.alpha), math.cos(d.rl.heading - d.alpha))
    assert d.rl.explored or abs(heading) <= 2 * math.pi / PARAMS.q.n_actions  # a neighbour


# --- the arbitrator ------------------------------------------------------------------------------

@pytest.mark.parametrize(("ga_pred", "rl_pred"), [(8.0, -3.0), (-3.0, 8.0), (0.5, -40.0)])
def test_arbitrator_never_prefers_a_predicted_loss_over_a_predicted_gain(
        ga_pred: float, rl_pred: float) -> None:
    gainer = "ga" if ga_pred > 0 else "rl"
    for seed in range(300):
        arb = arbitrate(ArbiterInputs(ga_pred, rl_pred, 0.0, 0, 0.9, ArbiterStats()),
                        ArbiterParams(), np.random.default_rng(seed))
        assert arb.choice == gainer


def test_advice_carries_what_recomputes_the_arbitrators_choice() -> None:
    kb = dataclasses.replace(KnowledgeBase.fresh(PARAMS), arbiter=ArbiterStats(
        ga=SourceStats(3, 12.0), rl=SourceStats(4, 9.0), scale=SourceStats(7, 10.0)))
    advice = advice_message(decide(state(), kb, PARAMS, 5))
    a = advice.arbitration
    assert advice.temperature > 0
    stats = ArbiterStats(SourceStats(int(a["ga_count"]), a["ga_mean"]),
                         SourceStats(int(a["rl_count"]), a["rl_mean"]),
                         SourceStats(int(a["scale_count"]), a["scale_mean"]))
    again = arbitrate(ArbiterInputs(a["ga_predicted"], a["rl_predicted"], a["rl_q"],
                                    int(a["rl_visits"]), a["discount"], stats,
                                    a["ga_factor"], a["rl_factor"], bool(a["rl_standable"])),
                      ArbiterParams(), np.random.default_rng(0))
    assert again.p_ga == pytest.approx(advice.p_ga)
    assert again.temperature == pytest.approx(advice.temperature)


# --- the dynamic model's prior ------------------------------------------------------------------

def test_prior_predicts_a_full_push_of_the_order_a_real_round_moves() -> None:
    # Three paper runs: a round at the full combined force gains ~20 units (fit 28·f - 8).
    full = 3 * Defaults.MAX_FORCE
    p = predict(DynamicModel.prior(PARAMS.dynamics), (full, 0.0), 0.0, 1.0,
                (100.0, 100.0, 0.0), SIZE, (300.0, 100.0), None, 0.0)
    assert 8.0 <= p.reward <= 60.0
    weak = predict(DynamicModel.prior(PARAMS.dynamics), (0.2 * full, 0.0), 0.0, 1.0,
                   (100.0, 100.0, 0.0), SIZE, (300.0, 100.0), None, 0.0)
    assert 0.0 <= weak.reward < p.reward / 3  # below a third of the force the box barely moves


# --- stagnation, unreachable contacts, orientation ------------------------------------------------

def test_stagnation_gets_a_different_strategy() -> None:
    kb = KnowledgeBase.fresh(PARAMS)
    calm = decide(state(), kb, PARAMS, 3, strategy="rl")
    stuck = decide(state(stagnant=2), kb, PARAMS, 3, strategy="rl")
    assert stuck.rl.action != calm.rl.action
    ga_calm = decide(state(), kb, PARAMS, 3, strategy="ga")
    ga_stuck = decide(state(stagnant=2), kb, PARAMS, 3, strategy="ga")
    assert ga_stuck.assignments != ga_calm.assignments


def _outside(s: TaskState, beta: float, margin: float) -> bool:
    x, y, th = s.box
    p = robot_positions(np.array([beta]), s.box_size, s.robot_radius)[0]
    wx = x + math.cos(th) * p[0] - math.sin(th) * p[1]
    wy = y + math.sin(th) * p[0] + math.cos(th) * p[1]
    m = s.robot_radius + margin
    return not (m <= wx <= s.arena[0] - m and m <= wy <= s.arena[1] - m)


def test_no_proposal_stands_a_robot_outside_the_walls() -> None:
    # The box hugs the left wall; the goal is to the right, so the natural pushes come from the
    # left face, where no robot fits.
    s = state(box=(38.0, 200.0, 0.0), goal=(300.0, 200.0))
    for strategy in ("ga", "rl"):
        d = decide(s, KnowledgeBase.fresh(PARAMS), PARAMS, 1, strategy=strategy)
        assert not any(_outside(s, a.beta, 0.0) for a in d.assignments), strategy
        assert d.ga.prediction.reward > 0 or strategy == "rl"


def test_a_rejected_contact_is_learned_from() -> None:
    kb = KnowledgeBase.fresh(PARAMS)
    after = learn_rejection(kb, PARAMS)
    assert after.wall_margin > kb.wall_margin
    s = state(box=(50.0, 200.0, 0.0), goal=(300.0, 200.0))
    d = decide(s, after, PARAMS, 1, strategy="ga")
    assert not any(_outside(s, a.beta, after.wall_margin) for a in d.assignments)


def test_an_oriented_goal_asks_for_the_rotation_still_needed() -> None:
    kb = KnowledgeBase.fresh(PARAMS)
    turn = decide(state(goal_theta=0.4 + math.radians(60)), kb, PARAMS, 2, strategy="ga")
    back = decide(state(goal_theta=0.4 - math.radians(60)), kb, PARAMS, 2, strategy="ga")
    square = decide(state(goal_theta=0.4), kb, PARAMS, 2, strategy="ga")
    scale = 3 * Defaults.MAX_FORCE * 0.5 * math.hypot(*SIZE)
    assert turn.ga.torque > 0.05 * scale and back.ga.torque < -0.05 * scale
    assert abs(square.ga.torque) < 0.05 * scale
    assert turn.ga.prediction.rotation > 0


def test_strategy_modes_fix_the_choice() -> None:
    kb = KnowledgeBase.fresh(PARAMS)
    for r in range(20):
        assert decide(state(round=r), kb, PARAMS, 1, strategy="ga").choice == "ga"
        assert decide(state(round=r), kb, PARAMS, 1, strategy="rl").choice == "rl"
