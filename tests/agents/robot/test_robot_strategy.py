"""The leader's arithmetic: alpha and its bin (as the learner bins it), the reward's sign, "at
the goal", the fallback strategy (feasible, toward the goal, only where robots can stand) and
the stagnation perturbation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents.learner.qlearning import alpha_of, state_bin
from agents.robot import strategy
from agents.robot.params import BehaviourParams, RobotParams
from protocol.messages import Assignment, GoalPose, Obstacle, Pose
from world.geometry import feasible, net_wrench, robot_positions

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


@pytest.mark.parametrize("seed", range(16))
def test_the_fallback_pushes_toward_the_goal_from_where_robots_fit(seed: int) -> None:
    rng = np.random.default_rng(seed)
    box = Pose(x=200.0, y=200.0, theta=float(rng.uniform(-3, 3)))
    goal = GoalPose(x=float(rng.uniform(20, 380)), y=float(rng.uniform(20, 380)))
    plan = strategy.fallback(box, goal, TEAM, {}, [], ROBOT, PARAMS)
    assert 2 <= len(plan) <= 3 and len({a.robot for a in plan}) == len(plan)
    betas = np.array([a.beta for a in plan])
    thetas = np.array([a.theta for a in plan])
    assert feasible(betas, thetas, ROBOT.box_size).all()
    force, _ = net_wrench(betas, thetas, ROBOT.box_size, 1.0)
    heading = math.atan2(force[1], force[0])
    off = abs(math.remainder(heading - strategy.alpha(box, goal), 2 * math.pi))
    assert off < math.radians(45.0), "the fallback's net push does not head for the goal"
    stands = robot_positions(betas, ROBOT.box_size, ROBOT.radius)
    for i in range(len(plan)):
        for j in range(i):
            assert np.linalg.norm(stands[i] - stands[j]) >= 2 * ROBOT.radius


def test_the_fallback_skips_faces_against_a_wall_and_blocked_contacts() -> None:
    box = Pose(x=200.0, y=21.0)  # the -y face is 1 unit off the wall: nobody fits there
    goal = GoalPose(x=200.0, y=380.0)  # straight up: the ideal push is from below
    plan = strategy.fallback(box, goal, TEAM, {}, [], ROBOT, PARAMS)
    assert plan, "pushing from the sides, up the cone, still helps"
    for a in plan:
        assert not 0.6 < a.beta < 0.9  # none on the bottom face
    avoid = [a.beta for a in plan]
    again = strategy.fallback(box, goal, TEAM, {}, [], ROBOT, PARAMS, avoid)
    assert not {round(a.beta, 4) for a in again} & {round(b, 4) for b in avoid}


def test_the_fallback_gives_the_nearest_robot_each_contact() -> None:
    box = Pose(x=200.0, y=200.0)
    goal = GoalPose(x=380.0, y=200.0)  # pushed from the -x face
    where = {"robot-1": (300.0, 300.0), "robot-2": (150.0, 200.0), "robot-3": (300.0, 100.0)}
    plan = strategy.fallback(box, goal, TEAM, where, [], ROBOT, PARAMS)
    centre = min(plan, key=lambda a: abs(a.beta - 0.5))
    assert centre.robot == "robot-2"


def test_the_fallback_avoids_obstacles() -> None:
    box = Pose(x=200.0, y=200.0)
    goal = GoalPose(x=380.0, y=200.0)
    block = Obstacle(x=160.0, y=200.0, width=10.0, height=100.0)  # hugging the -x face
    plan = strategy.fallback(box, goal, TEAM, {}, [block], ROBOT, PARAMS)
    assert all(abs(a.beta - 0.5) > 0.1 for a in plan)


def test_a_perturbed_strategy_differs_and_stays_feasible() -> None:
    plan = [Assignment(robot=r, beta=b, theta=0.0) for r, b in zip(TEAM, (0.45, 0.5, 0.55),
                                                                   strict=True)]
    moved = strategy.perturb(plan, np.random.default_rng(1), ROBOT, PARAMS)
    assert not strategy.same_strategy(plan, moved)
    assert strategy.same_strategy(plan, list(reversed(plan)))
    betas = np.array([a.beta for a in moved])
    assert feasible(betas, np.array([a.theta for a in moved]), ROBOT.box_size).all()
    assert all(0.0 <= b < 1.0 for b in betas)
