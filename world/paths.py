"""Shortest collision-free paths among rectangles: one small visibility graph for every planner.

Two callers plan with it. :func:`plan_path` walks a disc robot's *centre* around the box and the
obstacles; :func:`subgoal` moves the *box's* centre around the obstacles (the learner's target,
and the leader's fallback aims at the same one). Both reduce to the same graph: rectangles
(oriented, see :class:`Rect`) that a point must not enter, their corners as the only places a
shortest path bends, and Dijkstra over the edges that cross no rectangle's interior.

For the robot: A rectangle the robot must not overlap (the box,
an obstacle) becomes a no-go zone: the rectangle grown by the robot's radius plus a clearance.
The shortest path around convex zones bends only at their corners, so the graph's nodes are the
start, the goal and the corners of every zone grown a little further (``via``), which keeps the
edges between neighbouring corners strictly outside the zone. Dijkstra over the edges that cross
no zone's interior gives the shorter way round. Growing a rectangle by a disc rounds its corners;
keeping the square corners is conservative (the path stays a little further out) and keeps the
tests exact.

For the box (:func:`subgoal`): each obstacle grows by a clearance (the box's half-diagonal, so
any rotation fits, plus a robot's diameter, so the robots behind it fit, plus a margin) and the
walls grow inward by half the box's short side; the subgoal is the path's first corner (or the
next one once the box is within ``waypoint_reach`` of it), or the goal itself when the way is
clear. A start or goal *inside* a grown rectangle would make every path fail, so that
rectangle's growth shrinks until both lie on or outside it (a box already touching an obstacle
may still slide past it); inside the raw obstacle, the obstacle is ignored. With no path at all
the goal is returned and the world's physics has the last word.

Pure Python floats: a plan has a dozen nodes, and numpy's per-call overhead would dominate.
Deterministic: plain geometry, ties broken by node order.
"""

from __future__ import annotations

import functools
import heapq
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from world.geometry import Point

__all__ = ["PlannerParams", "Rect", "Zones", "plan_path", "segment_hits", "shortest",
           "subgoal"]

_EPS = 1e-6
#: The box planner's corners sit this far outside their rectangle, so paths may graze it.
_GRAZE = 1e-7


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

    def outside(self, p: Point) -> float:
        """How far ``p`` is outside, in the max-norm of this rectangle's frame (<= 0 inside)."""
        lx, ly = self.to_local(p)
        return max(abs(lx) - self.hw, abs(ly) - self.hh)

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
        if not (m <= p[0] <= self.arena[0] - m and m <= p[1] <= self.arena[1] - m):
            return False
        x, y = p
        return not any(left < x < right and bottom < y < top and zone.contains(p)
                       for zone, (left, right, bottom, top) in self._bounded)

    def clear(self, a: Point, b: Point) -> bool:
        """True when the straight move ``a`` → ``b`` crosses no zone."""
        # A zone whose bounding box the segment's misses cannot be crossed: four comparisons
        # instead of a clip in the zone's frame, and most of the zones (team-mates' squares
        # round the box) are nowhere near most edges of the plan's graph.
        x0, x1 = (a[0], b[0]) if a[0] <= b[0] else (b[0], a[0])
        y0, y1 = (a[1], b[1]) if a[1] <= b[1] else (b[1], a[1])
        for zone, (left, right, bottom, top) in self._bounded:
            if x1 > left and x0 < right and y1 > bottom and y0 < top \
                    and segment_hits(zone, a, b):
                return False
        return True

    @functools.cached_property
    def _bounded(self) -> tuple[tuple[Rect, tuple[float, float, float, float]], ...]:
        """Every zone with its axis-aligned bounding box (left, right, bottom, top)."""
        out = []
        for z in self.zones:
            c, s = abs(math.cos(z.angle)), abs(math.sin(z.angle))
            ex, ey = c * z.hw + s * z.hh, s * z.hw + c * z.hh
            out.append((z, (z.x - ex, z.x + ex, z.y - ey, z.y + ey)))
        return tuple(out)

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
    route = shortest([start, goal, *zones.waypoints()], zones.clear)
    return prefix + (route if route is not None else [goal])


@dataclass(frozen=True)
class PlannerParams:
    """The box planner's lengths (arena units): the learner's defaults, shared with the leader."""

    #: Extra clearance beyond the box's half-diagonal plus a robot's diameter.
    margin: float = 2.0
    #: A waypoint closer than this to the box counts as reached: aim at the next one.
    waypoint_reach: float = 10.0

    def __post_init__(self) -> None:
        if self.margin < 0.0 or self.waypoint_reach < 0.0:
            raise ValueError("planner lengths must be >= 0")


def subgoal(start: Point, goal: Point, obstacles: Sequence[Rect], arena: tuple[float, float],
            clearance: float, wall_clearance: float, params: PlannerParams) -> Point:
    """The point to push the box toward next: ``goal`` if the way is clear, else the next corner
    of the shortest way round ``obstacles`` (raw rectangles; they grow here)."""
    # Inside a raw obstacle the box already overlaps it: ignore that one (physics decides).
    grown = [_admitting(o, clearance + params.margin, start, goal) for o in obstacles
             if min(o.outside(start), o.outside(goal)) > 0.0]
    if not grown:
        return goal
    rects = grown + [_admitting(w, wall_clearance, start, goal) for w in _walls(arena)]

    def clear(a: Point, b: Point) -> bool:
        return not any(segment_hits(r, a, b) for r in rects)

    if clear(start, goal):
        return goal
    corners = [c for g in grown for c in g.grown(_GRAZE).corners()
               if 0.0 <= c[0] <= arena[0] and 0.0 <= c[1] <= arena[1]
               and not any(r.contains(c, 0.0) for r in rects)]
    route = shortest([start, goal, *corners], clear)
    if route is None:
        return goal
    if len(route) > 1 and math.dist(start, route[0]) < params.waypoint_reach:
        return route[1]
    return route[0]


def _admitting(raw: Rect, grow: float, start: Point, goal: Point) -> Rect:
    """``raw`` grown by up to ``grow``: less where ``start`` or ``goal`` would end up inside."""
    room = min(raw.outside(start), raw.outside(goal))
    return raw.grown(max(min(grow, room), 0.0))


def _walls(arena: tuple[float, float]) -> list[Rect]:
    """The four walls as rectangles reaching far outside the arena."""
    w, h = arena
    big = 10.0 * (w + h)
    side, across = h / 2 + big, w / 2 + big
    return [Rect(-big / 2, h / 2, big / 2, side), Rect(w + big / 2, h / 2, big / 2, side),
            Rect(w / 2, -big / 2, across, big / 2), Rect(w / 2, h + big / 2, across, big / 2)]


def shortest(nodes: Sequence[Point], clear: Callable[[Point, Point], bool]) -> list[Point] | None:
    """Shortest node sequence from ``nodes[0]`` to ``nodes[1]`` (excluding the start) over the
    edges ``clear`` allows; ``None`` when there is none.

    A* with the straight-line distance to the goal (admissible and consistent, so the first
    time the goal is taken its path is a shortest one), and ``clear`` asked only of an edge
    that would shorten the way to its end: checking an edge against every zone is what costs,
    and with 24 robots round the box (a hundred corners) checking every edge of every node
    taken cost milliseconds a plan, every tick, on every robot.
    """
    goal = nodes[1]
    best = {0: 0.0}
    previous: dict[int, int] = {}
    queue = [(math.dist(nodes[0], goal), 0)]
    done: set[int] = set()
    while queue:
        _, i = heapq.heappop(queue)
        if i in done:
            continue
        if i == 1:
            return _unwind(nodes, previous)
        done.add(i)
        here, cost = nodes[i], best[i]
        for j, node in enumerate(nodes):
            if j in done or j == i:
                continue
            new = cost + math.dist(here, node)
            if new < best.get(j, math.inf) and clear(here, node):
                best[j], previous[j] = new, i
                heapq.heappush(queue, (new + math.dist(node, goal), j))
    return None


def _unwind(nodes: Sequence[Point], previous: dict[int, int]) -> list[Point]:
    path, i = [], 1
    while i != 0:
        path.append(nodes[i])
        i = previous[i]
    return path[::-1]
