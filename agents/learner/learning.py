"""What the learner takes from a finished round: ``learn``, ``learn_rejection``, ``stood``.

Q learns only from what was executed: an RL round under its action, a GA round only when the GA's
formation *is* a catalogue action (``RoundReport.action`` is None otherwise). GA rounds teach the
dynamic model and the arbitrator, and a GA formation that gained ground becomes the seed of the
next GA run in that state (``KnowledgeBase.elites``). A round that never pushed
(:func:`learn_failure`) counts against the arbitrator's record of the source that chose it.
The push length advised learns the round's times and where it left the box
(:mod:`agents.learner.pushlength`).
Each function returns a new knowledge base.

Rewards are learned **per second of push** (:func:`push_rate`): the paper's r = D_{i-1} - D_i
over a round whose push lasts ``PushResponse.duration``, divided by that duration. The paper's
pushes all last one step; the leader's now last 0.2-3 s (long far from the goal, short near it:
issue 13), and the dynamic model predicts one second. Raw per-round rewards made the record of
whichever source was chosen on the long rounds ~3x the other's predictions, and the arbitrator
then kept choosing it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace

from agents.learner import qlearning
from agents.learner.arbitrator import Source
from agents.learner.knowledge import KnowledgeBase
from agents.learner.params import LearnerParams
from agents.learner.pushlength import PushLengthStats
from agents.learner.task import RoundReport, require

__all__ = ["MIN_DURATION", "learn", "learn_failure", "learn_rejection", "push_rate", "stood"]

#: Pushes shorter than this (sim s) count as one step: their reward is taken as it is.
MIN_DURATION = 0.05


def learn(kb: KnowledgeBase, experience: RoundReport, params: LearnerParams) -> KnowledgeBase:
    """Apply one round: Q update (executed action only), dynamic model, arbitrator, GA seed."""
    kb.check(params)
    e = experience
    require(0 <= e.state_bin < kb.shape[0] and 0 <= e.next_state_bin < kb.shape[0],
            f"state bins must be in [0, {kb.shape[0]})")
    require(e.action is None or 0 <= e.action < kb.shape[1],
            f"action must be in [0, {kb.shape[1]})")
    require(math.isfinite(e.reward), "reward must be finite")
    r = push_rate(e)
    q, visits = kb.q, kb.visits
    if e.action is not None:
        q, visits = qlearning.update(kb.q, kb.visits, e.state_bin, e.action, r,
                                     e.next_state_bin, e.done, params.q)
    model = kb.dynamics if e.observation is None else kb.dynamics.update(e.observation,
                                                                         params.dynamics)
    elites = dict(kb.elites)
    if e.chosen == "ga" and e.genes:
        if r > 0:
            elites[e.state_bin] = e.genes
        elif elites.get(e.state_bin) == e.genes:
            del elites[e.state_bin]  # it stopped paying: do not seed with it again
    return replace(kb, q=q, visits=visits, dynamics=model,
                   arbiter=kb.arbiter.updated(e.chosen, r, params.arbiter, e.estimate),
                   rounds=kb.rounds + 1, elites=elites, push_lengths=_push_lengths(kb, e, params),
                   # The leader executed this advice: its contacts could be reached.
                   wall_margin=max(0.0, kb.wall_margin - params.reach.acceptance_step))


def _push_lengths(kb: KnowledgeBase, e: RoundReport, params: LearnerParams
                  ) -> PushLengthStats | None:
    """The advised push length's record learns the round's times and where it left the box."""
    if e.push_context is None or e.push_arm is None or e.round_time is None or (
            e.push_time is None or e.push_next is None or e.goal_distances is None):
        return kb.push_lengths
    return kb.push_stats(params).updated(e.push_context, e.push_arm, e.push_time,
                                         max(0.0, e.round_time - e.push_time),
                                         e.goal_distances, None if e.done else e.push_next)


def push_rate(e: RoundReport) -> float:
    """The round's reward per second of push (the reward itself when no push is known)."""
    obs = e.observation
    if obs is None or obs.duration < MIN_DURATION:
        return e.reward
    return e.reward / obs.duration


def learn_failure(kb: KnowledgeBase, chosen: Source, estimate: float | None,
                  params: LearnerParams) -> KnowledgeBase:
    """A round of our advice that never pushed (a robot Blocked on its way, the assembly timed
    out): it sends no Experience, but it cost the team the round. The arbitrator's record of
    the source that chose it learns that it gained nothing; Q and the dynamic model learn
    nothing (there was no push to learn from)."""
    kb.check(params)
    if estimate is None or not math.isfinite(estimate):
        return kb
    return replace(kb, arbiter=kb.arbiter.failed(chosen, params.arbiter, estimate))


def learn_rejection(kb: KnowledgeBase, params: LearnerParams, standable: bool = True
                    ) -> KnowledgeBase:
    """The leader refused this learner's contact points as unreachable: stand further off.

    Only when the mask had let them through (``standable``: Decision.standable). A refused
    advice with a contact the mask had already ruled out (the one kind: an RL action with no
    usable version beside a wall) says nothing of the margin; counted, those refusals took the
    margin to its cap in training on ``goal-change`` (arbitrator.py says how).
    """
    if not standable:
        return kb
    r = params.reach
    return replace(kb, wall_margin=min(kb.wall_margin + r.rejection_step, r.max_extra_margin))


def stood(kb: KnowledgeBase, betas: Sequence[float]) -> KnowledgeBase:
    """The robots ended a round at contacts ``betas`` (any round, the leader's own too): the
    next decision counts a walk away from them (formation.py)."""
    require(all(math.isfinite(b) for b in betas), "contacts must be finite")
    return replace(kb, formation=tuple(float(b % 1.0) % 1.0 for b in betas))
