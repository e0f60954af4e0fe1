"""The leader's own arithmetic: the state alpha, the reward, "at the goal", the step length.

* ``alpha`` is the angle of the goal direction in the box frame (the paper's Fig. 3), in
  [0, 2 pi); its bin is the Q-learning state, binned exactly as the learner bins it
  (:func:`world.geometry.state_bin`: bins centred on 0, 2 pi/n, …).
* The reward is r = D_{i-1} - D_i (DESIGN §4: positive when the box got closer), plus, when the
  goal has an orientation, the orientation error removed, weighted. A rectangle looks the same
  after a half turn, so orientation errors are taken modulo pi, as the world judges them.
"""

from __future__ import annotations

import math

from agents.robot.params import BehaviourParams, RobotParams
from protocol.messages import GoalPose, Pose
from world.geometry import alpha_of, half_turn_error, state_bin

__all__ = ["alpha", "alpha_bin", "goal_distance", "goal_reached", "orientation_error", "reward",
           "step_duration", "xyt"]

_TWO_PI = 2.0 * math.pi


def xyt(pose: Pose) -> tuple[float, float, float]:
    """A pose as the (x, y, theta) tuple :mod:`world.geometry` takes."""
    return pose.x, pose.y, pose.theta

def alpha(box: Pose, goal: GoalPose) -> float:
    """The goal direction in the box frame, in [0, 2 pi): the learner's alpha."""
    return alpha_of(xyt(box), (goal.x, goal.y)) % _TWO_PI


def alpha_bin(angle: float, bins: int) -> int:
    """The state: the learner's bin of ``angle`` (bin 0 centred on alpha = 0)."""
    return state_bin(angle, bins)


def goal_distance(box: Pose, goal: GoalPose) -> float:
    """Distance from the box centre to the goal position."""
    return math.hypot(box.x - goal.x, box.y - goal.y)


def orientation_error(box: Pose, goal: GoalPose) -> float:
    """|box angle - goal angle| modulo a half turn (0 when the goal has no angle)."""
    return 0.0 if goal.theta is None else half_turn_error(box.theta, goal.theta)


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


def step_duration(box: Pose | GoalPose, goal: GoalPose, params: BehaviourParams,
                  speed: float | None = None, final: bool = True,
                  longest: float | None = None, approach: float | None = None) -> float:
    """How long to push this round toward ``goal`` (the goal, or a waypoint round an obstacle).

    Long while far (``params.push_duration``): the push is the only part of a round that moves
    the box, so fewer, longer rounds get there sooner. Near it, the push is timed to cover
    ``approach_fraction`` of what is left (the distance plus the weighted orientation error) at
    ``speed``, the box's speed under the last push (``params.push_speed`` before one is
    measured), so that it stops short of the goal rather than beyond it. A waypoint round an
    obstacle (``final`` False) is pushed all the way to: the box need not stop there, the next
    round turns it toward the next one. ``longest`` is the learner's advice for the far push
    (``Advice.push_length``), bounded by ``params.max_push``; None keeps ``push_duration``.
    ``approach`` is its advice for the fraction near the goal (``Advice.approach``); None keeps
    ``approach_fraction``.
    """
    left = math.hypot(box.x - goal.x, box.y - goal.y)
    if isinstance(box, Pose):
        left += params.orientation_weight * orientation_error(box, goal)
    v = speed if speed is not None and speed > 0.0 else params.push_speed
    fraction = params.approach_fraction if approach is None else approach
    wanted = (fraction if final else 1.0) * left / max(v, 1e-9)
    cap = params.push_duration if longest is None else min(longest, params.max_push)
    return max(params.min_push, min(cap, wanted))
