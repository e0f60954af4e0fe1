"""Getting a robot to a standing point at the box: targets, routes, steering, progress.

A *target* is a standing point (where the robot's centre must be to push at some ``beta``) with
the outward normal of its face. The route goes around the box (and obstacles) to an *approach
point* a little way out along that normal, then straight in, so the robot meets the face head-on
and never cuts across the box. The route is re-planned from scratch every tick against the
latest box estimate: planning is cheap and the box moves while others push.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from protocol.messages import Obstacle, Pose, SensedRobot
from world.geometry import Point, perimeter_point_at
from world.paths import Rect, Zones, plan_path

__all__ = ["Progress", "Target", "box_rect", "nearest_target", "obstacle_rect", "route",
           "sidestep", "stand_target", "steer", "zones_for"]


@dataclass(frozen=True)
class Target:
    """A standing point and the outward normal of the face it stands at (world frame)."""

    point: Point
    normal: Point


def box_rect(box: Pose, size: tuple[float, float]) -> Rect:
    """The box as a rectangle (world frame)."""
    return Rect(box.x, box.y, size[0] / 2.0, size[1] / 2.0, box.theta)


def obstacle_rect(obstacle: Obstacle) -> Rect:
    """An (axis-aligned) obstacle as a rectangle."""
    return Rect(obstacle.x, obstacle.y, obstacle.width / 2.0, obstacle.height / 2.0)


def stand_target(box: Pose, beta: float, size: tuple[float, float], radius: float) -> Target:
    """Where a robot stands to push at ``beta``, transformed to the world by the box pose."""
    (px, py), (nx, ny) = perimeter_point_at(beta, size)
    rect = box_rect(box, size)
    c, s = math.cos(box.theta), math.sin(box.theta)
    return Target(rect.to_world((px + radius * nx, py + radius * ny)),
                  (c * nx - s * ny, s * nx + c * ny))


def nearest_target(box: Pose, size: tuple[float, float], radius: float, p: Point) -> Target:
    """The standing point on the box's perimeter nearest to ``p`` (to touch the box)."""
    rect = box_rect(box, size)
    lx, ly = rect.to_local(p)
    over_x, over_y = abs(lx) - rect.hw, abs(ly) - rect.hh
    if over_x >= over_y:  # the x face is nearer (or p is beyond it further than the y face)
        local_n = (math.copysign(1.0, lx or 1.0), 0.0)
        contact = (local_n[0] * rect.hw, max(-rect.hh, min(rect.hh, ly)))
    else:
        local_n = (0.0, math.copysign(1.0, ly or 1.0))
        contact = (max(-rect.hw, min(rect.hw, lx)), local_n[1] * rect.hh)
    stand = rect.to_world((contact[0] + radius * local_n[0], contact[1] + radius * local_n[1]))
    c, s = math.cos(box.theta), math.sin(box.theta)
    return Target(stand, (c * local_n[0] - s * local_n[1], s * local_n[0] + c * local_n[1]))


def zones_for(box: Pose | None, size: tuple[float, float], obstacles: Iterable[Obstacle],
              arena: tuple[float, float], radius: float, clearance: float, via: float,
              others: Iterable[Point] = (), keep_free: Sequence[Point] = ()) -> Zones:
    """No-go zones for a robot's centre: the box and the obstacles grown by radius+clearance,
    and a square of half-side two radii around every robot in ``others``.

    The squares matter most for team-mates already standing at the box: the way round the
    box along its faces runs right through them, and sidestepping alone cannot get past a
    robot pressed against the face. A square shrinks to leave the ``keep_free`` points (the
    robot itself, where it is going) just outside: a square is a coarse stand-in for a disc,
    and a start inside one would make the plan flip, tick by tick, between "through it" and
    "first step out of it", a goal inside one would make it unreachable.
    """
    grow = radius + clearance
    rects = [obstacle_rect(o).grown(grow) for o in obstacles]
    for x, y in others:
        half = min([2.0 * radius, *(max(abs(x - p[0]), abs(y - p[1])) - 0.5
                                    for p in keep_free)])
        if half >= radius:  # closer than that they overlap already: leave it to the sidestep
            rects.append(Rect(x, y, half, half))
    if box is not None:
        rects.insert(0, box_rect(box, size).grown(grow))
    return Zones(tuple(rects), arena, grow, via)


def route(start: Point, target: Target, zones: Zones, approach: float,
          direct_within: float) -> list[Point]:
    """Waypoints from ``start`` to ``target``: around the zones to the approach point
    ``approach`` out along the normal, then straight in. Inside that approach corridor (or
    within ``direct_within``) the robot goes straight to the standing point."""
    (sx, sy), (nx, ny) = target.point, target.normal
    du, dv = start[0] - sx, start[1] - sy
    along, across = du * nx + dv * ny, -du * ny + dv * nx
    if math.hypot(du, dv) <= direct_within or (-0.5 <= along <= approach + 0.5
                                               and abs(across) <= 1.0):
        return [target.point]
    # Against a wall the approach point may lie beyond it: come in from as far out as fits.
    m, (w, h) = zones.wall_margin, zones.arena
    entry = (min(max(sx + approach * nx, m), w - m), min(max(sy + approach * ny, m), h - m))
    return [*plan_path(start, entry, zones), target.point]


def steer(position: Point, path: Sequence[Point], max_speed: float, gain: float,
          tick: float) -> Point:
    """Velocity toward the next waypoint: full speed (but no overshoot within one tick) on the
    way, proportional to the gap on the last leg so the robot settles without oscillating."""
    tx, ty = path[0]
    dx, dy = tx - position[0], ty - position[1]
    gap = math.hypot(dx, dy)
    if gap < 1e-9:
        return 0.0, 0.0
    limit = gain * gap if len(path) == 1 else gap / tick
    speed = min(max_speed, limit)
    return dx / gap * speed, dy / gap * speed


def sidestep(velocity: Point, position: Point, others: Iterable[SensedRobot], radius: float,
             gap: float) -> Point:
    """Keep right of robots closer than ``gap`` (surface to surface): drop the part of the
    velocity that heads into them and veer right. Both robots veer right, so they pass."""
    vx, vy = velocity
    speed = math.hypot(vx, vy)
    for other in others:
        ux, uy = other.x - position[0], other.y - position[1]
        d = math.hypot(ux, uy)
        if d < 1e-9 or d - 2.0 * radius > gap:
            continue
        ux, uy = ux / d, uy / d
        toward = vx * ux + vy * uy
        if toward > 0.0:
            vx, vy = vx - toward * ux + 0.5 * speed * uy, vy - toward * uy - 0.5 * speed * ux
    return vx, vy


class Progress:
    """Says when a robot has not got ``step`` closer to its target for ``patience`` sim s."""

    def __init__(self, step: float, patience: float) -> None:
        self._step, self._patience = step, patience
        self._best = math.inf
        self._since = 0.0

    def reset(self, now: float) -> None:
        """Start watching anew (a new target)."""
        self._best, self._since = math.inf, now

    def stuck(self, distance: float, now: float) -> bool:
        """Record the current ``distance``; True once no progress was made for too long."""
        if distance < self._best - self._step:
            self._best, self._since = distance, now
        return now - self._since > self._patience
