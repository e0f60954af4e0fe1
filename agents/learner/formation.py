"""The robots' current contacts: whether a proposal makes them walk, and what that costs.

A round's sim time is the push plus a fixed overhead (advice, Ready, settling) plus, when the
contacts change, the walk round the box to the new ones: 4-6 s in issue 13's logs, against a
push of 1-3 s. The paper values a strategy by the reward of its push alone, so its learner
changed formation nearly every round and the walking dominated the time to goal. Here a
proposal's value is its predicted reward scaled by :func:`round_factor`, the share of the round
that is pushing: ``push / (push + overhead + walk)``, with ``walk`` = ``move_time`` when any
contact moves and 0 otherwise. With the defaults of :class:`params.FormationParams` a formation
that must be walked to must gain 1.2 times as much per push as the current one (the walk is
charged less than it takes, because the new formation also serves the next rounds).

:func:`stay_genes` gives the GA's alternative to walking: the current contacts, each robot's push
direction re-chosen for this round's goal direction (coordinate ascent over the 32 θ codes on
eq. 4's fitness, which is cheap and deterministic).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from agents.learner import ga
from agents.learner.params import BETA_BITS, FormationParams, GAParams

__all__ = ["codes_of", "moved", "round_factor", "stay_genes"]

#: Up to this many robots ``moved`` matches contacts exactly (n! orders); beyond, by sorting.
_EXACT = 6
#: Passes of the coordinate ascent over the robots' θ codes.
_PASSES = 4


def codes_of(betas: Sequence[float], n_robots: int) -> tuple[int, ...] | None:
    """The GA's β codes of the current contacts, or None when they cannot be kept as they are
    (no formation known, a different team size, or two contacts on one code)."""
    if len(betas) != n_robots or n_robots == 0:
        return None
    codes = tuple(round((b % 1.0) * ga.CODES) % ga.CODES for b in betas)
    return codes if len(set(codes)) == len(codes) else None


def moved(current: Sequence[float], betas: Sequence[float], params: FormationParams) -> bool:
    """True when some robot must walk: no matching of ``betas`` onto the ``current`` contacts
    keeps every contact within ``params.tolerance`` (a fraction of the perimeter). The robots
    are interchangeable (the leader matches them to contacts), so any matching will do."""
    if not current or len(current) != len(betas):
        return True

    def gap(a: float, b: float) -> float:
        d = abs(a - b) % 1.0
        return min(d, 1.0 - d)

    if len(betas) <= _EXACT:
        return all(max(gap(c, b) for c, b in zip(current, order, strict=True)) > params.tolerance
                   for order in itertools.permutations(betas))
    return any(gap(c, b) > params.tolerance
               for c, b in zip(sorted(current), sorted(betas), strict=True))


def round_factor(walks: bool, params: FormationParams) -> float:
    """The share of the round spent pushing, with or without a walk to new contacts."""
    push = params.push_time
    return push / (push + params.overhead + (params.move_time if walks else 0.0))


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
