"""The planner: the goal when the way is clear, a detour corner when an obstacle is in the way."""

from __future__ import annotations

import math

import numpy as np

from agents.learner.params import PlannerParams
from agents.learner.planner import Obstacle, blocked, subgoal

ARENA = (400.0, 400.0)
CLEAR = 0.5 * math.hypot(60.0, 40.0) + 20.0  # box half-diagonal + robot diameter
WALL = 20.0
PARAMS = PlannerParams()
WALL_BLOCK = Obstacle((200.0, 200.0), (40.0, 120.0))


def plan(start: tuple[float, float], goal: tuple[float, float],
         obstacles: tuple[Obstacle, ...]) -> tuple[float, float]:
    return subgoal(start, goal, obstacles, ARENA, CLEAR, WALL, PARAMS)


def grown(o: Obstacle, by: float) -> np.ndarray:
    (cx, cy), (w, h) = o.center, o.size
    return np.array([[cx - w / 2 - by, cy - h / 2 - by, cx + w / 2 + by, cy + h / 2 + by]])


def crosses(a: tuple[float, float], b: tuple[float, float], o: Obstacle, by: float) -> bool:
    return bool(blocked(np.array([a]), np.array([b]), grown(o, by))[0])


def test_goal_when_there_are_no_obstacles_or_the_way_is_clear() -> None:
    assert plan((50.0, 50.0), (350.0, 350.0), ()) == (350.0, 350.0)
    off_line = Obstacle((80.0, 320.0), (40.0, 40.0))
    assert plan((50.0, 50.0), (350.0, 350.0), (off_line,)) == (350.0, 350.0)


def test_detours_around_an_obstacle_between_box_and_goal() -> None:
    start, goal = (60.0, 200.0), (340.0, 200.0)
    sub = plan(start, goal, (WALL_BLOCK,))
    assert sub != goal
    assert not crosses(start, sub, WALL_BLOCK, CLEAR)
    assert not crosses(sub, goal, WALL_BLOCK, CLEAR) or plan(sub, goal, (WALL_BLOCK,)) != goal


def test_following_subgoals_reaches_the_goal_without_touching_the_obstacle() -> None:
    pos, goal = (60.0, 210.0), (340.0, 190.0)
    for _ in range(10):
        nxt = plan(pos, goal, (WALL_BLOCK,))
        assert not crosses(pos, nxt, WALL_BLOCK, CLEAR - 1e-6)
        pos = nxt
        if pos == goal:
            break
    assert pos == goal


def test_deterministic_and_robust_when_starting_inside_the_clearance() -> None:
    start, goal = (60.0, 200.0), (340.0, 200.0)
    assert plan(start, goal, (WALL_BLOCK,)) == plan(start, goal, (WALL_BLOCK,))
    hugging = (200.0 - 20.0 - 5.0, 200.0)  # 5 units from the raw obstacle's face
    sub = plan(hugging, goal, (WALL_BLOCK,))
    assert sub != goal and all(map(math.isfinite, sub))
    assert not crosses(hugging, sub, WALL_BLOCK, 0.0)  # never through the obstacle itself


def test_goal_next_to_a_wall_is_still_reachable() -> None:
    # the paper's goal (10, 380) cannot hold the box's centre inside the walls' clearance
    box = Obstacle((200.0, 300.0), (200.0, 30.0))
    sub = plan((200.0, 150.0), (10.0, 380.0), (box,))
    assert sub != (10.0, 380.0) and 0 <= sub[0] <= 400 and 0 <= sub[1] <= 400


def test_blocked_segment_cases() -> None:
    rect = np.array([[0.0, 0.0, 10.0, 10.0]])
    seg = [((-5.0, 5.0), (15.0, 5.0), True), ((-5.0, 10.0), (15.0, 10.0), False),
           ((-5.0, -5.0), (0.0, 0.0), False), ((5.0, 5.0), (5.0, 5.0), False),
           ((5.0, -5.0), (5.0, 15.0), True), ((-5.0, 12.0), (15.0, 12.0), False),
           ((-1.0, 9.0), (1.0, 11.0), False), ((-1.0, 8.0), (1.0, 11.0), True)]
    got = blocked(np.array([s[0] for s in seg]), np.array([s[1] for s in seg]), rect)
    assert got.tolist() == [s[2] for s in seg]
