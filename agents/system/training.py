"""``boxpush train``: K episodes of the headless loop into one knowledge base, and the curve.

Episode k runs seed ``first_seed + k`` with the knowledge learned so far, and saves the base
(atomically, :func:`agents.learner.knowledge.save`) after every episode, so ``--knowledge FILE``
accumulates across episodes and across training sessions. The learning curve, one point per
episode: success, rounds and sim time to the goal, mean reward per round, and Q coverage (the
visited fraction of the Q table, and the entries visited in that episode).

Training explores: its episodes let the arbitrator draw an RL action the Q-learner has not yet
learned from (``ArbiterParams.min_visits`` 0), as the paper's learner does, so Q learns from
its own actions, and it tries every push length a few times per context before it trusts the
best one (:mod:`agents.learner.pushlength`). Everywhere else (the holdout below, every real
run) an untried RL action does not overrule the GA (:mod:`agents.learner.arbitrator`):
training is where trying costs nothing but time, and a base trained without it learned nearly
nothing (Q coverage 0.04 after 60 `paper` episodes against 0.22).

Then the trained base is compared with a fresh one on ``holdout`` seeds that training never saw
(the same seeds for both; each episode still learns as it goes, as a real run does): the median
rounds of each and the reduction. Written to ``DIR/curve.json`` and ``DIR/curve.png``.
"""

from __future__ import annotations

import dataclasses
import json
import statistics
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from agents.learner import knowledge
from agents.learner.decide import Strategy
from agents.learner.knowledge import KnowledgeBase
from agents.learner.params import LearnerParams
from agents.system.headless import HeadlessResult, run_headless
from world.scenario import Scenario, resolve

__all__ = ["TrainPlan", "plot_curve", "train"]


@dataclass(frozen=True)
class TrainPlan:
    """What to train."""

    scenario: Scenario
    episodes: int
    knowledge: Path
    out: Path
    strategy: Strategy = "hybrid"
    first_seed: int = 1
    holdout: int = 20  #: seeds after the training seeds, for trained vs untrained


def _point(k: int, seed: int, r: HeadlessResult, before: KnowledgeBase,
           after: KnowledgeBase) -> dict[str, Any]:
    return {"episode": k + 1, "seed": seed, "success": r.success, "rounds": r.rounds,
            "time_to_goal": r.time_to_goal, "sim_time": r.sim_time,
            "reward_per_round": statistics.fmean(r.rewards) if r.rewards else None,
            "q_coverage": float((after.visits > 0).mean()),
            "q_entries_this_episode": int(((after.visits - before.visits) > 0).sum()),
            "choices": r.choices}


def train(plan: TrainPlan, on_episode: Callable[[dict[str, Any]], None] | None = None
          ) -> dict[str, Any]:
    """Run the plan; returns (and writes) the curve and the holdout comparison."""
    params = LearnerParams()
    exploring = exploring_params(params)
    kb = knowledge.load(plan.knowledge, params)
    curve = []
    for k in range(plan.episodes):
        seed = plan.first_seed + k
        result, learned = run_headless(_resolved(plan, seed), kb, exploring, plan.strategy, seed)
        learned = dataclasses.replace(learned, episodes=learned.episodes + 1)
        curve.append(_point(k, seed, result, kb, learned))
        kb = learned
        knowledge.save(kb, plan.knowledge)
        if on_episode is not None:
            on_episode(curve[-1])
    holdout = _compare(plan, kb, params)
    report = {"scenario_seed_first": plan.first_seed, "strategy": plan.strategy,
              "episodes": plan.episodes, "knowledge": str(plan.knowledge), "curve": curve,
              "holdout": holdout}
    plan.out.mkdir(parents=True, exist_ok=True)
    (plan.out / "curve.json").write_text(json.dumps(report, indent=2), encoding="utf-8")
    plot_curve(report, plan.out / "curve.png")
    return report


#: Training's chance of a random push length once each has been tried (pushlength.py).
PUSH_EXPLORE = 0.2


def exploring_params(params: LearnerParams) -> LearnerParams:
    """``params`` for training episodes: untried RL actions may be drawn against the GA, and
    every push length is tried before the best known is trusted."""
    return dataclasses.replace(
        params, arbiter=dataclasses.replace(params.arbiter, min_visits=0),
        push=dataclasses.replace(params.push, explore=max(params.push.explore, PUSH_EXPLORE)))


def _resolved(plan: TrainPlan, seed: int) -> Any:
    return resolve(plan.scenario.model_copy(update={"seed": seed}))


def _compare(plan: TrainPlan, trained: KnowledgeBase, params: LearnerParams) -> dict[str, Any]:
    """Fresh vs trained on seeds training never used (each starts from its base)."""
    seeds = range(plan.first_seed + plan.episodes, plan.first_seed + plan.episodes + plan.holdout)
    out: dict[str, Any] = {"seeds": [seeds.start, seeds.stop - 1] if plan.holdout else []}
    for name, base in (("untrained", KnowledgeBase.fresh(params)), ("trained", trained)):
        results = [run_headless(_resolved(plan, s), base, params, plan.strategy, s)[0]
                   for s in seeds]
        ok = [r for r in results if r.success]
        out[name] = {"success": len(ok), "episodes": len(results),
                     "rounds_median": statistics.median([r.rounds for r in ok]) if ok else None,
                     "time_median": statistics.median([r.time_to_goal or 0.0 for r in ok])
                     if ok else None}
    u, t = out["untrained"]["rounds_median"], out["trained"]["rounds_median"]
    out["rounds_reduction"] = None if not u or t is None else 1.0 - t / u
    return out


def plot_curve(report: dict[str, Any], path: Path) -> Path:
    """Four panels against the episode: rounds, time to goal, reward per round, Q coverage."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    curve = report["curve"]
    x = [p["episode"] for p in curve]
    panels = (("rounds", "rounds to goal"), ("time_to_goal", "sim time to goal (s)"),
              ("reward_per_round", "reward per round"), ("q_coverage", "Q coverage"))
    fig, axes = plt.subplots(2, 2, figsize=(9, 6))
    for ax, (key, label) in zip(axes.ravel(), panels, strict=True):
        y = np.array([np.nan if p[key] is None else float(p[key]) for p in curve])
        ax.plot(x, y, ".", alpha=0.5)
        if len(y) >= 5:  # a running median over 5 episodes shows the trend through the noise
            run = [np.nanmedian(y[max(0, i - 4):i + 1]) for i in range(len(y))]
            ax.plot(x, run, "-")
        ax.set_xlabel("episode")
        ax.set_ylabel(label)
    fig.suptitle(f"learning curve ({report['strategy']}, {report['episodes']} episodes)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
