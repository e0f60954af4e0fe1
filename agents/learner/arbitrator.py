"""The arbitrator of §IV.C: a probabilistic choice between the GA and the RL proposal.

Each source gets a value on the scale of one round's reward (arena units):

* **GA**: the dynamic model's predicted reward of its proposal.
* **RL**: its Q value brought to one round's scale, ``(1 - gamma)·Q`` (Q is a discounted return:
  a steady reward r gives Q = r/(1 - gamma)), trusted by visit count: with ``n`` visits the
  weight is ``n/(n + visit_prior)`` and the rest is the model's prediction of the RL proposal.

Then each value is corrected by the source's own record: the running mean of how far the
realised reward of its rounds fell from the estimate it was chosen on (the residual), weighted
``count/(count + record_prior)``. So a source whose estimates run high is marked down by what they
overshoot, and the choice still follows this round's estimates. (Until issue 13's obstacle runs
the record was the mean *reward* of the source's rounds, blended in: after a few rounds half of
each value was which source had happened to be chosen on the easy rounds, long pushes in open
floor rather than short ones round a corner, and the hybrid took ~2 rounds more than either
source alone.) Last, each value is scaled by the share of its round spent pushing
(``ga_factor``, ``rl_factor``: :func:`agents.learner.formation.round_factor`), relative to the
larger of the two, so the values compare gain per second of round: a proposal that makes the
robots walk to new contacts must gain 1.2 times as much per push (issue 13: the walking, not
the pushing, took most of the time). The probabilities are a two-way softmax at a temperature
proportional to the running mean |reward| (so the arbitrator is scale-free), clipped to
[p_min, 1 - p_min] so that a source whose record went bad can come back. The choice is sampled
with the decision's seeded rng; every input, the temperature and both values are returned (and
logged in every Advice).

Two rules beyond the paper's probabilistic choice:

* (issue 13's review) when one value says the box gains ground and the other says it loses
  ground, the gainer is taken with certainty. The paper's arbitration is probabilistic to keep
  both sources tried, but trying a predicted loss costs a round of the task; exploration is the
  Q-learner's ε-greedy (counted once, not twice).
* (2026-12-24) an RL action the Q-learner has learned from fewer than ``min_visits`` times does
  not overrule the GA (unless the GA's proposal is the predicted loss). Its estimate is then the
  dynamic model's alone: the same model that scores the GA's proposal, taken at the best of the
  16 catalogue actions (so it runs high wherever the model errs: the maximum of noisy
  predictions), and the GA's search started from that very formation. The paper's hybrid has
  the RL bring what it learned; untried, it brings nothing the GA lacks. Measured on the real
  system (30 seeds, fresh knowledge), the hybrid without this rule was behind the GA alone on
  all four scenarios: median +4.2 s on ``paper``, +8.4 on ``obstacles``, +3.7 on
  ``goal-change``, +2.7 on ``oriented`` (one failure). With a knowledge base that has learned
  (``--knowledge``), the choice is the probabilistic one above.
* (2026-12-25) an RL action with a contact the learner's mask says no robot can stand at
  (``rl_standable`` False: reach.py) is never taken over the GA, whose formations keep only
  usable contacts. A catalogue action is a whole team's formation and is not cut down, so next
  to a wall it may have no usable version; the leader then refuses it as unreachable and plans
  the round itself. In 60 headless training episodes of ``goal-change`` every one of the 88
  refusals was such an RL action, and each widened the learner's standing margin
  (``learn_rejection``): it reached its cap of 10, which shut the faces a box in a corner can
  be pushed out from.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any, Literal

import numpy as np

from agents.learner.params import ArbiterParams

__all__ = ["ArbiterInputs", "ArbiterStats", "Arbitration", "Source", "SourceStats", "arbitrate",
           "fixed"]

Source = Literal["ga", "rl"]


@dataclass(frozen=True)
class SourceStats:
    """A running mean over rounds: a source's residuals (realised - estimate), or |reward|."""

    count: int = 0
    mean: float = 0.0

    def updated(self, r: float, rate: float) -> SourceStats:
        """Running mean: exact for the first 1/rate rounds, then exponential (follows change)."""
        n = self.count + 1
        return SourceStats(n, self.mean + (r - self.mean) * max(1.0 / n, rate))


@dataclass(frozen=True)
class ArbiterStats:
    """The arbitrator's memory: each source's record and the overall reward scale."""

    ga: SourceStats = SourceStats()
    rl: SourceStats = SourceStats()
    scale: SourceStats = SourceStats()  #: running mean of |reward| over all rounds

    def updated(self, chosen: Source, r: float, params: ArbiterParams,
                estimate: float | None = None) -> ArbiterStats:
        """After a round: the scale takes the realised reward ``r``; the chosen source's record
        takes ``r - estimate`` (what its value was before the record), when that is known."""
        rate = params.stats_rate
        scale = self.scale.updated(abs(r), rate)
        if estimate is None:
            return ArbiterStats(self.ga, self.rl, scale)
        if chosen == "ga":
            return ArbiterStats(self.ga.updated(r - estimate, rate), self.rl, scale)
        return ArbiterStats(self.ga, self.rl.updated(r - estimate, rate), scale)

    def failed(self, chosen: Source, params: ArbiterParams, estimate: float) -> ArbiterStats:
        """After a round that gained nothing because it never pushed (a robot Blocked, the
        assembly timed out): the chosen source's record takes ``0 - estimate``. The scale,
        a mean of rewards that were pushed for, is left alone."""
        return replace(self.updated(chosen, 0.0, params, estimate), scale=self.scale)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> ArbiterStats:
        """Inverse of ``to_jsonable``."""
        def one(d: Mapping[str, Any]) -> SourceStats:
            mean = float(d["mean"])
            if not math.isfinite(mean) or int(d["count"]) < 0:
                raise ValueError("a source's count must be >= 0 and its mean finite")
            return SourceStats(int(d["count"]), mean)
        return cls(one(data["ga"]), one(data["rl"]), one(data["scale"]))


@dataclass(frozen=True)
class ArbiterInputs:
    """Everything the choice depended on, so a log shows why."""

    ga_predicted: float  #: model-predicted reward of the GA proposal
    rl_predicted: float  #: model-predicted reward of the RL proposal
    rl_q: float  #: Q(s, a) of the RL proposal
    rl_visits: int  #: how often (s, a) was learned from
    discount: float  #: gamma, to bring Q to one round's scale
    stats: ArbiterStats  #: the records at decision time
    ga_factor: float = 1.0  #: share of the GA proposal's round spent pushing (no walk: most)
    rl_factor: float = 1.0  #: the same for the RL proposal (formation.round_factor)
    #: every contact of the RL proposal is one a robot can stand at (reach.py's mask)
    rl_standable: bool = True


@dataclass(frozen=True)
class Arbitration:
    """The arbitrator's output."""

    p_ga: float
    p_rl: float
    choice: Source
    ga_value: float  #: the GA's value after blending (reward units)
    rl_value: float  #: the RL's value after blending
    inputs: ArbiterInputs
    temperature: float = 1.0  #: of the softmax, in reward units
    forced: bool = False  #: no draw: one value predicted a gain and the other a loss, or the
    #: RL action was untried (fewer than ``min_visits``) or not standable, so the GA was taken
    rl_estimate: float = 0.0  #: the RL's estimate before its record (Q trusted by visits, else
    #: the prediction): the base its residual is taken from

    @property
    def ga_estimate(self) -> float:
        """The GA's estimate before its record: its predicted reward."""
        return self.inputs.ga_predicted

    @property
    def estimate(self) -> float:
        """The chosen source's estimate: what its realised reward is compared with."""
        return self.ga_estimate if self.choice == "ga" else self.rl_estimate


def arbitrate(inputs: ArbiterInputs, params: ArbiterParams, rng: np.random.Generator
              ) -> Arbitration:
    """Weigh the two proposals and sample one (one uniform draw from ``rng``)."""
    trust = inputs.rl_visits / (inputs.rl_visits + params.visit_prior)
    rl_estimate = trust * (1.0 - inputs.discount) * inputs.rl_q + (1 - trust) * inputs.rl_predicted
    # Relative factors: values stay on one round's reward scale (the temperature's) and only
    # the proposal that walks where the other does not is marked down.
    top = max(inputs.ga_factor, inputs.rl_factor, 1e-12)
    ga_value = inputs.ga_factor / top * _with_record(inputs.ga_predicted, inputs.stats.ga,
                                                     params.record_prior)
    rl_value = inputs.rl_factor / top * _with_record(rl_estimate, inputs.stats.rl,
                                                     params.record_prior)
    temperature = params.temperature * max(inputs.stats.scale.mean, params.scale_floor)
    z = max(-50.0, min(50.0, (ga_value - rl_value) / temperature))  # exp() must not overflow
    p_ga = min(max(1.0 / (1.0 + math.exp(-z)), params.p_min), 1.0 - params.p_min)
    forced = (ga_value > 0.0) != (rl_value > 0.0)
    if not inputs.rl_standable:  # the leader would refuse it: nothing to learn, a round lost
        p_ga, forced = 1.0, True
    elif forced:
        p_ga = 1.0 if ga_value > 0.0 else 0.0
    elif inputs.rl_visits < params.min_visits:  # untried: nothing learned to set against the GA
        p_ga, forced = 1.0, True
    u = float(rng.random())  # drawn always, so the stream stays aligned
    choice: Source = "ga" if u < p_ga else "rl"
    return Arbitration(p_ga, 1.0 - p_ga, choice, ga_value, rl_value, inputs, temperature, forced,
                       rl_estimate)


def fixed(source: Source, inputs: ArbiterInputs, params: ArbiterParams) -> Arbitration:
    """No choice (``--strategy ga`` or ``rl``): ``source`` with certainty, values still logged."""
    arb = arbitrate(inputs, params, np.random.default_rng(0))
    p_ga = 1.0 if source == "ga" else 0.0
    return Arbitration(p_ga, 1.0 - p_ga, source, arb.ga_value, arb.rl_value, inputs,
                       arb.temperature, True, arb.rl_estimate)


def _with_record(estimate: float, record: SourceStats, prior: float) -> float:
    """Correct an estimate by the source's mean residual, trusted as its count grows."""
    w = record.count / (record.count + prior)
    return estimate + w * record.mean
