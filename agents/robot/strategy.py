"""The leader's own arithmetic: the state alpha, the reward, "at the goal", and a fallback plan.

* ``alpha`` is the angle of the goal direction in the box frame (the paper's Fig. 3), in
  [0, 2 pi); its bin is the Q-learning state, binned exactly as the learner bins it
  (:func:`agents.learner.qlearning.state_bin`: bins centred on 0, 2 pi/n, …).
* The reward is r = D_{i-1} - D_i (DESIGN §4: positive when the box got closer), plus, when the
  goal has an orientation, the orientation error removed, weighted. A rectangle looks the same
  after a half turn, so orientation errors are taken modulo pi, as the world judges them.
* The fallback strategy keeps the team moving when the learner is gone or its plans keep
  failing: every robot pushes at the contact points whose push (clipped into the friction cone)
  best points at the goal, centre of a face first, spaced so the robots fit side by side, only
  where a robot can stand (inside the walls, off the obstacles).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from agents.learner.qlearning import state_bin
from agents.robot.navigate import obstacle_rect
from agents.robot.params import BehaviourParams, RobotParams
from agents.robot.paths import Point
from protocol.messages import Assignment, GoalPose, Obstacle, Pose
from world.geometry import box_to_world, perimeter_point, robot_positions, world_to_box

__all__ = ["alpha", "alpha_bin", "clip_theta", "fallback", "goal_distance", "goal_reached",
           "orientation_error", "perturb", "reward", "same_strategy"]

#: Contact points the fallback considers: every 1/64 of the perimeter (~3 units on the box).
_CANDIDATES = 64
_TWO_PI = 2.0 * math.pi


def _xyt(pose: Pose) -> tuple[float, float, float]:
    return pose.x, pose.y, pose.theta


def alpha(box: Pose, goal: GoalPose) -> float:
    """The goal direction in the box frame, in [0, 2 pi)."""
    lx, ly = world_to_box(_xyt(box), [goal.x, goal.y]).tolist()
    return math.atan2(ly, lx) % _TWO_PI


def alpha_bin(angle: float, bins: int) -> int:
    """The state: the learner's bin of ``angle`` (bin 0 centred on alpha = 0)."""
    return state_bin(angle, bins)


def goal_distance(box: Pose, goal: GoalPose) -> float:
    """Distance from the box centre to the goal position."""
    return math.hypot(box.x - goal.x, box.y - goal.y)


def orientation_error(box: Pose, goal: GoalPose) -> float:
    """|box angle - goal angle| modulo a half turn (0 when the goal has no angle)."""
    if goal.theta is None:
        return 0.0
    return abs((box.theta - goal.theta + math.pi / 2) % math.pi - math.pi / 2)


def reward(before: Pose, after: Pose, goal: GoalPose, orientation_weight: float) -> float:
    """r = D_{i-1} - D_i, plus the weighted orientation error removed."""
    closer = goal_distance(before, goal) - goal_distance(after, goal)
    turned = orientation_error(before, goal) - orientation_error(after, goal)
    return closer + orientation_weight * turned


def goal_reached(box: Pose, goal: GoalPose, robot: RobotParams, fraction: float) -> bool:
    """Within ``fraction`` of the tolerances: the estimate must be safely inside them."""
    if goal_distance(box, goal) > fraction * robot.goal_tolerance:
        return False
    return orientation_error(box, goal) <= fraction * robot.goal_angle_tolerance


def clip_theta(beta: float, theta: float, size: tuple[float, float], limit: float) -> float:
    """``theta`` turned just enough to lie within ``limit`` of the inward normal at ``beta``."""
    _, normal = perimeter_point(beta, size)
    inward = math.atan2(-float(normal[1]), -float(normal[0]))
    offset = math.remainder(theta - inward, _TWO_PI)
    return (inward + max(-limit, min(limit, offset))) % _TWO_PI


def same_strategy(a: Sequence[Assignment], b: Sequence[Assignment]) -> bool:
    """True when two strategies give every robot the same contact and direction."""
    return _strategy_key(a) == _strategy_key(b)


def _strategy_key(s: Sequence[Assignment]) -> list[tuple[str, float, float]]:
    return sorted((x.robot, round(x.beta, 6), round(x.theta % _TWO_PI, 6)) for x in s)


def fallback(box: Pose, goal: GoalPose, robots: Sequence[str], positions: Mapping[str, Point],
             obstacles: Sequence[Obstacle], robot: RobotParams, params: BehaviourParams,
             avoid: Sequence[float] = ()) -> list[Assignment]:
    """The leader's built-in strategy: push toward the goal from where pushing helps most.

    ``avoid`` lists contact points (betas) that failed this stretch of rounds (Blocked).
    """
    size, r = robot.box_size, robot.radius
    betas = np.arange(_CANDIDATES) / _CANDIDATES
    limit = robot.push_cone - params.cone_margin
    a = alpha(box, goal)
    thetas = [clip_theta(float(b), a, size, limit) for b in betas]
    score = np.cos(np.asarray(thetas) - a)
    stands = box_to_world(_xyt(box), robot_positions(betas, size, r))
    order = sorted(range(_CANDIDATES), key=lambda i: (-round(float(score[i]), 2),
                                                      _off_centre(float(betas[i]), size)))
    chosen: list[int] = []
    for i in order:
        if len(chosen) == len(robots) or score[i] <= 0.0:
            break
        p = (float(stands[i][0]), float(stands[i][1]))
        if (_standable(p, obstacles, robot) and not _near_any(float(betas[i]), avoid)
                and all(math.dist(p, tuple(stands[j])) >= 2 * r + 2.0 for j in chosen)):
            chosen.append(i)
    return _assign([(float(betas[i]), thetas[i], (float(stands[i][0]), float(stands[i][1])))
                    for i in chosen], robots, positions, robot.max_force)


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


def _standable(p: Point, obstacles: Sequence[Obstacle], robot: RobotParams) -> bool:
    r, (w, h) = robot.radius, robot.arena
    inside = r + 0.5 <= p[0] <= w - r - 0.5 and r + 0.5 <= p[1] <= h - r - 0.5
    return inside and not any(obstacle_rect(o).grown(r).contains(p) for o in obstacles)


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
