"""The cheapest one-to-one assignment of rows to columns (the Hungarian method).

The leader gives each contact point of a strategy to the robot that makes the team's total walk
shortest. Trying every order is exact but n! (fine for three robots, hopeless for 24), and
leaving a large team's contacts as the learner listed them sends robots across each other's
paths round the box. This is the classic O(n³) shortest-augmenting-path form with row and
column potentials (Kuhn-Munkres as refined by Jonker and Volgenant), in plain Python: a
24-robot matrix is a few thousand steps.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

__all__ = ["cheapest_assignment"]


def cheapest_assignment(cost: Sequence[Sequence[float]]) -> list[int]:
    """For an n x m cost matrix with n <= m, the column of each row such that no two rows
    share a column and the total cost is least."""
    n = len(cost)
    m = len(cost[0]) if n else 0
    if n > m:
        raise ValueError(f"{n} rows cannot each have one of {m} columns")
    if any(len(row) != m for row in cost):
        raise ValueError("every row of the cost matrix must have the same length")
    if any(not math.isfinite(c) for row in cost for c in row):
        raise ValueError("costs must be finite")
    # 1-based with a virtual column 0, as in the textbook form: way[j] is the column before j
    # on the augmenting path, owner[j] the row holding column j (0: none).
    u, v = [0.0] * (n + 1), [0.0] * (m + 1)
    owner, way = [0] * (m + 1), [0] * (m + 1)
    for row in range(1, n + 1):
        owner[0], j0 = row, 0
        slack, used = [math.inf] * (m + 1), [False] * (m + 1)
        while True:
            used[j0] = True
            i0, delta, j1 = owner[j0], math.inf, 0
            for j in range(1, m + 1):
                if used[j]:
                    continue
                reduced = cost[i0 - 1][j - 1] - u[i0] - v[j]
                if reduced < slack[j]:
                    slack[j], way[j] = reduced, j0
                if slack[j] < delta:
                    delta, j1 = slack[j], j
            for j in range(m + 1):
                if used[j]:
                    u[owner[j]] += delta
                    v[j] -= delta
                else:
                    slack[j] -= delta
            j0 = j1
            if owner[j0] == 0:
                break
        while j0:  # flip the augmenting path
            j1 = way[j0]
            owner[j0] = owner[j1]
            j0 = j1
    column = [0] * n
    for j in range(1, m + 1):
        if owner[j]:
            column[owner[j] - 1] = j - 1
    return column
