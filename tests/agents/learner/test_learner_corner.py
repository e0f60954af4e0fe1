"""A box against the walls: what the learner advises when its proposals cannot help.

Headless training on ``goal-change`` showed two faults (agents/learner/arbitrator.py and
decide.py say more): the arbitrator took RL actions whose contacts its own mask had ruled out,
so the leader refused every one of them; and each refusal widened the standing margin, until
the faces a cornered box is pushed out from were shut. Now such an RL action is never taken,
such a refusal teaches nothing, and when neither proposal is predicted to gain the hybrid
leaves the round to the leader's plan.
"""

from __future__ import annotations

import dataclasses
from collections import OrderedDict
from pathlib import Path

import numpy as np
import pytest

from agents.learner.agent import advice_message
from agents.learner.arbitrator import ArbiterInputs, ArbiterStats, Arbitration, arbitrate
from agents.learner.decide import TaskState, decide, learn_rejection, yields
from agents.learner.knowledge import KnowledgeBase
from agents.learner.params import ArbiterParams, LearnerParams
from agents.learner.pending import Pending, PendingError, load_pending, pending_path, save_pending
from protocol import messages as m

PARAMS = LearnerParams()
#: Training's parameters: an RL action is weighed whatever its visit count.
TRAINING = dataclasses.replace(PARAMS, arbiter=dataclasses.replace(PARAMS.arbiter, min_visits=0))
ROBOTS = ("robot-1", "robot-2", "robot-3")


def cornered(box: tuple[float, float, float] = (31.0, 375.0, 0.0), **changes: object
             ) -> TaskState:
    """A 60 x 40 box with its left face on the wall and its top face 5 units from the other."""
    s = TaskState(box=box, box_size=(60.0, 40.0), goal=(300.0, 100.0), robots=ROBOTS,
                  robot_radius=8.0, max_force=3300.0, arena=(400.0, 400.0), term=1, round=3)
    return dataclasses.replace(s, **changes)  # type: ignore[arg-type]


def trusting_q(kb: KnowledgeBase, state_bin: int, value: float = 500.0) -> KnowledgeBase:
    """A base whose Q-learner has learned, often, that every action of this state pays well."""
    q, visits = kb.q.copy(), kb.visits.copy()
    q[state_bin, :], visits[state_bin, :] = value, 50
    return dataclasses.replace(kb, q=q, visits=visits)


# --- the arbitrator ------------------------------------------------------------------------------

def test_an_rl_action_no_robot_can_stand_for_never_overrules_the_ga() -> None:
    rng = np.random.default_rng(4)
    for ga_pred in (-20.0, 0.0, 5.0, 40.0):
        i = ArbiterInputs(ga_pred, 60.0, 900.0, 80, 0.9, ArbiterStats(), rl_standable=False)
        a = arbitrate(i, ArbiterParams(min_visits=0), rng)
        assert (a.choice, a.p_ga, a.forced) == ("ga", 1.0, True)
    # The same inputs with a standable action: the RL is taken (it is predicted to gain, the
    # GA's -20 to lose).
    i = ArbiterInputs(-20.0, 60.0, 900.0, 80, 0.9, ArbiterStats())
    assert arbitrate(i, ArbiterParams(min_visits=0), rng).choice == "rl"


def test_in_a_corner_a_trusted_rl_action_with_no_standable_contacts_is_not_advised() -> None:
    s = cornered()
    kb = KnowledgeBase.fresh(PARAMS)
    kb = trusting_q(kb, decide(s, kb, TRAINING, 1).state_bin)
    d = decide(s, kb, TRAINING, 1)
    assert not d.rl.standable  # no catalogue action has all three contacts free of the walls
    assert d.arbitration.rl_value > 0.0 >= d.arbitration.ga_value  # it was the RL's, before
    assert d.choice == "ga" and d.assignments == ()  # and neither gains: the leader plans it
    # Away from the walls the same trusted Q is followed as before.
    free, fresh = cornered((200.0, 200.0, 0.0)), KnowledgeBase.fresh(PARAMS)
    kb = trusting_q(fresh, decide(free, fresh, TRAINING, 1).state_bin)
    d = decide(free, kb, TRAINING, 1)
    assert d.rl.standable and d.choice == "rl" and len(d.assignments) == len(ROBOTS)


# --- what a refusal teaches ----------------------------------------------------------------------

def test_a_refusal_of_contacts_the_mask_had_ruled_out_leaves_the_margin_alone() -> None:
    kb = KnowledgeBase.fresh(PARAMS)
    assert learn_rejection(kb, PARAMS, standable=False).wall_margin == 0.0
    assert learn_rejection(kb, PARAMS, standable=True).wall_margin == pytest.approx(
        PARAMS.reach.rejection_step)
    assert learn_rejection(kb, PARAMS).wall_margin == pytest.approx(  # the default: it counts
        PARAMS.reach.rejection_step)


def test_a_decision_says_whether_its_contacts_were_ones_the_mask_allowed() -> None:
    kb = KnowledgeBase.fresh(PARAMS)
    assert decide(cornered((200.0, 200.0, 0.0)), kb, PARAMS, 1, "ga").standable
    # An arena the box nearly fills: no robot can stand anywhere, the GA's formation is kept
    # whole (assign), and the decision says that its contacts were not ones the mask allowed.
    boxed = cornered((35.0, 25.0, 0.0), arena=(70.0, 50.0))
    d = decide(boxed, kb, PARAMS, 1, "ga")
    assert d.usable == 0 and len(d.assignments) == len(ROBOTS) and not d.standable


def test_the_pending_decision_keeps_whether_it_was_standable(tmp_path: Path) -> None:
    req = m.StrategyRequest(term=1, round=2, leader="robot-1", robots=list(ROBOTS),
                            box=m.Pose(x=1.0, y=2.0, theta=0.0), goal=m.GoalPose(x=3.0, y=4.0))
    kb = tmp_path / "kb.json"
    save_pending(OrderedDict({(1, 2): Pending(req, (3.0, 4.0), 0, None, standable=False)}), kb)
    assert load_pending(kb)[(1, 2)].standable is False
    # A file written before the field: its refusals count, as they did then.
    old = Pending(req, (3.0, 4.0), 0, None).to_dict()
    del old["standable"]
    assert Pending.from_dict(old).standable is True
    pending_path(kb).write_text('[{"request": ' + req.model_dump_json() + ', "subgoal": [3, 4],'
                                ' "state_bin": 0, "action": null, "standable": "no"}]')
    with pytest.raises(PendingError, match="standable"):
        load_pending(kb)


# --- leaving the round to the leader -------------------------------------------------------------

def test_the_hybrid_leaves_a_round_no_proposal_gains_to_the_leader() -> None:
    kb, corner = KnowledgeBase.fresh(PARAMS), cornered((31.0, 369.0, 0.0))
    d = decide(corner, kb, PARAMS, 1)
    assert d.arbitration.ga_value <= 0.0 and d.arbitration.rl_value <= 0.0
    assert yields(d.arbitration, d.rl.standable) and d.assignments == () and d.action is None
    advice = advice_message(d)
    assert advice.assignments == [] and advice.arbitration["yielded"] == 1.0
    assert m.Advice.model_validate_json(advice.model_dump_json()) == advice
    # The fixed modes keep their source's formation whatever it predicts.
    for mode in ("ga", "rl"):
        fixed = decide(corner, kb, PARAMS, 1, mode)
        assert fixed.assignments and advice_message(fixed).arbitration["yielded"] == 0.0
    # A box in the open with a gain predicted: advised as ever.
    open_floor = decide(cornered((200.0, 200.0, 0.0)), kb, PARAMS, 1)
    assert not yields(open_floor.arbitration, open_floor.rl.standable)
    assert len(open_floor.assignments) == len(ROBOTS)


def test_yields_needs_both_sources_without_a_gain() -> None:
    def arb(ga: float, rl: float) -> Arbitration:
        i = ArbiterInputs(ga, rl, 0.0, 0, 0.9, ArbiterStats())
        return arbitrate(i, ArbiterParams(min_visits=0), np.random.default_rng(0))

    assert yields(arb(-1.0, -1.0), True)
    assert yields(arb(0.0, 5.0), False)  # the RL's gain cannot be stood for
    assert not yields(arb(0.0, 5.0), True)
    assert not yields(arb(3.0, -1.0), False)
