"""Shortest collision-free paths for a disc robot among rectangles: a small visibility graph.

Everything here is about the robot's *centre*. A rectangle the robot must not overlap (the box,
an obstacle) becomes a no-go zone: the rectangle grown by the robot's radius plus a clearance.
The shortest path around convex zones bends only at their corners, so the graph's nodes are the
start, the goal and the corners of every zone grown a little further (``via``), which keeps the
edges between neighbouring corners strictly outside the zone. Dijkstra over the edges that cross
no zone's interior gives the shorter way round. Growing a rectangle by a disc rounds its corners;
keeping the square corners is conservative (the path stays a little further out) and keeps the
tests exact.

Pure Python floats: a plan has a dozen nodes, and numpy's per-call overhead would dominate.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Sequence
from dataclasses import dataclass

__all__ = ["Point", "Rect", "Zones", "plan_path", "segment_hits"]

Point = tuple[float, float]
_EPS = 1e-6


@dataclass(frozen=True)
class Rect:
    """An oriented rectangle: centre ``(x, y)``, half extents, angle (rad)."""

    x: float
    y: float
    hw: float
    hh: float
    angle: float = 0.0

    def grown(self, by: float) -> Rect:
        """This rectangle with every face moved outward by ``by``."""
        return Rect(self.x, self.y, self.hw + by, self.hh + by, self.angle)

    def to_local(self, p: Point) -> Point:
        """World point → this rectangle's frame."""
        c, s = math.cos(self.angle), math.sin(self.angle)
        dx, dy = p[0] - self.x, p[1] - self.y
        return c * dx + s * dy, -s * dx + c * dy

    def to_world(self, p: Point) -> Point:
        """This rectangle's frame → world point."""
        c, s = math.cos(self.angle), math.sin(self.angle)
        return self.x + c * p[0] - s * p[1], self.y + s * p[0] + c * p[1]

    def contains(self, p: Point, eps: float = _EPS) -> bool:
        """True when ``p`` lies strictly inside (more than ``eps`` from the boundary)."""
        lx, ly = self.to_local(p)
        return abs(lx) < self.hw - eps and abs(ly) < self.hh - eps

    def corners(self) -> list[Point]:
        """The four corners, counter-clockwise from (+hw, +hh)."""
        local = [(self.hw, self.hh), (-self.hw, self.hh), (-self.hw, -self.hh), (self.hw, -self.hh)]
        return [self.to_world(p) for p in local]

    def distance(self, p: Point) -> float:
        """Distance from ``p`` to the rectangle (0 inside)."""
        lx, ly = self.to_local(p)
        return math.hypot(max(abs(lx) - self.hw, 0.0), max(abs(ly) - self.hh, 0.0))

    def exit_point(self, p: Point, beyond: float) -> Point:
        """Where ``p`` (inside) leaves through the nearest face, ``beyond`` outside it."""
        lx, ly = self.to_local(p)
        if self.hw - abs(lx) <= self.hh - abs(ly):
            return self.to_world((math.copysign(self.hw + beyond, lx or 1.0), ly))
        return self.to_world((lx, math.copysign(self.hh + beyond, ly or 1.0)))


def segment_hits(rect: Rect, a: Point, b: Point) -> bool:
    """True when segment ``a``-``b`` crosses the open interior of ``rect`` (Liang-Barsky clip)."""
    (ax, ay), (bx, by) = rect.to_local(a), rect.to_local(b)
    dx, dy = bx - ax, by - ay
    t0, t1 = 0.0, 1.0
    hw, hh = rect.hw - _EPS, rect.hh - _EPS
    for p, q in ((-dx, ax + hw), (dx, hw - ax), (-dy, ay + hh), (dy, hh - ay)):
        if abs(p) < 1e-12:
            if q <= 0.0:
                return False  # parallel to this slab and outside (or on) it
            continue
        t = q / p
        if p < 0.0:
            t0 = max(t0, t)
        else:
            t1 = min(t1, t)
        if t0 >= t1:
            return False
    return t1 - t0 > 1e-9


@dataclass(frozen=True)
class Zones:
    """What a path must avoid: no-go zones for the robot's centre, inside a walled arena."""

    zones: tuple[Rect, ...]
    arena: tuple[float, float]
    #: The robot's centre keeps this far from every wall (its radius plus a clearance).
    wall_margin: float
    #: Corner waypoints sit this far outside their zone.
    via: float

    def free(self, p: Point) -> bool:
        """True when the centre may stand at ``p``."""
        m = self.wall_margin - _EPS
        inside = m <= p[0] <= self.arena[0] - m and m <= p[1] <= self.arena[1] - m
        return inside and not any(z.contains(p) for z in self.zones)

    def clear(self, a: Point, b: Point) -> bool:
        """True when the straight move ``a`` → ``b`` crosses no zone."""
        return not any(segment_hits(z, a, b) for z in self.zones)

    def waypoints(self) -> list[Point]:
        """Candidate corners around every zone that are themselves free."""
        return [c for z in self.zones for c in z.grown(self.via).corners() if self.free(c)]


def plan_path(start: Point, goal: Point, zones: Zones) -> list[Point]:
    """The shortest path from ``start`` to ``goal`` around ``zones``, start excluded.

    A start inside a zone (a robot still touching the box) first steps straight out through the
    nearest face. With no path at all the answer is ``[goal]``: the robot tries, makes no
    progress and reports Blocked, which is the honest outcome.
    """
    prefix: list[Point] = []
    for zone in zones.zones:
        if zone.contains(start):
            start = zone.exit_point(start, zones.via)
            prefix.append(start)
    nodes = [start, goal, *zones.waypoints()]
    route = _dijkstra(nodes, zones)
    return prefix + (route if route is not None else [goal])


def _dijkstra(nodes: Sequence[Point], zones: Zones) -> list[Point] | None:
    """Shortest node sequence from ``nodes[0]`` to ``nodes[1]`` (excluding the start)."""
    best = {0: 0.0}
    previous: dict[int, int] = {}
    queue = [(0.0, 0)]
    done: set[int] = set()
    while queue:
        cost, i = heapq.heappop(queue)
        if i in done:
            continue
        if i == 1:
            return _unwind(nodes, previous)
        done.add(i)
        for j, node in enumerate(nodes):
            if j in done or j == i or not zones.clear(nodes[i], node):
                continue
            new = cost + math.dist(nodes[i], node)
            if new < best.get(j, math.inf):
                best[j], previous[j] = new, i
                heapq.heappush(queue, (new, j))
    return None


def _unwind(nodes: Sequence[Point], previous: dict[int, int]) -> list[Point]:
    path, i = [], 1
    while i != 0:
        path.append(nodes[i])
        i = previous[i]
    return path[::-1]
