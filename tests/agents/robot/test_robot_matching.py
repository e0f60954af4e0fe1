"""The Hungarian method against trying every order, and its refusals."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from agents.robot.matching import cheapest_assignment


def brute_force(cost: list[list[float]]) -> float:
    n, m = len(cost), len(cost[0])
    return min(sum(cost[i][c] for i, c in enumerate(cols))
               for cols in itertools.permutations(range(m), n))


@pytest.mark.parametrize("seed", range(40))
def test_it_finds_the_least_total_cost_of_every_order(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 7))
    m = n + int(rng.integers(0, 2))
    # Integers make ties common, which is where a wrong potential update shows.
    cost = rng.integers(0, 10, size=(n, m)).astype(float).tolist()
    cols = cheapest_assignment(cost)
    assert len(set(cols)) == n and all(0 <= c < m for c in cols)
    assert sum(cost[i][c] for i, c in enumerate(cols)) == pytest.approx(brute_force(cost))


def test_a_large_team_is_matched_without_crossings() -> None:
    # 24 robots in a row and 24 contacts in a row, listed in reverse: the cheapest matching
    # walks each robot straight across, in order.
    robots = [(float(k), 0.0) for k in range(24)]
    contacts = [(float(23 - k), 10.0) for k in range(24)]
    cost = [[abs(r[0] - c[0]) + abs(r[1] - c[1]) for c in contacts] for r in robots]
    assert cheapest_assignment(cost) == [23 - k for k in range(24)]


def test_bad_matrices_are_refused_by_name() -> None:
    with pytest.raises(ValueError, match="rows cannot"):
        cheapest_assignment([[1.0], [2.0]])
    with pytest.raises(ValueError, match="same length"):
        cheapest_assignment([[1.0, 2.0], [1.0]])
    with pytest.raises(ValueError, match="finite"):
        cheapest_assignment([[float("nan")]])
    assert cheapest_assignment([]) == []
