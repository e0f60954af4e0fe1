"""Intermediate goals around obstacles: the next waypoint of a shortest collision-free path.

The box centre is planned as a point among **inflated** obstacles: each axis-aligned obstacle
grows by ``clearance`` (the box's half-diagonal, so any rotation fits, plus a robot's diameter,
so the robots behind it fit, plus a margin), and the walls grow inward by half the box's short
side. The shortest path of a point among rectangles runs through their corners, so a visibility
graph over those corners plus start and goal, searched with Dijkstra, gives it exactly; the
subgoal is the path's first corner (or the next one once the box is within ``waypoint_reach``).
With no obstacle in the way the subgoal is the goal itself.

Honest edge cases: a start or goal *inside* some inflated rectangle would make every path fail,
so that rectangle's inflation is shrunk until both lie on or outside it (a box already touching
an obstacle may still slide past it); inside the raw obstacle, the rectangle is ignored. If no
path exists at all the goal is returned and the world's physics has the last word.
Deterministic: plain geometry, ties broken by node order.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from agents.learner.params import PlannerParams

__all__ = ["Obstacle", "blocked", "subgoal"]

FloatArray = NDArray[np.float64]
Point = tuple[float, float]
_EPS = 1e-7  # corners sit this far outside their rectangle, so paths may graze it


@dataclass(frozen=True)
class Obstacle:
    """An axis-aligned rectangle in world coordinates."""

    center: tuple[float, float]
    size: tuple[float, float]


def subgoal(start: Point, goal: Point, obstacles: Sequence[Obstacle], arena: tuple[float, float],
            clearance: float, wall_clearance: float, params: PlannerParams) -> Point:
    """The point to push toward next: ``goal`` if the way is clear, else the next path corner."""
    if not obstacles:
        return goal
    rects = _inflate(start, goal, obstacles, arena, clearance + params.margin, wall_clearance)
    if rects.size == 0 or not blocked(np.array([start]), np.array([goal]), rects)[0]:
        return goal
    nodes = np.vstack([[start], _corners(rects[: len(rects) - 4], rects, arena), [goal]])
    path = _shortest(nodes, rects)
    if path is None:
        return goal
    first = path[1]
    if first != len(nodes) - 1 and math.dist(start, nodes[first]) < params.waypoint_reach:
        first = path[2]
    return float(nodes[first, 0]), float(nodes[first, 1])


def _inflate(start: Point, goal: Point, obstacles: Sequence[Obstacle], arena: tuple[float, float],
             clearance: float, wall_clearance: float) -> FloatArray:
    """Rows (xmin, ymin, xmax, ymax): obstacles first, then the four walls (grown inward)."""
    w, h, big = arena[0], arena[1], 10.0 * (arena[0] + arena[1])
    raw = [(o.center[0] - o.size[0] / 2, o.center[1] - o.size[1] / 2,
            o.center[0] + o.size[0] / 2, o.center[1] + o.size[1] / 2) for o in obstacles]
    walls = [(-big, -big, 0.0, h + big), (w, -big, w + big, h + big),
             (-big, -big, w + big, 0.0), (-big, h, w + big, h + big)]
    rows = []
    for i, r in enumerate(raw + walls):
        grow = clearance if i < len(raw) else wall_clearance
        # Shrink so neither start nor goal is strictly inside (Chebyshev distance to the raw box).
        room = min(_outside(start, r), _outside(goal, r))
        if room > 0.0 or i >= len(raw):
            g = max(min(grow, room), 0.0)
            rows.append((r[0] - g, r[1] - g, r[2] + g, r[3] + g))
    if len(rows) == 4:  # only walls remain: nothing to plan around
        return np.empty((0, 4))
    return np.array(rows)


def _outside(p: Point, r: tuple[float, float, float, float]) -> float:
    """How far ``p`` is outside rectangle ``r`` in the max-norm (<= 0 means inside)."""
    return max(r[0] - p[0], p[0] - r[2], r[1] - p[1], p[1] - r[3])


def _corners(obstacles: FloatArray, rects: FloatArray, arena: tuple[float, float]) -> FloatArray:
    """Obstacle corners nudged outward, keeping those inside the arena and outside every rect."""
    x0, y0, x1, y1 = (obstacles[:, i, None] for i in range(4))
    xs = np.hstack([x0 - _EPS, x1 + _EPS, x1 + _EPS, x0 - _EPS]).ravel()
    ys = np.hstack([y0 - _EPS, y0 - _EPS, y1 + _EPS, y1 + _EPS]).ravel()
    pts = np.column_stack([xs, ys])
    inside = ((pts[:, None, 0] > rects[None, :, 0]) & (pts[:, None, 0] < rects[None, :, 2])
              & (pts[:, None, 1] > rects[None, :, 1]) & (pts[:, None, 1] < rects[None, :, 3]))
    keep = ~inside.any(axis=1) & (xs >= 0) & (xs <= arena[0]) & (ys >= 0) & (ys <= arena[1])
    return np.asarray(pts[keep])


def blocked(a: FloatArray, b: FloatArray, rects: FloatArray) -> NDArray[np.bool_]:
    """For segments a[i]→b[i] (S, 2): does it cross the open interior of any rect (R, 4)?

    The slab method, vectorised over segments x rectangles. A segment that only touches an edge
    or a corner is not blocked.
    """
    d = (b - a)[:, None, :]
    lo, hi = rects[None, :, :2] - a[:, None, :], rects[None, :, 2:] - a[:, None, :]
    flat = np.abs(d) < 1e-12  # parallel to a slab: inside it for all t, or never
    within = (lo < 0) & (hi > 0)
    # Divisions by 0 and inf·0 below are resolved by the ``flat`` branch and the length factor.
    with np.errstate(divide="ignore", invalid="ignore"):
        t0, t1 = lo / d, hi / d
        t_enter = np.where(flat, np.where(within, -np.inf, np.inf), np.minimum(t0, t1)).max(-1)
        t_exit = np.where(flat, np.where(within, np.inf, -np.inf), np.maximum(t0, t1)).min(-1)
        overlap = np.minimum(t_exit, 1.0) - np.maximum(t_enter, 0.0)
        length = np.linalg.norm(b - a, axis=-1)[:, None]
        return np.asarray((overlap * length > 1e-6).any(axis=-1))


def _shortest(nodes: FloatArray, rects: FloatArray) -> list[int] | None:
    """Dijkstra over the visibility graph of ``nodes``, from node 0 to the last node."""
    n = len(nodes)
    i, j = np.triu_indices(n, 1)
    free = ~blocked(nodes[i], nodes[j], rects)
    cost = np.full((n, n), math.inf)
    length = np.linalg.norm(nodes[i] - nodes[j], axis=1)
    cost[i[free], j[free]] = cost[j[free], i[free]] = length[free]
    best, prev, heap, done = [math.inf] * n, [-1] * n, [(0.0, 0)], [False] * n
    best[0] = 0.0
    while heap:
        d, u = heapq.heappop(heap)
        if done[u]:
            continue
        done[u] = True
        for v in np.flatnonzero(np.isfinite(cost[u])).tolist():
            if d + cost[u, v] < best[v]:
                best[v], prev[v] = d + cost[u, v], u
                heapq.heappush(heap, (best[v], v))
    if not done[n - 1]:
        return None
    path = [n - 1]
    while path[-1] != 0:
        path.append(prev[path[-1]])
    return path[::-1]
