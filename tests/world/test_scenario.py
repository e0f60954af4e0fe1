"""Scenario files: shipped files load, defaults, clear errors, seeded drawing, goal clamping."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from world.geometry import box_to_world, world_to_box
from world.scenario import (
    Defaults,
    FaultEvent,
    Goal,
    GoalEvent,
    ResolvedScenario,
    ScenarioError,
    effective_goal,
    load_scenario,
    parse_scenario,
    resolve,
)
from world.scenarios import find_scenario, shipped_scenarios

SCENARIOS = list(shipped_scenarios().values())


def test_the_three_scenarios_are_shipped() -> None:
    assert {p.name for p in SCENARIOS} >= {"paper.toml", "goal-change.toml", "obstacles.toml"}


def test_a_shipped_scenario_is_found_by_name_and_a_file_wins(tmp_path: Path,
                                                             monkeypatch: pytest.MonkeyPatch
                                                             ) -> None:
    assert find_scenario("goal-change") == shipped_scenarios()["goal-change"]
    assert find_scenario("goal-change").read_text(encoding="utf-8").strip()
    monkeypatch.chdir(tmp_path)
    (tmp_path / "paper").write_text("seed = 3\n", encoding="utf-8")
    assert find_scenario("paper") == Path("paper")
    with pytest.raises(LookupError,
                       match=r"'nope' \(shipped scenarios: corner, goal-change, obstacles"):
        find_scenario("nope")


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.name)
def test_shipped_file_loads_and_resolves(path: Path) -> None:
    resolved = resolve(load_scenario(path))
    assert len(resolved.robot_poses) == resolved.scenario.robots.count
    assert resolved.scenario.source == str(path)


def test_defaults() -> None:
    s = parse_scenario("")
    assert s.seed == Defaults.SEED and s.time_limit == 300.0
    assert s.world.size == (400.0, 400.0) and s.box.size == (60.0, 40.0)
    assert s.box.pose is None and s.goal.pose is None
    assert s.goal.tolerance == 10.0 and s.robots.count == 3 and s.robots.radius == 8.0
    assert s.physics.dt == pytest.approx(1 / 60) and s.physics.control_rate == 10.0
    assert s.physics.substeps == 6 and s.obstacles == () and s.events == ()


def test_goal_change_file_matches_the_paper() -> None:
    resolved = resolve(load_scenario(next(p for p in SCENARIOS if p.name == "goal-change.toml")))
    (event,) = resolved.events
    # The paper jumps at 46 s; the team now gets there sooner, so the jump comes at 20 s.
    assert isinstance(event, GoalEvent) and event.at == 20.0
    assert (event.target.effective.x, event.target.effective.y) == (340.0, 60.0)
    assert (resolved.goal.requested.x, resolved.goal.requested.y) == (10.0, 380.0)


BAD = [
    ("[box]\ncolour = 'red'\n", "box.colour", "unknown key"),
    ("speed = 3\n", "speed", "unknown key"),
    ("[box]\npose = [100, 100]\n", "box.pose", "expected [x, y, deg]"),
    ("[box]\npose = [5, 5, 0]\n", "box.pose", "outside the arena"),
    ("[box]\nmass = nan\n", "box.mass", "finite"),
    ("[box]\nsize = [-60, 40]\n", "box.size[0]", "greater than 0"),
    ("[box]\nmass = '10'\n", "box.mass", "expected a number"),
    ("[goal]\npose = [450, 100]\n", "goal.pose", "outside the arena"),
    ("[goal]\npose = [1, 2, 3, 4]\n", "goal.pose", "[x, y] or [x, y, deg]"),
    ("[robots]\ncount = 1\n", "robots.count", "greater than or equal to 2"),
    ("[robots]\ncount = 2.5\n", "robots.count", "integer"),
    ("[robots]\nposes = [[3, 100]]\n", "robots.poses[0]", "outside the arena"),
    ("[robots]\nposes = [[100, 100], [105, 100]]\n", "robots.poses[1]", "another robot"),
    ("[[events]]\nat = 10\nfault = 'kill'\n", "events[0].agent", "needs an `agent`"),
    ("[[events]]\nat = 10\nfault = 'zap'\nagent = 'learner'\n", "events[0].fault", "'kill'"),
    ("[[events]]\nat = 10\nfault = 'kill'\nagent = 'robot-9'\n", "events[0].agent",
     "unknown agent"),
    ("[[events]]\nat = 10\n", "events[0]", "exactly one of"),
    ("[[events]]\nat = 10\ngoal = [100, 100]\nfault = 'stop'\nagent = 'leader'\n",
     "events[0]", "exactly one of"),
    ("[[events]]\nat = 20\ngoal = [100, 100]\n[[events]]\nat = 10\ngoal = [200, 200]\n",
     "events[1].at", "time order"),
    ("time_limit = 30\n[[events]]\nat = 46\ngoal = [100, 100]\n", "events[0].at",
     "after time_limit"),
    ("[[obstacles]]\ncenter = [100, 100]\nsize = [50, 50]\n"
     "[[obstacles]]\ncenter = [120, 120]\nsize = [50, 50]\n", "obstacles[1]", "overlaps"),
    ("[[obstacles]]\ncenter = [390, 100]\nsize = [50, 50]\n", "obstacles[0]", "outside"),
    ("[[obstacles]]\ncenter = [100, 100]\n", "obstacles[0].size", "missing"),
    ("[box]\npose = [100, 100, 0]\n[[obstacles]]\ncenter = [120, 100]\nsize = [20, 20]\n",
     "box.pose", "overlaps obstacles[0]"),
    ("[box]\npose = [100, 100, 0]\n[robots]\nposes = [[100, 125]]\n", "robots.poses[0]",
     "overlaps the box"),
    ("[physics]\ndt = 0.5\n", "physics.control_rate", "at least one physics dt"),
    ("seed = -1\n", "seed", "greater than or equal to 0"),
    ("[box\n", "(syntax)", ""),
]


@pytest.mark.parametrize(("text", "key", "reason"), BAD, ids=[b[1] for b in BAD])
def test_bad_file_names_file_key_and_reason(tmp_path: Path, text: str, key: str,
                                            reason: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    err = info.value
    assert (err.source, err.key) == (str(path), key)
    assert reason in err.reason
    assert str(err).startswith(f"{path}: {key}: ")
    assert isinstance(err, ValueError)


def test_every_schema_problem_is_listed() -> None:
    with pytest.raises(ScenarioError) as info:
        parse_scenario("[box]\nmass = -1\nfriction = nan\n", "two.toml")
    lines = str(info.value).splitlines()
    assert lines == ["two.toml: box.mass: Input should be greater than 0 (got -1)",
                     "two.toml: box.friction: Input should be a finite number (got nan)"]


def test_missing_file_is_a_scenario_error(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match=r"nope\.toml: \(file\)"):
        load_scenario(tmp_path / "nope.toml")


def test_fault_event_resolves() -> None:
    s = parse_scenario("[[events]]\nat = 5\nfault = 'stop'\nagent = 'robot-2'\n")
    assert resolve(s).events == (FaultEvent(5.0, "stop", "robot-2"),)


def test_same_seed_same_poses_and_other_seed_others() -> None:
    a = resolve(parse_scenario("seed = 7"))
    b = resolve(parse_scenario("seed = 7"))
    c = resolve(parse_scenario("seed = 8"))
    assert (a.box_pose, a.goal, a.robot_poses) == (b.box_pose, b.goal, b.robot_poses)
    assert a.box_pose != c.box_pose and a.robot_poses != c.robot_poses


def _assert_clear(r: ResolvedScenario) -> None:
    """Drawn bodies sit inside the walls, off the obstacles and apart from each other."""
    s, box = r.scenario, r.box_pose
    rad, (ww, wh) = s.robots.radius, s.world.size
    hw, hh = s.box.size[0] / 2, s.box.size[1] / 2
    corners = box_to_world((box.x, box.y, box.theta), [[hw, hh], [-hw, hh], [-hw, -hh],
                                                        [hw, -hh]])
    assert corners.min() >= 0 and corners[:, 0].max() <= ww and corners[:, 1].max() <= wh
    grid = [[x, y] for x in range(-30, 31, 5) for y in range(-20, 21, 5)]  # points of the box
    for o in s.obstacles:
        rel = abs(world_to_box((*o.center, math.radians(o.angle)),
                               box_to_world((box.x, box.y, box.theta), grid)))
        assert not ((rel[:, 0] < o.size[0] / 2) & (rel[:, 1] < o.size[1] / 2)).any()
    for p in r.robot_poses:
        assert rad <= p.x <= ww - rad and rad <= p.y <= wh - rad
        local = abs(world_to_box((box.x, box.y, box.theta), [p.x, p.y]))
        gap = math.hypot(max(local[0] - hw, 0), max(local[1] - hh, 0))
        assert gap >= rad
        for o in s.obstacles:
            rel = abs(world_to_box((*o.center, math.radians(o.angle)), [p.x, p.y]))
            ox, oy = max(rel[0] - o.size[0] / 2, 0), max(rel[1] - o.size[1] / 2, 0)
            assert math.hypot(ox, oy) >= rad
    for i, p in enumerate(r.robot_poses):
        for q in r.robot_poses[:i]:
            assert math.hypot(p.x - q.x, p.y - q.y) >= 2 * rad
    g = r.goal.effective
    assert math.hypot(g.x - box.x, g.y - box.y) >= Defaults.GOAL_MIN_DISTANCE
    m = max(s.box.size) / 2
    assert m <= g.x <= ww - m and m <= g.y <= wh - m


OBSTACLES = """
[robots]
count = 6
[[obstacles]]
center = [200, 200]
size = [80, 80]
[[obstacles]]
center = [80, 320]
size = [60, 30]
angle = 30
"""


@pytest.mark.parametrize("seed", range(40))
def test_drawn_bodies_do_not_overlap(seed: int) -> None:
    _assert_clear(resolve(parse_scenario(f"seed = {seed}\n" + OBSTACLES)))


def test_no_room_is_a_clear_error() -> None:
    crowded = ("[world]\nsize = [100, 100]\n[box]\npose = [50, 50, 0]\n[goal]\npose = [50, 50]\n"
               "[robots]\ncount = 40\n")
    with pytest.raises(ScenarioError, match=r"robots.poses: could not place robot-\d+"):
        resolve(parse_scenario(crowded, "crowded.toml"))


def test_paper_goal_is_clamped_and_noted() -> None:
    r = resolve(parse_scenario("[goal]\npose = [10, 380]\n"
                               "[[events]]\nat = 46\ngoal = [340, 60]\n"))
    assert (r.goal.requested.x, r.goal.requested.y) == (10.0, 380.0)
    assert (r.goal.effective.x, r.goal.effective.y) == (31.0, 369.0)
    assert r.notes == ("goal (10, 380) is closer to the wall than the 60x40 box allows; "
                       "judged at (31, 369)",)
    event = r.events[0]
    assert isinstance(event, GoalEvent) and event.target.note is None


def test_goal_clamping_applies_to_goal_events_and_keeps_the_angle() -> None:
    r = resolve(parse_scenario("[[events]]\nat = 1\ngoal = [395, 2, 90]\n"))
    event = r.events[0]
    assert isinstance(event, GoalEvent)
    assert (event.target.effective.x, event.target.effective.y) == (369.0, 31.0)
    assert event.target.effective.theta == pytest.approx(math.pi / 2)
    assert len(r.notes) == 1 and "judged at (369, 31)" in r.notes[0]


def test_effective_goal_leaves_reachable_goals_alone() -> None:
    target = effective_goal(Goal(200.0, 31.0), (400.0, 400.0), (60.0, 40.0))
    assert target.effective == target.requested and target.note is None


def test_resolved_angles_are_radians() -> None:
    r = resolve(parse_scenario("[box]\npose = [200, 200, 90]\n[goal]\npose = [50, 50, 180]\n"))
    assert r.box_pose.theta == pytest.approx(math.pi / 2)
    assert r.goal.effective.theta == pytest.approx(math.pi)


def test_scenarios_built_in_code_are_checked_too() -> None:
    from world.scenario import RobotsConfig, Scenario
    with pytest.raises(ScenarioError, match=r"robots\.poses\[0\]: .* outside the arena"):
        resolve(Scenario(robots=RobotsConfig(poses=((5.0, 5.0),))))


def test_public_names_exist_and_are_documented() -> None:
    import world.scenario as module
    for name in module.__all__:
        assert getattr(module, name).__doc__, name


def test_a_box_too_big_to_draw_is_a_scenario_error() -> None:
    from world.scenario import ScenarioError, parse_scenario, resolve

    with pytest.raises(ScenarioError, match=r"<string>: (box|goal)\.pose: could not place"):
        resolve(parse_scenario("[box]\nsize = [300, 300]\n"))
