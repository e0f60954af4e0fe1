"""The leader's own plans: when the learner is gone or its plans fail, and to tidy its advice.

* :func:`fallback` keeps the team moving: every robot pushes at the contact points whose push
  (clipped into the friction cone) best points at the goal, centre of a face first, spaced so the
  robots fit side by side, only where a robot can stand and come straight in (inside the walls,
  off the obstacles). Around obstacles it aims at the learner's subgoal
  (:func:`world.paths.subgoal`, with the learner's clearances), so both plan the same way.
* :func:`perturb` is the stagnation escape: a nearby, different strategy.
* :func:`match` gives the pushes of a strategy to the robots so that the total walk is shortest.
* :func:`spaced` leaves out a contact that another robot's standing point already takes.
* :func:`reachable` says whether a robot can get to a contact point at all.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence

import numpy as np

from agents.robot.matching import cheapest_assignment
from agents.robot.navigate import obstacle_rect
from agents.robot.params import BehaviourParams, RobotParams
from agents.robot.strategy import alpha, xyt
from protocol.messages import Assignment, GoalPose, Obstacle, Pose
from world.geometry import Point, box_to_world, perimeter_point, robot_positions, wrap_angle
from world.paths import PlannerParams, subgoal

__all__ = ["aim", "clip_theta", "fallback", "match", "perturb", "reachable", "same_strategy",
           "spaced", "stand_point"]

#: Contact points the fallback considers: every 1/64 of the perimeter (~3 units on the box).
_CANDIDATES = 64
#: Up to this many robots the matching tries every order (n!); beyond, the Hungarian method.
_EXACT_MATCH = 6
#: Standing points this much closer than a diameter still count as side by side (arena units):
#: the GA's neighbouring codes are a diameter apart give or take rounding.
_SPACING_SLACK = 0.5
_TWO_PI = 2.0 * math.pi


def clip_theta(beta: float, theta: float, size: tuple[float, float], limit: float) -> float:
    """``theta`` turned just enough to lie within ``limit`` of the inward normal at ``beta``."""
    _, normal = perimeter_point(beta, size)
    inward = math.atan2(-float(normal[1]), -float(normal[0]))
    offset = wrap_angle(theta - inward)
    return (inward + max(-limit, min(limit, offset))) % _TWO_PI


def aim(box: Pose, goal: GoalPose, obstacles: Sequence[Obstacle], robot: RobotParams) -> GoalPose:
    """Where to push next: the goal, or the next corner of a way round the obstacles (the
    box planner, with the learner's clearances: the box turned any way plus a robot)."""
    if not obstacles:
        return goal
    size = robot.box_size
    rects = [obstacle_rect(o) for o in obstacles]
    x, y = subgoal((box.x, box.y), (goal.x, goal.y), rects, robot.arena,
                   0.5 * math.hypot(*size) + 2.0 * robot.radius, 0.5 * min(size), PlannerParams())
    return GoalPose(x=x, y=y)


def same_strategy(a: Sequence[Assignment], b: Sequence[Assignment]) -> bool:
    """True when two strategies push at the same contacts in the same directions, whichever
    robot stands where (the robots are interchangeable)."""
    return _strategy_key(a) == _strategy_key(b)


def _strategy_key(s: Sequence[Assignment]) -> list[tuple[float, float]]:
    return sorted((round(x.beta, 6), round(x.theta % _TWO_PI, 6)) for x in s)


def match(assignments: Sequence[Assignment], positions: Mapping[str, Point], box: Pose,
          robot: RobotParams) -> list[Assignment]:
    """The same pushes, each given to the robot that makes the total walk shortest.

    The robots are interchangeable, so who stands where is the leader's choice. The shortest
    total matching also keeps the robots' straight paths from crossing, so two robots never
    have to swap places through each other. Robots without a known position keep their
    contacts. Up to ``_EXACT_MATCH`` robots every order is tried (ties go to the first order,
    as they always have); beyond, the Hungarian method finds the same least total.
    """
    movable = [i for i, a in enumerate(assignments) if a.robot in positions]
    if len(movable) < 2:
        return list(assignments)
    stands = [stand_point(assignments[i].beta, box, robot) for i in movable]
    ids = [assignments[i].robot for i in movable]
    if len(movable) <= _EXACT_MATCH:
        best = min(itertools.permutations(ids), key=lambda order: sum(
            math.dist(positions[rid], p) for rid, p in zip(order, stands, strict=True)))
    else:  # rows are the standing points: the answer is the robot of each
        cost = [[math.dist(positions[rid], p) for rid in ids] for p in stands]
        best = tuple(ids[r] for r in cheapest_assignment(cost))
    out = list(assignments)
    for i, rid in zip(movable, best, strict=True):
        out[i] = out[i].model_copy(update={"robot": rid})
    return out


def spaced(assignments: Sequence[Assignment], box: Pose, robot: RobotParams
           ) -> list[Assignment]:
    """The assignments whose standing points leave room for a robot each: in the given order,
    one closer than a robot's diameter to one already kept is left out (its robot waits).

    Two robots cannot stand on one spot, and a robot sent to a taken one waits for it to
    clear, for the whole round; a formation of more robots than useful contacts (24 robots on
    a box with 16 places that push toward the goal) does just that.
    """
    kept: list[tuple[Assignment, Point]] = []
    for a in assignments:
        p = stand_point(a.beta, box, robot)
        if all(math.dist(p, q) >= 2.0 * robot.radius - _SPACING_SLACK for _, q in kept):
            kept.append((a, p))
    return [a for a, _ in kept]


def stand_point(beta: float, box: Pose, robot: RobotParams) -> Point:
    """Where a robot stands to push at ``beta`` (world frame)."""
    p = box_to_world(xyt(box), robot_positions(beta, robot.box_size, robot.radius))
    return float(p[0]), float(p[1])


def reachable(beta: float, box: Pose, obstacles: Sequence[Obstacle], robot: RobotParams,
              params: BehaviourParams) -> bool:
    """True when a robot can stand at ``beta``'s standing point and come straight in to it
    (both inside the walls and off the obstacles)."""
    (x, y), (_, normal) = stand_point(beta, box, robot), perimeter_point(beta, robot.box_size)
    nx, ny = box_to_world(xyt(box), normal, points=False).tolist()
    out = params.clearance + params.via_margin
    return (_standable((x, y), obstacles, robot, 0.5)
            and _standable((x + out * nx, y + out * ny), obstacles, robot, params.clearance))


def fallback(box: Pose, goal: GoalPose, robots: Sequence[str], positions: Mapping[str, Point],
             obstacles: Sequence[Obstacle], robot: RobotParams, params: BehaviourParams,
             avoid: Sequence[float] = ()) -> list[Assignment]:
    """The leader's built-in strategy: push toward the goal from where pushing helps most.

    ``avoid`` lists contact points (betas) that failed this stretch of rounds (Blocked). If
    avoiding them leaves no plan, they are tried again: a contact that failed once beats
    standing still for good while the box stays put.
    """
    plan = _fallback(box, goal, robots, positions, obstacles, robot, params, avoid)
    return plan if plan or not avoid else _fallback(box, goal, robots, positions, obstacles,
                                                    robot, params, ())


def _fallback(box: Pose, goal: GoalPose, robots: Sequence[str], positions: Mapping[str, Point],
              obstacles: Sequence[Obstacle], robot: RobotParams, params: BehaviourParams,
              avoid: Sequence[float]) -> list[Assignment]:
    size, r = robot.box_size, robot.radius
    betas = [k / _CANDIDATES for k in range(_CANDIDATES)]
    limit = robot.push_cone - params.cone_margin
    a = alpha(box, aim(box, goal, obstacles, robot))
    thetas = [clip_theta(b, a, size, limit) for b in betas]
    score = [round(math.cos(t - a), 2) for t in thetas]
    stands = [(float(p[0]), float(p[1])) for p in
              box_to_world(xyt(box), robot_positions(np.array(betas), size, r))]
    order = sorted(range(_CANDIDATES), key=lambda i: (-score[i], _off_centre(betas[i], size)))
    chosen: list[int] = []
    for i in order:
        if len(chosen) == len(robots) or score[i] <= 0.0:
            break
        if (not _near_any(betas[i], avoid) and reachable(betas[i], box, obstacles, robot, params)
                and all(math.dist(stands[i], stands[j]) >= 2 * r + 2.0 for j in chosen)):
            chosen.append(i)
    return _assign([(betas[i], thetas[i], stands[i]) for i in chosen], robots, positions,
                   robot.max_force)


def perturb(assignments: Sequence[Assignment], rng: np.random.Generator, robot: RobotParams,
            params: BehaviourParams) -> list[Assignment]:
    """A nearby, different strategy (stagnation): every contact moves a little, pushes stay
    inside the friction cone."""
    limit = robot.push_cone - params.cone_margin
    out = []
    for x in assignments:
        beta = float((x.beta + rng.uniform(-params.perturb_beta, params.perturb_beta)) % 1.0)
        beta = 0.0 if beta >= 1.0 else beta
        out.append(Assignment(robot=x.robot, beta=beta,
                              theta=clip_theta(beta, x.theta, robot.box_size, limit),
                              force=x.force or robot.max_force))
    return out


def _off_centre(beta: float, size: tuple[float, float]) -> float:
    """How far (as a fraction of its face) a contact is from the middle of its face."""
    w, h = size
    s = (beta % 1.0) * 2.0 * (w + h)
    middles = [0.0, h / 2 + w / 2, h / 2 + w + h / 2, h / 2 + w + h + w / 2, 2 * (w + h)]
    halves = [h / 2, w / 2, h / 2, w / 2, h / 2]
    return min(abs(s - m) / half for m, half in zip(middles, halves, strict=True))


def _standable(p: Point, obstacles: Sequence[Obstacle], robot: RobotParams,
               clearance: float) -> bool:
    """True when a robot's centre fits at ``p`` with ``clearance`` to walls and obstacles."""
    m, (w, h) = robot.radius + clearance, robot.arena
    inside = m <= p[0] <= w - m and m <= p[1] <= h - m
    return inside and not any(obstacle_rect(o).grown(m).contains(p) for o in obstacles)


def _near_any(beta: float, avoid: Sequence[float]) -> bool:
    return any(abs(math.remainder(beta - b, 1.0)) < 1.5 / _CANDIDATES for b in avoid)


def _assign(slots: Sequence[tuple[float, float, Point]], robots: Sequence[str],
            positions: Mapping[str, Point], force: float) -> list[Assignment]:
    """Give each slot (in order of preference) the nearest robot still free."""
    free, out = sorted(robots), []
    for beta, theta, stand in slots:
        best = min(free, key=lambda rid: (math.dist(positions[rid], stand)
                                          if rid in positions else math.inf, rid))
        free.remove(best)
        out.append(Assignment(robot=best, beta=beta, theta=theta, force=force))
    return out
