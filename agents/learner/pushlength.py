"""How long a round may push: learned per situation, as the time it leaves to the goal.

The leader pushes up to 3 s far from the goal and times the last pushes to cover 0.8 of what is
left (:func:`agents.robot.strategy.step_duration`). Every round costs more than its push: the
advice, the walk to the contacts, Ready and Begin, the settling. Longer pushes spread that cost
over more ground, but a long push drifts (the box turns under the torque the formation leaves),
and nothing in the paper's learner knows how much: the local dynamic model predicts one second of
push from the net force and torque, not how a push's worth changes with its length. Headless, 15
seeds, with the leader's longest push fixed at 3, 5 or 8 s: ``paper`` took 5 → 4 → 3 rounds at
the same time to the goal, ``obstacles`` 8 → 7 → 4 rounds and 39 → 53 → 36 s, ``oriented``
5 → 4 → 9 rounds and 28 → 36 → 85 s. So the learner learns it, as a small semi-Markov decision
problem solved on a learned model (certainty equivalence) for the least expected time to goal:

* a round's *context* is whether it aims at a corner round an obstacle, the band of the box's
  way to the goal (:attr:`PushLengthParams.bands`; :func:`way_left`) and the band of the
  rotation still needed toward the goal's angle (:func:`push_context`); an *arm* is a longest
  push and the fraction of what is left that a push near the goal covers
  (:attr:`PushLengthParams.arms`): 0.8 from 60 units off leaves 12, outside the paper's
  tolerance of 10, so that round is followed by another;
* each round of an advised arm records its push time, the rest of its time (``Experience``'s
  ``round_time`` less the push: the advice, the walks, Ready, Begin, settling, and the rounds
  that failed since the last one that pushed), the context it left the box in (or the goal) and
  the box's way to the goal before and after (:class:`PushLengthStats`);
* an arm's value is the expected sim time to the goal (:meth:`PushLengthStats.estimates`): its
  mean push, plus the context's mean rest of a round pooled over the arms (the first walk alone
  varies by 5-11 s with where the robots wandered, which swamped the arms' differences when
  each was charged its own), plus the time to go from the contexts its rounds left the box in
  (value iteration), corrected at the seconds a unit of way has cost for how much farther than
  those contexts' mean start they left it (a band lumps 160 to 400 units together);
* the first arm is the leader's own (3 s, 0.8), and it stays until it and another arm have both
  been tried ``min_visits`` times in that context and the other leaves less time to go even
  ``confidence`` standard errors above its estimate than the first does that many below its
  own (the baseline is left only where the evidence is, as in safe policy improvement with
  baseline bootstrapping). A fresh learner pushes as the leader would. Training (``explore`` >
  0) tries each arm ``min_visits`` times per context first, then draws one at random with
  probability ``explore``.

Rounds that still turn the box toward the goal's angle, and rounds round an obstacle, keep the
leader's own push unless ``PushLengthParams.turning`` / ``detours`` say otherwise: there the
learned lengths cost time in every version tried (those parameters' comments have the numbers).
A push's worth there depends on the formation's torque and on the obstacle's shape, which the
contexts do not hold.

Tried and dropped: an arm's reward per second of round (a bandit on the rate of progress). It
is myopic, and toward a waypoint progress is measured to the waypoint: on ``obstacles`` it kept
the 3 s pushes where the time to go halved the rounds.

The leader keeps the last word: it never pushes past its own cap (``BehaviourParams.max_push``)
and still times the approach to the goal.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from agents.learner.params import PushLengthParams

__all__ = ["PushLengthChoice", "PushLengthStats", "choose", "push_context"]


def push_context(box: tuple[float, float, float], goal: tuple[float, float],
                 goal_theta: float | None, subgoal: tuple[float, float],
                 params: PushLengthParams) -> int:
    """The context of a round: whether it aims at a corner round an obstacle (``subgoal`` is
    not the goal), the band of the box's way to the goal (0 nearest) and the band of the
    rotation still needed toward the goal's angle (0 without one; a half turn is the same
    rectangle), numbered in that order."""
    band = sum(way_left(box[:2], subgoal, goal) >= edge for edge in params.bands)
    turn = 0.0 if goal_theta is None else abs(math.remainder(goal_theta - box[2], math.pi))
    turning = sum(turn > edge for edge in params.turn_bands)
    detour = int(subgoal != goal)
    return (detour * (len(params.bands) + 1) + band) * (len(params.turn_bands) + 1) + turning


def way_left(box: tuple[float, float], subgoal: tuple[float, float],
             goal: tuple[float, float]) -> float:
    """The box's way to the goal through the round's subgoal (a corner round an obstacle, or
    the goal itself): straight-line distance would count going round an obstacle as a loss."""
    return math.dist(box, subgoal) + math.dist(subgoal, goal)


@dataclass(frozen=True)
class PushLengthChoice:
    """The longest push advised for a round, and why (``Advice.arbitration`` carries it)."""

    context: int
    arm: int
    length: float  #: the longest push, sim s
    approach: float  #: the fraction of what is left that a push near the goal covers
    explored: bool  #: drawn to learn (training), not the best known
    value: float | None  #: the arm's expected sim s to the goal (None while untrusted)
    visits: int  #: rounds the arm was advised for in this context


@dataclass(frozen=True)
class PushLengthStats:
    """What the rounds of each context and arm did, for the model of :meth:`estimates`.

    Per (context, arm): rounds advised, their mean push and other sim time, where they left the
    box (``moves[c, a, c']``, the last column the goal reached) and how much farther from the
    goal than the mean start of the context they left it in (``excess``, arena units). Per
    context: rounds begun there and their mean distance to the goal. In all: sim seconds and
    ground gained, whose ratio prices a unit of distance.
    """

    counts: NDArray[np.int64]  #: (contexts, arms)
    push: NDArray[np.float64]  #: (contexts, arms) mean sim s pushed
    other: NDArray[np.float64]  #: (contexts, arms) mean sim s of the rest of the round
    moves: NDArray[np.int64]  #: (contexts, arms, contexts + 1)
    excess: NDArray[np.float64]  #: (contexts, arms) mean distance past the next context's mean
    starts: NDArray[np.int64]  #: (contexts,) rounds begun there
    start_distance: NDArray[np.float64]  #: (contexts,) their mean distance to the goal
    seconds: float = 0.0  #: sim s of every round learned
    gained: float = 0.0  #: distance to the goal they removed (arena units)

    def __post_init__(self) -> None:
        c, a = self.counts.shape if self.counts.ndim == 2 else (0, 0)
        shapes = {"push": (self.push, (c, a)), "other": (self.other, (c, a)),
                  "moves": (self.moves, (c, a, c + 1)), "excess": (self.excess, (c, a)),
                  "starts": (self.starts, (c,)), "start_distance": (self.start_distance, (c,))}
        wrong = [f"{k} {v.shape}" for k, (v, want) in shapes.items() if v.shape != want]
        if c < 1 or wrong:
            raise ValueError(f"push-length records for counts {self.counts.shape} must have "
                             f"matching shapes: {', '.join(wrong) or 'no contexts'}")
        floats = (self.push, self.other, self.excess, self.start_distance)
        if not (all(np.isfinite(f).all() for f in floats)
                and math.isfinite(self.seconds) and math.isfinite(self.gained)):
            raise ValueError("push-length means must be finite")
        if (self.counts < 0).any() or (self.moves < 0).any() or (self.starts < 0).any() or (
                self.push < 0).any() or (self.other < 0).any() or self.seconds < 0:
            raise ValueError("push-length counts and times must be >= 0")
        if (self.moves.sum(axis=2) != self.counts).any():
            raise ValueError("push-length moves must add up to the counts")
        for array in (self.counts, self.moves, self.starts, *floats):
            array.setflags(write=False)

    @classmethod
    def fresh(cls, params: PushLengthParams) -> PushLengthStats:
        """Nothing tried yet."""
        c, a = params.contexts, len(params.arms)
        return cls(np.zeros((c, a), dtype=np.int64), np.zeros((c, a)), np.zeros((c, a)),
                   np.zeros((c, a, c + 1), dtype=np.int64), np.zeros((c, a)),
                   np.zeros(c, dtype=np.int64), np.zeros(c))

    @property
    def shape(self) -> tuple[int, int]:
        """(contexts, arms)."""
        return self.counts.shape[0], self.counts.shape[1]

    @property
    def per_unit(self) -> float:
        """Sim seconds a unit of distance to the goal has cost, over every round learned."""
        return self.seconds / self.gained if self.gained > 1e-9 else 0.0

    def times(self, min_visits: int, sweeps: int = 200) -> NDArray[np.float64]:
        """Expected sim seconds to the goal, per context and arm (inf: tried fewer than
        ``min_visits`` times, at least once)."""
        return self.estimates(min_visits, sweeps)[0]

    def estimates(self, min_visits: int, sweeps: int = 200
                  ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Expected sim seconds to the goal per context and arm, and their standard errors.

        An arm's time is its mean push, plus the context's mean rest of a round (pooled over the
        arms), plus the time to go from where its rounds left the box: the next context's time
        to go (its best trusted arm's, by value iteration; a context with none, its mean start's
        distance at ``per_unit``), corrected by ``per_unit`` for how much farther than that
        context's mean start they left it. The error is the spread of the next contexts' times
        to go over the square root of the rounds.
        """
        counts = self.counts
        trusted = counts >= max(1, min_visits)
        seen = counts.sum(axis=1)
        other = np.divide((self.other * counts).sum(axis=1), seen,
                          out=np.zeros(len(seen)), where=seen > 0)
        step = self.push + other[:, None] + self.per_unit * self.excess
        moves = self.moves / np.maximum(counts, 1)[:, :, None]
        # A context without a trusted arm is priced at its distance (the farthest start seen
        # where it has none), not at the others' times: those depend on it in turn, and taking
        # the slowest of them fed back into itself and grew without bound.
        distance = np.where(self.starts > 0, self.start_distance,
                            self.start_distance.max(initial=0.0))
        prior = self.per_unit * distance
        to_go = prior.copy()
        for _ in range(sweeps):
            q = step + moves[:, :, :-1] @ to_go
            best = np.where(trusted, q, np.inf).min(axis=1)
            new = np.where(np.isfinite(best), best, prior)
            if np.allclose(new, to_go, rtol=0.0, atol=1e-6):
                break
            to_go = new
        ends = np.append(to_go, 0.0)  # the goal reached: nothing to go
        mean = moves @ ends
        spread = np.sqrt(np.maximum(0.0, moves @ ends**2 - mean**2) / np.maximum(counts, 1))
        return np.where(trusted, step + mean, np.inf), np.where(trusted, spread, np.inf)

    def updated(self, context: int, arm: int, push: float, other: float,
                distances: tuple[float, float], after: int | None) -> PushLengthStats:
        """One more round of ``arm`` in ``context``: its push and other sim seconds, the box's
        distance to the goal before and after it, and the context it left the box in (None:
        the goal was reached)."""
        c, a = self.shape
        if not (0 <= context < c and 0 <= arm < a) or not (after is None or 0 <= after < c):
            raise ValueError(f"push-length context {context} / arm {arm} / next {after} "
                             f"out of {self.shape}")
        if not all(math.isfinite(v) for v in (push, other, *distances)):
            raise ValueError("push-length times and distances must be finite")
        push, other = max(0.0, push), max(0.0, other)
        before, left = distances
        counts, moves, starts = self.counts.copy(), self.moves.copy(), self.starts.copy()
        counts[context, arm] += 1
        moves[context, arm, c if after is None else after] += 1
        starts[context] += 1
        n = counts[context, arm]
        # Farther than the next context's rounds begin on average costs its distance's time.
        excess = 0.0 if after is None or not self.starts[after] else (
            left - float(self.start_distance[after]))
        tables = []
        for table, value in ((self.push, push), (self.other, other), (self.excess, excess)):
            t = table.copy()
            t[context, arm] += (value - t[context, arm]) / n
            tables.append(t)
        start_distance = self.start_distance.copy()
        start_distance[context] += (before - start_distance[context]) / starts[context]
        return PushLengthStats(counts, tables[0], tables[1], moves, tables[2], starts,
                               start_distance, self.seconds + push + other,
                               self.gained + (before - (0.0 if after is None else left)))

    def to_dict(self) -> dict[str, Any]:
        """JSON-able copy."""
        return {"counts": self.counts.tolist(), "push": self.push.tolist(),
                "other": self.other.tolist(), "moves": self.moves.tolist(),
                "excess": self.excess.tolist(), "starts": self.starts.tolist(),
                "start_distance": self.start_distance.tolist(), "seconds": self.seconds,
                "gained": self.gained}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> PushLengthStats:
        """Inverse of :meth:`to_dict` (ValueError/KeyError/TypeError when malformed)."""
        ints = {k: np.array(data[k], dtype=np.int64) for k in ("counts", "moves", "starts")}
        floats = {k: np.array(data[k], dtype=np.float64)
                  for k in ("push", "other", "excess", "start_distance")}
        return cls(ints["counts"], floats["push"], floats["other"], ints["moves"],
                   floats["excess"], ints["starts"], floats["start_distance"],
                   float(data["seconds"]), float(data["gained"]))


def choose(stats: PushLengthStats, context: int, params: PushLengthParams,
           rng: np.random.Generator) -> PushLengthChoice:
    """The longest push to advise in ``context`` (see the module docstring)."""
    counts = stats.counts[context]
    all_times, all_errors = stats.estimates(params.min_visits)
    times, errors = all_times[context], all_errors[context]
    explored = False
    if params.explore > 0.0 and (counts < params.min_visits).any():
        arm = int(np.argmin(counts))  # training: try each length a few times first
        explored = True
    elif params.explore > 0.0 and rng.random() < params.explore:
        arm = int(rng.integers(len(params.arms)))
        explored = True
    else:
        # The leader's own push (the first arm) stands until it and another have both been
        # tried enough, and the other leaves less time to the goal even ``confidence`` standard
        # errors above its estimate than the first does that many below its own; among those,
        # the one with the best such bound. (With the first arm's own error left out, a first
        # arm seen 7 times in training lost to one seen 68 times, and on ``oriented`` that cost
        # the trained learner 8 s an episode.)
        arm = 0
        if math.isfinite(times[0]):
            bound = times + params.confidence * errors
            floor = times[0] - params.confidence * errors[0]
            better = [a for a in range(1, len(params.arms)) if bound[a] < floor]
            arm = min(better, key=lambda a: bound[a]) if better else 0
    length, approach = params.arms[arm]
    value = float(times[arm]) if math.isfinite(times[arm]) else None
    return PushLengthChoice(context, arm, length, approach, explored, value, int(counts[arm]))
