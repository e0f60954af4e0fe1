"""The leader's arithmetic: alpha and its bin (geometry's, as the learner bins it), the reward's
sign, "at the goal", the push step shortening near the goal."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents.robot import strategy
from agents.robot.params import BehaviourParams, RobotParams
from protocol.messages import GoalPose, Pose
from world.geometry import alpha_of, state_bin

ROBOT = RobotParams()
PARAMS = BehaviourParams()
TEAM = ["robot-1", "robot-2", "robot-3"]


@pytest.mark.parametrize("seed", range(10))
def test_the_state_is_binned_as_the_learner_bins_it(seed: int) -> None:
    rng = np.random.default_rng(seed)
    box = Pose(x=200.0, y=200.0, theta=float(rng.uniform(-3, 3)))
    goal = GoalPose(x=float(rng.uniform(0, 400)), y=float(rng.uniform(0, 400)))
    a = strategy.alpha(box, goal)
    assert 0.0 <= a < 2 * math.pi
    assert strategy.alpha_bin(a, 16) == state_bin(alpha_of((box.x, box.y, box.theta),
                                                           (goal.x, goal.y)), 16)


def test_alpha_is_the_goal_direction_in_the_box_frame() -> None:
    box = Pose(x=0.0, y=0.0, theta=math.pi / 2)
    assert strategy.alpha(box, GoalPose(x=0.0, y=10.0)) == pytest.approx(0.0)
    assert strategy.alpha(box, GoalPose(x=-10.0, y=0.0)) == pytest.approx(math.pi / 2)


def test_the_reward_is_positive_when_the_box_gets_closer() -> None:
    goal = GoalPose(x=100.0, y=0.0)
    assert strategy.reward(Pose(x=0.0, y=0.0), Pose(x=10.0, y=0.0), goal, 36.0) == 10.0
    assert strategy.reward(Pose(x=10.0, y=0.0), Pose(x=0.0, y=0.0), goal, 36.0) == -10.0
    turned = GoalPose(x=100.0, y=0.0, theta=0.5)
    r = strategy.reward(Pose(x=0.0, y=0.0), Pose(x=0.0, y=0.0, theta=0.5), turned, 36.0)
    assert r == pytest.approx(18.0)
    # a half turn looks the same: no orientation error
    assert strategy.orientation_error(Pose(x=0, y=0, theta=math.pi + 0.5), turned) < 1e-12


def test_goal_reached_uses_a_safety_fraction_of_the_tolerance() -> None:
    goal = GoalPose(x=100.0, y=100.0)
    assert strategy.goal_reached(Pose(x=107.9, y=100.0), goal, ROBOT, 0.8)
    assert not strategy.goal_reached(Pose(x=108.1, y=100.0), goal, ROBOT, 0.8)
    angled = GoalPose(x=100.0, y=100.0, theta=0.0)
    assert not strategy.goal_reached(Pose(x=100.0, y=100.0, theta=0.3), angled, ROBOT, 0.8)


def test_the_push_step_is_long_far_from_the_goal_and_timed_to_stop_short_near_it() -> None:
    goal = GoalPose(x=100.0, y=100.0)
    # Far: the longest step (it was 1 s, and rounds spent 5-9x the full-force bound).
    assert PARAMS.push_duration >= 2.5
    assert strategy.step_duration(Pose(x=300.0, y=100.0), goal, PARAMS) == PARAMS.push_duration
    # Near: 0.8 of the 15 units left at the prior speed of 20 units/s ...
    assert strategy.step_duration(Pose(x=115.0, y=100.0), goal, PARAMS) == pytest.approx(0.6)
    # ... or at the speed the last push measured.
    assert strategy.step_duration(Pose(x=115.0, y=100.0), goal, PARAMS, speed=10.0) == (
        pytest.approx(1.2))
    assert strategy.step_duration(Pose(x=100.5, y=100.0), goal, PARAMS) == PARAMS.min_push


def test_the_push_step_counts_the_orientation_still_to_turn() -> None:
    turned = GoalPose(x=100.0, y=100.0, theta=math.pi / 2)
    at = Pose(x=100.0, y=100.0, theta=math.pi / 2 - 0.5)
    want = PARAMS.approach_fraction * PARAMS.orientation_weight * 0.5 / PARAMS.push_speed
    assert strategy.step_duration(at, turned, PARAMS) == pytest.approx(want)


def test_a_waypoint_is_pushed_all_the_way_to() -> None:
    waypoint = GoalPose(x=100.0, y=100.0)
    at = Pose(x=70.0, y=100.0)
    assert strategy.step_duration(at, waypoint, PARAMS, final=False) == pytest.approx(1.5)
    assert strategy.step_duration(at, waypoint, PARAMS) == pytest.approx(1.2)  # the goal: 0.8
