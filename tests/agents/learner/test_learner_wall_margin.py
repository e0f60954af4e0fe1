"""Issue 13: the standing margin learned from the leader's rejections narrows again.

It only grew before: fifty training episodes on ``obstacles`` left it at its cap, and the
trained learner could no longer stand near the obstacles (agents/learner/params.py,
``ReachParams.acceptance_step``).
"""

from __future__ import annotations

import dataclasses

import pytest

from agents.learner.decide import RoundReport, learn, learn_rejection
from agents.learner.knowledge import KnowledgeBase
from agents.learner.params import LearnerParams

PARAMS = LearnerParams()
ROUND = RoundReport(state_bin=0, action=None, chosen="ga", reward=10.0, next_state_bin=0)


def test_a_rejection_widens_the_margin_and_executed_advice_narrows_it() -> None:
    kb = learn_rejection(KnowledgeBase.fresh(PARAMS), PARAMS)
    assert kb.wall_margin == pytest.approx(PARAMS.reach.rejection_step)
    narrowed = learn(kb, ROUND, PARAMS)
    assert narrowed.wall_margin == pytest.approx(
        PARAMS.reach.rejection_step - PARAMS.reach.acceptance_step)
    assert learn(KnowledgeBase.fresh(PARAMS), ROUND, PARAMS).wall_margin == 0.0  # never < 0


def test_the_margin_settles_where_rejections_balance_acceptances() -> None:
    # One round in twenty refused (under the balance of one in 11): the margin stays at about
    # one step, far below its cap; one in five refused (over it): it climbs to the cap.
    kb = KnowledgeBase.fresh(PARAMS)
    for k in range(500):
        kb = learn_rejection(kb, PARAMS) if k % 20 == 0 else learn(kb, ROUND, PARAMS)
    assert kb.wall_margin <= PARAMS.reach.rejection_step + 1e-9
    for k in range(500):
        kb = learn_rejection(kb, PARAMS) if k % 5 == 0 else learn(kb, ROUND, PARAMS)
    assert kb.wall_margin > PARAMS.reach.max_extra_margin - PARAMS.reach.rejection_step
    # Every round refused: it reaches the cap, as before.
    for _ in range(50):
        kb = learn_rejection(kb, PARAMS)
    assert kb.wall_margin == pytest.approx(PARAMS.reach.max_extra_margin)


def test_acceptance_step_zero_keeps_the_old_ratchet() -> None:
    params = dataclasses.replace(PARAMS, reach=dataclasses.replace(PARAMS.reach,
                                                                   acceptance_step=0.0))
    kb = learn_rejection(KnowledgeBase.fresh(params), params)
    assert learn(kb, ROUND, params).wall_margin == kb.wall_margin
