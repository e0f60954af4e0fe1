"""The two proposals of one decision: the GA's formation and the Q-learner's catalogue action.

Each proposal comes with the dynamic model's prediction of the round (``predict_push``), which
the arbitrator compares and which also ranks the Q-learner's candidates (:func:`rl_proposal`).
The GA starts from seeds (:func:`seeds`): the RL proposal, the catalogue actions either side of
the goal's direction, the robots' current contacts and the last formation that paid off in this
state, so the paper's "RL expedites GA" holds. Reward and states are taken relative to the
subgoal (:func:`situate`); when that is the final goal and it has an angle, the GA's torque term
aims at the rotation still needed (:func:`torque_target`).

Where a proposal would make the robots walk to new contacts, its value is scaled by the round
time that costs (:mod:`agents.learner.formation`): issue 13's logs showed that walking round the
box takes 4-6 s of sim time against a push of 1-3 s, so a formation that gains a little more per
push but must be walked to loses ground per second. The GA's proposal is therefore the better,
per second of round, of the GA's best and the robots' current contacts re-aimed (the paper
is silent on the cost of changing strategies; its rounds assume the robots are at hand).

A GA formation leaves out the robots whose genes put them where no robot can stand (they push
nothing in its fitness); the leader would refuse the whole Advice for them. A catalogue action
stays a whole team's formation, since Q learns it as one.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from agents.learner import formation, ga, qlearning
from agents.learner.dynamics import ExpectedResponse, predict
from agents.learner.knowledge import KnowledgeBase
from agents.learner.params import GAParams, LearnerParams
from agents.learner.task import GAProposal, RLProposal, RobotPush, TaskState
from world.geometry import Point, alpha_of, state_bin
from world.paths import subgoal

__all__ = [
    "assign",
    "catalogue",
    "catalogued",
    "current_codes",
    "ga_proposal",
    "predict_push",
    "rl_proposal",
    "seeds",
    "situate",
    "tables",
    "torque_target",
]


def situate(state: TaskState, params: LearnerParams) -> tuple[Point, float, int]:
    """(subgoal, alpha, state bin) of a state: what the decision aims at and the Q state."""
    clearance = 0.5 * math.hypot(*state.box_size) + 2.0 * state.robot_radius
    target = subgoal(state.box[:2], state.goal, state.obstacles, state.arena, clearance,
                     0.5 * min(state.box_size), params.planner)
    alpha = alpha_of(state.box, target)
    return target, alpha, state_bin(alpha, params.q.n_bins)


def torque_target(state: TaskState, target: Point, params: LearnerParams) -> float:
    """Γ*: the normalised torque toward the goal's angle (0 when none is asked for yet)."""
    if state.goal_theta is None or target != state.goal:
        return 0.0
    # A rectangle turned by a half turn is the same box: turn the shorter way, modulo pi.
    needed = math.remainder(state.goal_theta - state.box[2], math.pi)
    g = params.ga
    return max(-g.max_torque_target, min(g.max_torque_target, g.torque_per_radian * needed))


def seeds(state: TaskState, kb: KnowledgeBase, params: LearnerParams, alpha: float, s: int,
          rl_action: int) -> list[tuple[int, ...]]:
    """The GA's first members: the RL proposal, the catalogue actions either side of alpha and
    (unless the box is stuck with it) the last GA strategy that paid off in this state."""
    n = params.q.n_actions
    below = math.floor(alpha % (2 * math.pi) / (2 * math.pi / n)) % n
    actions = dict.fromkeys([rl_action, below, (below + 1) % n])
    genes = catalogue_genes(state, params)
    found = [genes[a] for a in actions]
    elite = kb.elites.get(s)
    if elite is not None and len(elite) == len(state.robots) and not state.stagnant:
        found.insert(0, elite)
    return found


def tables(state: TaskState, params: LearnerParams) -> ga.Tables:
    """The GA's lookup tables for this box, robot size and team."""
    return ga.tables(state.box_size, state.robot_radius, len(state.robots), params.push_cone,
                     params.ga.clash_penalty)


def catalogue(state: TaskState, params: LearnerParams) -> qlearning.Catalogue:
    """The Q-learner's catalogue of formations for this box, robot size and team."""
    return qlearning.catalogue(state.box_size, state.robot_radius, len(state.robots),
                               params.push_cone, params.q.n_actions, params.ga)


def catalogue_genes(state: TaskState, params: LearnerParams) -> tuple[tuple[int, ...], ...]:
    """The GA's genes of every catalogue action (the catalogue's formations as GA seeds)."""
    return _catalogue_genes(state.box_size, state.robot_radius, len(state.robots),
                            params.push_cone, params.q.n_actions, params.ga)


@functools.lru_cache(maxsize=16)
def _catalogue_genes(size: tuple[float, float], radius: float, n_robots: int, push_cone: float,
                     n_actions: int, ga_params: GAParams) -> tuple[tuple[int, ...], ...]:
    # Like the tables and the catalogue it is made from, fixed per geometry: made once, where
    # every decision made it again (the seeds' three, and all 16 to name a GA formation's
    # action: a tenth of a decision).
    t = ga.tables(size, radius, n_robots, push_cone, ga_params.clash_penalty)
    cat = qlearning.catalogue(size, radius, n_robots, push_cone, n_actions, ga_params)
    return tuple(ga.genes_of(t, cat.theta[a], cat.beta[a]) for a in range(n_actions))


@functools.lru_cache(maxsize=16)
def _sorted_actions(genes: tuple[tuple[int, ...], ...]) -> dict[tuple[int, ...], int]:
    """Each catalogue formation, robots sorted, to its (first) action."""
    found: dict[tuple[int, ...], int] = {}
    for a, g in enumerate(genes):
        found.setdefault(tuple(sorted(g)), a)
    return found


def current_codes(state: TaskState, kb: KnowledgeBase, usable: NDArray[np.bool_]
                  ) -> tuple[int, ...] | None:
    """The β codes where the robots stand now, if they may stay there: none while the box is
    stagnant (it asks for something else) or when a contact is no longer usable."""
    codes = formation.codes_of(kb.formation, len(state.robots))
    if codes is None or state.stagnant or not all(bool(usable[c]) for c in codes):
        return None
    return codes


def ga_proposal(state: TaskState, kb: KnowledgeBase, params: LearnerParams, target: Point,
                alpha: float, usable: NDArray[np.bool_], seeded: Sequence[tuple[int, ...]],
                rng: np.random.Generator) -> GAProposal:
    """The GA's best formation, or the current contacts re-aimed when that gains more per
    second of round (both seeded into the GA's first generation)."""
    t = tables(state, params)
    at_goal = math.dist(state.box[:2], target) < 1e-9  # no direction to aim at: cos θ := 0
    toward = np.zeros(2) if at_goal else np.array([math.cos(alpha), math.sin(alpha)])
    aim = torque_target(state, target, params)
    lut = ga.goal_lut(t, toward, state.max_force > 0, aim, usable if usable.any() else None)
    here = current_codes(state, kb, usable)
    stay = None if here is None else formation.stay_genes(t, lut, here, params.ga)
    seeded = list(seeded) if stay is None else [stay[0], *seeded]
    result = ga.evolve(t, lut, params.ga, rng, seeded)
    best = _ga_candidate(state, kb, params, t, target, result.genes, result.fitness, usable)
    kept = False
    if stay is not None:
        other = _ga_candidate(state, kb, params, t, target, stay[0], stay[1], usable)
        if other[2].reward * other[3] > best[2].reward * best[3]:
            best, kept = other, True
    genes, fit, prediction, factor, (fx, fy, tq) = best
    thetas, betas = t.theta[list(genes)].tolist(), t.beta[list(genes)].tolist()
    return GAProposal(assign(state, thetas, betas, usable), fit, result.generations,
                      result.repaired and not kept, (fx, fy), tq, prediction, genes,
                      len(seeded), aim, kept, factor)


def _ga_candidate(state: TaskState, kb: KnowledgeBase, params: LearnerParams, t: ga.Tables,
                  target: Point, genes: Sequence[int], fit: float, usable: NDArray[np.bool_]
                  ) -> tuple[tuple[int, ...], float, ExpectedResponse, float,
                             tuple[float, float, float]]:
    """(genes, fitness, prediction, round factor, wrench) of one GA formation."""
    n, idx = len(state.robots), list(genes)
    # Only the robots that can stand where their genes put them push (assign leaves out the
    # others): the GA's fitness counts the others as nothing, and so does the prediction.
    pushing = [g for g in idx if usable[g & (ga.CODES - 1)]] or idx
    fx, fy, tq = (t.wrench[pushing].sum(axis=0) * (n * state.max_force)).tolist()
    tq *= t.half_diagonal
    walks = formation.walk(kb.formation, t.beta[idx].tolist(), params.formation)
    return (tuple(int(g) for g in genes), float(fit),
            predict_push(state, kb, params, target, (fx, fy), tq),
            formation.round_factor(walks, params.formation), (fx, fy, tq))


def rl_proposal(state: TaskState, kb: KnowledgeBase, params: LearnerParams, target: Point,
                s: int, usable: NDArray[np.bool_], rng: np.random.Generator) -> RLProposal:
    """The Q-learner's action: ε-greedy over Q trusted by visits (else the model's prediction),
    per second of round (an action whose formation the robots stand in needs no walk)."""
    cat = catalogue(state, params)
    wrench = cat.wrench * state.max_force
    preds = [predict_push(state, kb, params, target, (float(w[0]), float(w[1])), float(w[2]))
             for w in wrench]
    predicted = np.array([p.reward for p in preds])
    visits = kb.visits[s].astype(np.float64)
    trust = visits / (visits + params.arbiter.visit_prior)
    factor = formation.round_factors(
        formation.walks(kb.formation, cat.beta, params.formation), params.formation)
    value = (trust * (1.0 - params.q.discount) * kb.q[s] + (1.0 - trust) * predicted) * factor
    codes = np.rint(np.mod(cat.beta, 1.0) * ga.CODES).astype(np.int64) % ga.CODES
    # A catalogue action is a whole team's formation, and Q learns what it gained as such: so
    # it is never cut down to the robots that can stand (the GA's formations are). Against
    # the walls, with no action whose contacts are all usable, the leader refuses the RL
    # proposal and plans the round itself.
    allowed = usable[codes].all(axis=1)
    a, explored = qlearning.choose_ranked(value, allowed, predicted > 0, params.q.exploration,
                                          rng, skip=min(state.stagnant, 1))
    fx, fy, tq = wrench[a].tolist()
    return RLProposal(a, float(cat.heading[a]), float(kb.q[s, a]), int(kb.visits[s, a]),
                      explored, assign(state, cat.theta[a].tolist(), cat.beta[a].tolist()),
                      (fx, fy), tq, preds[a], float(value[a]), float(factor[a]),
                      bool(allowed[a]))


def catalogued(state: TaskState, params: LearnerParams, genes: Sequence[int]) -> int | None:
    """The catalogue action whose formation the GA's genes are (robots interchangeable)."""
    return _sorted_actions(catalogue_genes(state, params)).get(tuple(sorted(genes)))


def assign(state: TaskState, thetas: Sequence[float], betas: Sequence[float],
           usable: NDArray[np.bool_] | None = None) -> tuple[RobotPush, ...]:
    """Robot i of the request pushes the i-th (theta, beta) at full force.

    A robot whose contact is not ``usable`` (no robot can stand there) is left out, unless that
    would leave none: it pushes nothing in the GA's fitness, and the leader refuses a whole
    Advice with a contact nobody can get to. (A box in a corner had every round's Advice
    refused: with two faces against the walls, the GA's best formations parked the robots it
    had no use for on those faces.)
    """
    pushes = tuple(RobotPush(r, th, b, state.max_force)
                   for r, th, b in zip(state.robots, thetas, betas, strict=True))
    if usable is None:
        return pushes
    codes = [ga.beta_code(b) for b in betas]
    kept = tuple(p for p, c in zip(pushes, codes, strict=True) if usable[c])
    return kept or pushes


def predict_push(state: TaskState, kb: KnowledgeBase, params: LearnerParams, target: Point,
                 force: Point, torque: float) -> ExpectedResponse:
    """The dynamic model's forecast of a push of net ``force`` and ``torque`` this round."""
    # Orientation only counts at the final goal: a waypoint has no angle to reach.
    theta = state.goal_theta if target == state.goal else None
    return predict(kb.dynamics, force, torque, state.push_duration, state.box, state.box_size,
                   target, theta, params.q.orientation_weight)
