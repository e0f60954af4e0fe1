"""``boxpush plot FILE.mcap -o DIR``: the run's learning, as four figures.

* ``distance.png`` — the box's distance to the goal over sim time (true poses), goal changes
  marked;
* ``choices.png`` — per round, which strategy the leader used: GA, RL or its own plan;
* ``arbitrator.png`` — per round, the arbitrator's probabilities p(GA) and p(RL);
* ``reward.png`` — per round, the reward the chosen proposal predicted against the reward the
  round earned (the leader's ``Experience``).
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from matplotlib.axes import Axes

from agents.tools.story import Story, goal_changes

__all__ = ["FIGURES", "plot_all"]

FIGURES = ("distance.png", "choices.png", "arbitrator.png", "reward.png")
_SOURCES = ("ga", "rl", "leader")


def plot_all(story: Story, folder: Path) -> list[Path]:
    """Write the four figures into ``folder``; their paths."""
    if not story.truth:
        raise ValueError(f"run {story.run}: the log has no GroundTruth: nothing to plot")
    folder.mkdir(parents=True, exist_ok=True)
    makers = (_distance, _choices, _arbitrator, _reward)
    paths = []
    for name, make in zip(FIGURES, makers, strict=True):
        fig, ax = plt.subplots(figsize=(6, 3.2), dpi=80)
        make(ax, story)
        ax.grid(alpha=0.3)
        fig.tight_layout()
        fig.savefig(folder / name)
        plt.close(fig)
        paths.append(folder / name)
    return paths


def _distance(ax: Axes, story: Story) -> None:
    t = [x.header.sim_time for x in story.truth]
    d = [math.dist((x.box.x, x.box.y), (x.goal.x, x.goal.y)) for x in story.truth]
    ax.plot(t, d, color="black")
    for when, _ in goal_changes(story)[1:]:
        ax.axvline(when, color="red", ls="--", lw=1)
        ax.annotate(f"goal change {when:.1f} s", (when, max(d)), fontsize=8, color="red")
    ax.set_xlabel("sim time (s)")
    ax.set_ylabel("distance to goal")
    ax.set_title("box distance to goal", fontsize=10)


def _choices(ax: Axes, story: Story) -> None:
    for row, source in enumerate(_SOURCES):
        rounds = [c.round for c in story.commands if c.source == source]
        ax.scatter(rounds, [row] * len(rounds), marker="s", s=30, label=source)
    ax.set_yticks(range(len(_SOURCES)), [s.upper() for s in _SOURCES])
    ax.set_ylim(-0.5, len(_SOURCES) - 0.5)
    ax.set_xlabel("round")
    ax.set_title("strategy used per round", fontsize=10)


def _arbitrator(ax: Axes, story: Story) -> None:
    rounds = [a.round for a in story.advice]
    ax.plot(rounds, [a.p_ga for a in story.advice], "o-", label="p(GA)")
    ax.plot(rounds, [a.p_rl for a in story.advice], "s-", label="p(RL)")
    ax.set_ylim(0, 1)
    ax.set_xlabel("round")
    ax.set_ylabel("probability")
    ax.set_title("arbitrator's probabilities", fontsize=10)
    ax.legend(fontsize=8)


def _reward(ax: Axes, story: Story) -> None:
    advised = {(a.header.sim_time, a.term, a.round): a for a in story.advice}
    by_round = {(a.term, a.round): a for _, a in sorted(advised.items())}
    rounds, predicted, actual = [], [], []
    for exp in story.experiences:
        advice = by_round.get((exp.term, exp.round))
        if advice is None or exp.source != advice.choice:
            continue  # the leader planned that round itself (a refusal, a yield, a perturbation)
        chosen = advice.ga if advice.choice == "ga" else advice.rl
        rounds.append(exp.round)
        predicted.append(chosen.prediction.reward)
        actual.append(exp.reward)
    ax.plot(rounds, predicted, "o--", label="predicted (chosen proposal)")
    ax.plot(rounds, actual, "s-", label="actual (experience)")
    ax.axhline(0, color="0.5", lw=0.8)
    ax.set_xlabel("round")
    ax.set_ylabel("reward")
    ax.set_title("predicted vs actual reward", fontsize=10)
    ax.legend(fontsize=8)
