"""One decision of the learning/evolution agent: plan, GA, Q lookup, prediction, arbitration.

``decide`` is pure: the same :class:`TaskState`, knowledge base, parameters and seed give the same
:class:`Decision` (the randomness comes from ``numpy.random.default_rng([seed, term, round, k])``:
stream 0 for the GA, stream 1 for exploration and the arbitrator, never global state).
The pieces live in modules of their own: the data (:mod:`agents.learner.task`), the two
proposals (:mod:`agents.learner.proposals`), the cost of walking to new contacts
(:mod:`agents.learner.formation`), the arbitrator (:mod:`agents.learner.arbitrator`) and what a
finished round teaches (:mod:`agents.learner.learning`); this module puts them together and
re-exports their public names, so callers import from one place.

``strategy`` (``boxpush run --strategy``) is ``hybrid`` (the arbitrator chooses), ``ga`` or ``rl``
(that proposal always; both are still computed and logged). When neither proposal is
predicted to gain (:func:`yields`), the hybrid advises no assignments and the leader plans the
round. ``TaskState.stagnant`` > 0 (the box
has barely moved) asks for something else: the GA runs unseeded by the last good strategy and
without the current contacts on a fresh random stream, and the RL takes its next-best action.
``TaskState.unreached`` (contacts robots could not get to since the box last moved) are left out of
both proposals' usable contacts (:func:`agents.learner.reach.leave_out`). Every decision also
advises the round's longest push (:mod:`agents.learner.pushlength`, stream 2), in every mode.
"""

from __future__ import annotations

import numpy as np

from agents.learner import ga
from agents.learner.arbitrator import ArbiterInputs, Arbitration, arbitrate, fixed
from agents.learner.knowledge import KnowledgeBase
from agents.learner.learning import learn, learn_failure, learn_rejection, stood
from agents.learner.params import LearnerParams
from agents.learner.proposals import catalogued, ga_proposal, rl_proposal, seeds, situate
from agents.learner.pushlength import PushLengthChoice, choose, push_context
from agents.learner.reach import leave_out, usable_codes
from agents.learner.task import (
    STRATEGIES,
    Decision,
    GAProposal,
    RLProposal,
    RobotPush,
    RoundReport,
    Strategy,
    TaskState,
    require,
)

__all__ = [
    "STRATEGIES",
    "Decision",
    "GAProposal",
    "RLProposal",
    "RobotPush",
    "RoundReport",
    "Strategy",
    "TaskState",
    "decide",
    "learn",
    "learn_failure",
    "learn_rejection",
    "situate",
    "stood",
    "yields",
]


def decide(state: TaskState, kb: KnowledgeBase, params: LearnerParams, seed: int,
           strategy: Strategy = "hybrid") -> Decision:
    """Plan, evolve, look up, predict and arbitrate one round's cooperation strategy."""
    kb.check(params)
    require(seed >= 0, "seed must be >= 0")
    require(strategy in STRATEGIES, f"strategy must be one of {', '.join(STRATEGIES)}")
    rng_ga, rng_pick, rng_push = (
        np.random.default_rng([seed, state.term, state.round, k, state.stagnant])
        for k in (0, 1, 2))
    target, alpha, s = situate(state, params)
    usable = usable_codes(state.box, state.box_size, state.robot_radius, state.arena,
                          state.obstacles, params.reach.stand_margin + kb.wall_margin,
                          params.reach.approach, ga.CODES)
    usable = leave_out(usable, state.unreached, params.reach.unreached_width, len(state.robots))
    rl_prop = rl_proposal(state, kb, params, target, s, usable, rng_pick)
    ga_prop = ga_proposal(state, kb, params, target, alpha, usable,
                          seeds(state, kb, params, alpha, s, rl_prop.action), rng_ga)
    inputs = ArbiterInputs(ga_prop.prediction.reward, rl_prop.prediction.reward,
                           rl_prop.q_value, rl_prop.visits, params.q.discount, kb.arbiter,
                           ga_prop.factor, rl_prop.factor, rl_prop.standable)
    arb = (arbitrate(inputs, params.arbiter, rng_pick) if strategy == "hybrid"
           else fixed(strategy, inputs, params.arbiter))
    action: int | None
    if arb.choice == "rl":
        action, chosen = rl_prop.action, rl_prop.assignments
    else:
        # A formation cut down to the robots that can stand is no catalogue action as executed.
        whole = len(ga_prop.assignments) == len(state.robots)
        action = catalogued(state, params, ga_prop.genes) if whole else None
        chosen = ga_prop.assignments
    if strategy == "hybrid" and yields(arb, rl_prop.standable):
        action, chosen = None, ()  # the leader plans this round itself (its fallback)
    return Decision(state.term, state.round, seed, target, alpha, s, ga_prop, rl_prop, arb,
                    action, chosen, strategy, int(usable.sum()),
                    push_length(state, kb, params, target, rng_push),
                    all(bool(usable[ga.beta_code(p.beta)]) for p in chosen))


def yields(arb: Arbitration, rl_standable: bool) -> bool:
    """True when neither proposal is worth a round: the GA's value is no gain, and the RL's is
    none either or its contacts cannot be stood at. The hybrid then advises nothing, and the
    leader plans the round itself (agents/robot/plans.py: every robot pushes toward the goal).

    Where this happens is a box against walls: the GA's best formation there is predicted to
    move it nowhere (the pushes a robot can make from the free faces point into a wall or do
    not overcome the floor's friction), and the leader's plan, which pushes with the whole
    team toward the goal and lets the torque turn the box, is what gets it out. Until
    2026-12-25 the hybrid got there by accident: the RL action was taken instead, the leader
    refused it, and the refusal also widened the learner's standing margin (arbitrator.py). On
    ``corner``, headless, seeds 151-180, a fresh learner reached the goal in 16 of 30 without
    this rule and 20 of 30 with it; on paper, obstacles, oriented and goal-change nothing
    changed. ``--strategy ga`` and ``rl`` keep their source's proposal whatever it predicts.
    """
    return arb.ga_value <= 0.0 and (arb.rl_value <= 0.0 or not rl_standable)


def push_length(state: TaskState, kb: KnowledgeBase, params: LearnerParams,
                target: tuple[float, float], rng: np.random.Generator) -> PushLengthChoice:
    """The longest push to advise this round (pushlength.py); round an obstacle or while
    turning the box, the leader's own unless ``PushLengthParams.detours``/``turning``."""
    p = params.push
    context = push_context(state.box, state.goal, state.goal_theta, target, p)
    if (target != state.goal and not p.detours) or (
            context % (len(p.turn_bands) + 1) and not p.turning):
        length, approach = p.arms[0]
        return PushLengthChoice(context, 0, length, approach, False, None,
                                int(kb.push_stats(params).counts[context, 0]))
    return choose(kb.push_stats(params), context, p, rng)
