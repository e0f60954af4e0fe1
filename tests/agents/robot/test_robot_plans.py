"""The leader's own plans: the fallback (feasible, toward the goal, only where robots can
stand), the stagnation perturbation, the matching of robots to contacts, reachability."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from agents.robot import plans
from agents.robot.params import BehaviourParams, RobotParams
from agents.robot.strategy import alpha
from protocol.messages import Assignment, GoalPose, Obstacle, Pose
from world.geometry import feasible, net_wrench, robot_positions, wrap_angle

ROBOT = RobotParams()
PARAMS = BehaviourParams()
TEAM = ["robot-1", "robot-2", "robot-3"]


@pytest.mark.parametrize("seed", range(16))
def test_the_fallback_pushes_toward_the_goal_from_where_robots_fit(seed: int) -> None:
    rng = np.random.default_rng(seed)
    box = Pose(x=200.0, y=200.0, theta=float(rng.uniform(-3, 3)))
    goal = GoalPose(x=float(rng.uniform(20, 380)), y=float(rng.uniform(20, 380)))
    plan = plans.fallback(box, goal, TEAM, {}, [], ROBOT, PARAMS)
    assert 2 <= len(plan) <= 3 and len({a.robot for a in plan}) == len(plan)
    betas = np.array([a.beta for a in plan])
    thetas = np.array([a.theta for a in plan])
    assert feasible(betas, thetas, ROBOT.box_size).all()
    force, _ = net_wrench(betas, thetas, ROBOT.box_size, 1.0)
    heading = math.atan2(force[1], force[0])
    off = abs(wrap_angle(heading - alpha(box, goal)))
    assert off < math.radians(45.0), "the fallback's net push does not head for the goal"
    stands = robot_positions(betas, ROBOT.box_size, ROBOT.radius)
    for i in range(len(plan)):
        for j in range(i):
            assert np.linalg.norm(stands[i] - stands[j]) >= 2 * ROBOT.radius


def test_the_fallback_skips_faces_against_a_wall_and_blocked_contacts() -> None:
    box = Pose(x=200.0, y=21.0)  # the -y face is 1 unit off the wall: nobody fits there
    goal = GoalPose(x=200.0, y=380.0)  # straight up: the ideal push is from below
    plan = plans.fallback(box, goal, TEAM, {}, [], ROBOT, PARAMS)
    assert plan, "pushing from the sides, up the cone, still helps"
    for a in plan:
        assert not 0.6 < a.beta < 0.9  # none on the bottom face
    avoid = [a.beta for a in plan]
    again = plans.fallback(box, goal, TEAM, {}, [], ROBOT, PARAMS, avoid)
    assert not {round(a.beta, 4) for a in again} & {round(b, 4) for b in avoid}
    everything = [k / 64 for k in range(64)]  # every contact failed: try them again, not none
    assert plans.fallback(box, goal, TEAM, {}, [], ROBOT, PARAMS, everything) == plan


def test_the_fallback_gives_the_nearest_robot_each_contact() -> None:
    box = Pose(x=200.0, y=200.0)
    goal = GoalPose(x=380.0, y=200.0)  # pushed from the -x face
    where = {"robot-1": (300.0, 300.0), "robot-2": (150.0, 200.0), "robot-3": (300.0, 100.0)}
    plan = plans.fallback(box, goal, TEAM, where, [], ROBOT, PARAMS)
    centre = min(plan, key=lambda a: abs(a.beta - 0.5))
    assert centre.robot == "robot-2"


def test_the_fallback_avoids_obstacles() -> None:
    box = Pose(x=200.0, y=200.0)
    goal = GoalPose(x=380.0, y=200.0)
    block = Obstacle(x=160.0, y=200.0, width=10.0, height=100.0)  # hugging the -x face
    plan = plans.fallback(box, goal, TEAM, {}, [block], ROBOT, PARAMS)
    assert all(abs(a.beta - 0.5) > 0.1 for a in plan)


def test_a_perturbed_strategy_differs_and_stays_feasible() -> None:
    plan = [Assignment(robot=r, beta=b, theta=0.0) for r, b in zip(TEAM, (0.45, 0.5, 0.55),
                                                                   strict=True)]
    moved = plans.perturb(plan, np.random.default_rng(1), ROBOT, PARAMS)
    assert not plans.same_strategy(plan, moved)
    assert plans.same_strategy(plan, list(reversed(plan)))
    betas = np.array([a.beta for a in moved])
    assert feasible(betas, np.array([a.theta for a in moved]), ROBOT.box_size).all()
    assert all(0.0 <= b < 1.0 for b in betas)


def test_match_gives_each_push_to_the_robot_that_walks_least() -> None:
    box = Pose(x=200.0, y=200.0)
    left, right = plans.stand_point(0.5, box, ROBOT), plans.stand_point(0.0, box, ROBOT)
    crossed = [Assignment(robot="robot-1", beta=0.0, theta=math.pi),   # robot-1 is on the left
               Assignment(robot="robot-2", beta=0.5, theta=0.0)]       # robot-2 on the right
    where = {"robot-1": (left[0] - 30.0, left[1]), "robot-2": (right[0] + 30.0, right[1])}
    matched = plans.match(crossed, where, box, ROBOT)
    assert [(a.robot, a.beta) for a in matched] == [("robot-2", 0.0), ("robot-1", 0.5)]
    assert plans.same_strategy(matched, crossed)
    assert plans.match(crossed, {}, box, ROBOT) == crossed  # no positions: as given


@pytest.mark.parametrize("seed", range(6))
def test_match_is_the_shortest_total_walk(seed: int) -> None:
    rng = np.random.default_rng(seed)
    box = Pose(x=200.0, y=200.0, theta=float(rng.uniform(-3, 3)))
    slots = [Assignment(robot=r, beta=float(b), theta=0.0)
             for r, b in zip(TEAM, rng.uniform(0, 1, 3), strict=True)]
    where = {r: (float(rng.uniform(0, 400)), float(rng.uniform(0, 400))) for r in TEAM}

    def walk(plan: list[Assignment]) -> float:
        return sum(math.dist(where[a.robot], plans.stand_point(a.beta, box, ROBOT)) for a in plan)

    best = min(walk([a.model_copy(update={"robot": r}) for a, r in zip(slots, order,
                                                                          strict=True)])
               for order in itertools.permutations(TEAM))
    assert walk(plans.match(slots, where, box, ROBOT)) == pytest.approx(best)


@pytest.mark.parametrize("seed", range(3))
def test_a_large_team_is_matched_for_the_shortest_total_walk_too(seed: int) -> None:
    # Eight robots: beyond the orders tried one by one (the Hungarian method's case); the
    # answer must be as short as the best of all 8! orders.
    rng = np.random.default_rng(seed)
    team = [f"robot-{k}" for k in range(1, 9)]
    box = Pose(x=200.0, y=200.0, theta=float(rng.uniform(-3, 3)))
    slots = [Assignment(robot=r, beta=k / 8, theta=0.0) for k, r in enumerate(team)]
    where = {r: (float(rng.uniform(0, 400)), float(rng.uniform(0, 400))) for r in team}
    stands = [plans.stand_point(a.beta, box, ROBOT) for a in slots]
    best = min(sum(math.dist(where[r], p) for r, p in zip(order, stands, strict=True))
               for order in itertools.permutations(team))
    matched = plans.match(slots, where, box, ROBOT)
    assert sorted(a.robot for a in matched) == team and plans.same_strategy(matched, slots)
    assert sum(math.dist(where[a.robot], plans.stand_point(a.beta, box, ROBOT))
               for a in matched) == pytest.approx(best)


def test_spaced_leaves_out_a_contact_whose_standing_point_is_taken() -> None:
    box = Pose(x=200.0, y=200.0)
    # On the 200-unit perimeter of the default box 0.08 is a robot's diameter (16) along a face.
    plan = [Assignment(robot="robot-1", beta=0.5, theta=0.0),
            Assignment(robot="robot-2", beta=0.5, theta=0.0),    # the same spot
            Assignment(robot="robot-3", beta=0.53, theta=0.0),   # 6 units along: overlaps
            Assignment(robot="robot-4", beta=0.58, theta=0.0)]   # side by side: fits
    assert [a.robot for a in plans.spaced(plan, box, ROBOT)] == ["robot-1", "robot-4"]
    assert plans.spaced([], box, ROBOT) == []


def test_a_contact_against_a_wall_or_an_obstacle_is_unreachable() -> None:
    box = Pose(x=200.0, y=21.0)  # the -y face one unit off the wall
    assert not plans.reachable(0.75 - 0.05, box, [], ROBOT, PARAMS)  # on the bottom face
    assert plans.reachable(0.25, box, [], ROBOT, PARAMS)  # the top face
    free = Pose(x=200.0, y=200.0)
    block = Obstacle(x=160.0, y=200.0, width=10.0, height=100.0)  # hugging the -x face
    assert not plans.reachable(0.5, free, [block], ROBOT, PARAMS)
    assert plans.reachable(0.0, free, [block], ROBOT, PARAMS)
