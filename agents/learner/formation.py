"""The robots' current contacts: whether a proposal makes them walk, and what that costs.

A round's sim time is the push plus a fixed overhead (advice, Ready, settling) plus, when the
contacts change, the walk round the box to the new ones: 4-6 s in issue 13's logs, against a
push of 1-3 s. The paper values a strategy by the reward of its push alone, so its learner
changed formation nearly every round and the walking dominated the time to goal. Here a
proposal's value is its predicted reward scaled by :func:`round_factor`, the share of the round
that is pushing: ``push / (push + overhead + walk)``, with ``walk`` = ``move_time`` times the
share of the longest walk (:func:`walk`: the robot that goes furthest round the perimeter, as a
share of half of it; 0 when every contact stays). A formation half the box away must gain 1.4
times as much per push as the current one, one a few contacts along only a little more (the
walk is charged less than it takes, because the new formation also serves the next rounds).
Until issue 13's obstacle runs every walk was charged alike: the learner then took a formation
on the far side as readily as one next door, and on ``obstacles`` the hybrid walked 21.2 s per
episode against the GA's 16.4 s (headless, 30 seeds, means); charged by distance, 18.9 s and
15.3 s, and the median time to goal fell from 45.1 to 38.8 s (GA: 39.6 to 38.0 s).

:func:`stay_genes` gives the GA's alternative to walking: the current contacts, each robot's push
direction re-chosen for this round's goal direction (coordinate ascent over the 32 θ codes on
eq. 4's fitness, which is cheap and deterministic).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from agents.learner import ga
from agents.learner.params import BETA_BITS, FormationParams, GAParams

__all__ = ["codes_of", "moved", "round_factor", "round_factors", "stay_genes", "walk",
           "walks"]

#: Passes of the coordinate ascent over the robots' θ codes.
_PASSES = 4


def codes_of(betas: Sequence[float], n_robots: int) -> tuple[int, ...] | None:
    """The GA's β codes of the current contacts, or None when they cannot be kept as they are
    (no formation known, a different team size, or two contacts on one code)."""
    if len(betas) != n_robots or n_robots == 0:
        return None
    codes = tuple(ga.beta_code(b) for b in betas)
    return codes if len(set(codes)) == len(codes) else None


def walk(current: Sequence[float], betas: Sequence[float], params: FormationParams) -> float:
    """How far the robots must walk to stand at ``betas``: the longest walk round the perimeter
    under the best matching of ``betas`` onto the ``current`` contacts, as a share of half the
    perimeter (the furthest a contact can be). 0 when every contact is within
    ``params.tolerance`` of one; 1 when nothing is known of where they stand. The robots are
    interchangeable (the leader matches them to contacts), so the best matching counts.

    The matching that minimises the longest arc between points on a circle can be taken to keep
    their cyclic order, so it is one of the n rotations of the sorted contacts against the
    sorted targets: n² gaps for any team (the tests check it against all n! orders). Trying the
    orders themselves cost 720 of them per call at six robots, ~18 ms of every decision, and
    sorting alone, without the rotations, charged a formation shifted across β = 0 a full walk.
    """
    return float(walks(current, [betas], params)[0])


def walks(current: Sequence[float], rows: Sequence[Sequence[float]] | NDArray[np.float64],
          params: FormationParams) -> NDArray[np.float64]:
    """:func:`walk` for every formation (row of β) in ``rows`` at once."""
    targets = np.asarray(rows, dtype=np.float64)
    n = targets.shape[1] if targets.ndim == 2 else 0
    if not current or len(current) != n:
        return np.ones(len(targets))
    here = np.sort(np.mod(np.asarray(current, dtype=np.float64), 1.0))
    there = np.sort(np.mod(targets, 1.0), axis=1)
    rotations = (np.arange(n)[:, None] + np.arange(n)[None, :]) % n  # row k: shift by k
    d = np.abs(here - there[:, rotations]) % 1.0  # (formation, rotation, robot)
    longest = np.minimum(d, 1.0 - d).max(axis=2).min(axis=1)
    return np.where(longest <= params.tolerance, 0.0, np.minimum(1.0, 2.0 * longest))


def moved(current: Sequence[float], betas: Sequence[float], params: FormationParams) -> bool:
    """True when some robot must walk (:func:`walk` is above zero)."""
    return walk(current, betas, params) > 0.0


def round_factor(walk_share: float, params: FormationParams) -> float:
    """The share of the round spent pushing, after a walk of ``walk_share`` (see :func:`walk`;
    ``False``/``True`` count as none and the longest)."""
    return float(round_factors(np.array([float(walk_share)]), params)[0])


def round_factors(walk_shares: NDArray[np.float64], params: FormationParams
                  ) -> NDArray[np.float64]:
    """:func:`round_factor` of each walk share."""
    push = params.push_time
    return np.asarray(push / (push + params.overhead + params.move_time * walk_shares))


def stay_genes(t: ga.Tables, lut: NDArray[np.float64], beta_codes: Sequence[int],
               params: GAParams) -> tuple[tuple[int, ...], float]:
    """The best genes (by eq. 4) that keep the robots at ``beta_codes``, and their fitness.

    Starts with every robot pushing along its face's inward normal (θ code 16) and improves one
    robot's direction at a time, holding the others, for a few passes.
    """
    n = t.n_robots
    betas = np.asarray(beta_codes, dtype=np.int64)
    thetas = np.full(n, ga.CODES // 2, dtype=np.int64)
    combo = int(sum(int(b) * ga.CODES ** (n - 1 - i) for i, b in enumerate(betas)))
    candidates = np.arange(ga.CODES, dtype=np.int64)
    best = -math.inf
    for _ in range(_PASSES):
        changed = False
        for i in range(n):
            rows = np.tile((thetas << BETA_BITS) | betas, (ga.CODES, 1))
            rows[:, i] = (candidates << BETA_BITS) | betas[i]
            codes = rows if t.spread is None else np.column_stack(
                [rows, np.full(ga.CODES, combo, dtype=np.int64)])
            fit = ga.fitness(t, lut, codes, params)
            k = int(fit.argmax())
            if fit[k] > best + 1e-12:
                changed = changed or int(candidates[k]) != int(thetas[i])
                thetas[i], best = candidates[k], float(fit[k])
        if not changed:
            break
    return tuple(int(g) for g in (thetas << BETA_BITS) | betas), best
