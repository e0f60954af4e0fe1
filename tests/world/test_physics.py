"""The pymunk world: determinism, pushes, walls, contacts and the robots' senses."""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np
import pytest

from world.geometry import box_to_world, net_wrench, robot_positions, world_to_box
from world.physics import (
    CONTACT_TOLERANCE,
    DriveCommand,
    PushCommand,
    RobotCommand,
    Snapshot,
    World,
    mean_footprint_radius,
)
from world.scenario import parse_scenario, resolve

SIZE = (60.0, 40.0)
UP = math.pi / 2  # push direction +y in the box frame
# Perimeter locations on the box's -y face (walk from the +x face's middle, counter-clockwise):
# x = -20, 0, +20 on the bottom face.
BOTTOM = (0.65, 0.75, 0.85)


def make_world(box: Sequence[float] = (200, 200, 0), goal: Sequence[float] = (300, 300),
               robots: Sequence[Sequence[float]] = (), extra: str = "", count: int = 3) -> World:
    """A world with the box and the first robots where asked (the rest drawn from the seed)."""
    poses = ", ".join(f"[{float(p[0])!r}, {float(p[1])!r}]" for p in robots)
    text = (f"[box]\npose = {list(map(float, box))}\n[goal]\npose = {list(map(float, goal))}\n"
            f"[robots]\ncount = {count}\nposes = [{poses}]\n{extra}")
    return World(resolve(parse_scenario(text, "test")))


def standing(betas: Sequence[float],
             box: Sequence[float] = (200, 200, 0)) -> list[tuple[float, float]]:
    """World positions where robots stand to push at ``betas`` on a box at ``box``."""
    x, y, deg = box
    points = box_to_world((x, y, math.radians(deg)), robot_positions(list(betas), SIZE, 8.0))
    return [(float(px), float(py)) for px, py in points]


def pushers(world: World, betas: Sequence[float], theta: float) -> dict[str, RobotCommand]:
    return {rid: PushCommand(b, theta, 1e9) for rid, b in zip(world.robot_ids, betas, strict=False)}


def run(world: World, commands: dict[str, RobotCommand], ticks: int) -> list[Snapshot]:
    return [world.step(commands) for _ in range(ticks)]


def scripted(seed: int, ids: Sequence[str], ticks: int) -> Iterator[dict[str, RobotCommand]]:
    """Pseudo-random drive and push commands (some robots idle) from a seeded generator."""
    rng = np.random.default_rng(seed)
    for _ in range(ticks):
        cmds: dict[str, RobotCommand] = {}
        for rid in ids:
            kind = rng.integers(3)
            if kind == 0:
                cmds[rid] = DriveCommand(*rng.uniform(-60, 60, size=2))
            elif kind == 1:
                cmds[rid] = PushCommand(rng.uniform(), rng.uniform(-math.pi, math.pi), 4000.0)
        yield cmds


def test_same_seed_same_commands_same_trajectory() -> None:
    extra = "[[obstacles]]\ncenter = [320, 100]\nsize = [40, 40]\n"
    betas = BOTTOM
    a = make_world(robots=standing(betas), extra=extra)
    b = make_world(robots=standing(betas), extra=extra)
    for i, cmds in enumerate(scripted(3, a.robot_ids, 600)):
        if i < 100:  # start with a real push so the box moves, then chaos
            cmds = pushers(a, betas, UP)
        assert a.step(cmds) == b.step(cmds)
        assert [a.sense(r) for r in a.robot_ids] == [b.sense(r) for r in b.robot_ids]
    assert a.snapshot().box.y > 210  # the script did move the box


def test_a_push_repeated_or_changed_moves_the_box_as_a_world_that_forgets_it(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """The world keeps each push's box-frame shape between ticks (a robot repeats its Push all
    round): a world that keeps them and one made to forget them every tick step alike, through
    pushes held for many ticks, changed in direction or in force only, taken back, mixed with
    drives, and more of them than it keeps (so it starts over)."""
    monkeypatch.setattr("world.physics._PUSH_SHAPES", 8)
    kept, forgetful = make_world(robots=standing(BOTTOM)), make_world(robots=standing(BOTTOM))
    max_force = kept.resolved.scenario.robots.max_force

    def at(theta: float, force: float) -> dict[str, RobotCommand]:
        return {r: PushCommand(b, theta, force) for r, b in zip(kept.robot_ids, BOTTOM,
                                                                  strict=False)}

    held = ([at(UP, max_force)] * 40 + [at(UP + 0.3, max_force)] * 20
            + [at(UP + 0.3, 0.25 * max_force)] * 20 + [at(UP, max_force)] * 10)
    for cmds in [*held, *scripted(5, kept.robot_ids, 200), *held]:
        forgetful._push_shapes.clear()
        assert kept.step(cmds) == forgetful.step(cmds)
    assert 0 < len(kept._push_shapes) <= 8  # it kept some, and no more than it may
    assert kept.snapshot().box.y > 210  # the held pushes moved the box


def test_different_commands_diverge() -> None:
    a, b = make_world(robots=standing(BOTTOM)), make_world(robots=standing(BOTTOM))
    run(a, pushers(a, BOTTOM, UP), 20)
    run(b, pushers(b, BOTTOM[:2], UP), 20)
    assert a.snapshot() != b.snapshot()


def test_centre_push_translates_without_turning() -> None:
    world = make_world(robots=standing(BOTTOM))
    snaps = run(world, pushers(world, BOTTOM, UP), 40)
    box = snaps[-1].box
    assert box.y - 200 > 40 and abs(box.x - 200) < 1e-6
    assert abs(box.theta) < 1e-6
    assert all(r.in_contact and r.push_applied for r in snaps[-1].robots)


def test_push_along_x_moves_box_along_x() -> None:
    betas = (0.44, 0.56)  # the -x face, above and below its middle
    world = make_world(robots=standing(betas))
    box = run(world, pushers(world, betas, 0.0), 40)[-1].box
    assert box.x - 200 > 10 and abs(box.y - 200) < 1e-6 and abs(box.theta) < 1e-6


def test_speeds_three_robots_fast_two_slowly_one_not_at_all() -> None:
    speeds = []
    for n in (1, 2, 3):
        betas = {1: (0.75,), 2: (0.69, 0.81), 3: BOTTOM}[n]
        world = make_world(robots=standing(betas))
        box = run(world, pushers(world, betas, UP), 30)[-1].box
        speeds.append(math.hypot(box.vx, box.vy))
    assert speeds[0] == 0.0
    assert 3.0 < speeds[1] < speeds[2]
    assert 10.0 <= speeds[2] <= 25.0


@pytest.mark.parametrize("betas", [(0.79, 0.88), (0.62, 0.71)])
def test_off_centre_push_turns_the_way_the_torque_says(betas: tuple[float, float]) -> None:
    _, torque = net_wrench(np.array(betas), np.full(2, UP), SIZE)
    world = make_world(robots=standing(betas))
    box = run(world, pushers(world, betas, UP), 20)[-1].box
    assert math.copysign(1.0, box.theta) == math.copysign(1.0, float(torque))
    assert abs(box.theta) > math.radians(10)  # visibly


def test_box_stops_soon_after_pushing_ends() -> None:
    world = make_world(robots=standing(BOTTOM))
    run(world, pushers(world, BOTTOM, UP), 20)
    after = run(world, {}, 3)[-1].box
    assert (after.vx, after.vy, after.omega) == (0.0, 0.0, 0.0)


def test_box_pushed_into_wall_stops_inside() -> None:
    betas = (0.44, 0.56)
    start = (320, 200, 0)
    world = make_world(box=start, goal=(50, 50), robots=standing(betas, start))
    snaps = run(world, pushers(world, betas, 0.0), 100)
    for s in snaps:
        corners = box_to_world((s.box.x, s.box.y, s.box.theta),
                               [[30, 20], [-30, 20], [-30, -20], [30, -20]])
        assert corners[:, 0].max() <= 400 + 0.2
    assert snaps[-1].box.x > 365 and abs(snaps[-1].box.vx) < 0.5


def _rect_gap(x: float, y: float, pose: tuple[float, float, float],
              size: tuple[float, float]) -> float:
    rel = abs(world_to_box(pose, [x, y]))
    return math.hypot(max(rel[0] - size[0] / 2, 0), max(rel[1] - size[1] / 2, 0))


def test_robots_driven_hard_never_overlap_anything() -> None:
    extra = "[[obstacles]]\ncenter = [100, 300]\nsize = [40, 40]\n"
    starts = [(200, 150), (200, 320), (60, 300), (350, 60), (350, 110)]
    world = make_world(robots=starts, extra=extra, count=5)
    aims = [(0, 200), (0, -200), (200, 0), (-200, -200), (0, -200)]  # box, box, obstacle...
    cmds: dict[str, RobotCommand] = {r: DriveCommand(*v)
                                     for r, v in zip(world.robot_ids, aims, strict=True)}
    # Discrete collision: a disc may sink at most one substep's travel (40/60) before pymunk
    # pushes it back out, plus pymunk's collision slop (0.1). Passing through would be ~16.
    slop = 40 / 60 + 0.1
    for tick in range(300):
        if tick == 150:  # then swing round: walls, each other
            cmds = {r: DriveCommand(*v) for r, v in zip(world.robot_ids, [(-200, 0), (200, 0),
                                                 (0, 200), (0, 200), (0, 200)], strict=True)}
        snap = world.step(cmds)
        box = (snap.box.x, snap.box.y, snap.box.theta)
        for i, r in enumerate(snap.robots):
            assert min(r.x, r.y, 400 - r.x, 400 - r.y) >= 8 - slop
            assert _rect_gap(r.x, r.y, box, SIZE) >= 8 - slop
            assert _rect_gap(r.x, r.y, (100, 300, 0), (40, 40)) >= 8 - slop
            for q in snap.robots[:i]:
                assert math.hypot(r.x - q.x, r.y - q.y) >= 16 - slop
    assert all(min(r.x, r.y, 400 - r.x, 400 - r.y) >= 8 - 0.15 for r in snap.robots)  # at rest
    assert math.hypot(snap.box.x - 200, snap.box.y - 200) < 1.0  # driving cannot push the box


def test_push_without_contact_applies_nothing_and_holds_still() -> None:
    world = make_world(robots=[(100, 100), (300, 300)])
    snaps = run(world, {"robot-1": PushCommand(0.75, UP, 3300.0),
                        "robot-2": PushCommand(0.7, UP, 3300.0)}, 10)
    last = snaps[-1]
    assert (last.box.x, last.box.y, last.box.theta) == (200.0, 200.0, 0.0)
    for r, start in zip(last.robots, [(100, 100), (300, 300)], strict=False):
        assert not r.in_contact and not r.push_applied
        assert math.hypot(r.x - start[0], r.y - start[1]) < 1e-6


def test_infeasible_push_pulls_nothing() -> None:
    world = make_world(robots=standing(BOTTOM))
    last = run(world, pushers(world, BOTTOM, -UP), 20)[-1]  # away from the box: a pull
    assert all(r.in_contact and not r.push_applied for r in last.robots)
    assert (last.box.x, last.box.y) == (200.0, 200.0)


def test_push_counts_only_within_tolerance() -> None:
    (nx, ny), (fx, fy) = standing([0.75, 0.65])
    near, far = (nx, ny - (CONTACT_TOLERANCE - 1)), (fx, fy - (CONTACT_TOLERANCE + 1))
    world = make_world(robots=[near, far])
    snap = world.step({"robot-1": PushCommand(0.75, UP, 1.0),
                       "robot-2": PushCommand(0.65, UP, 1.0)})
    assert [r.in_contact for r in snap.robots[:2]] == [True, False]


def test_drive_is_clipped_to_max_speed() -> None:
    world = make_world(robots=[(60, 60)])
    snap = run(world, {"robot-1": DriveCommand(300.0, 0.0)}, 10)[-1]
    assert snap.robots[0].vx == pytest.approx(40.0, abs=0.5)


def test_unknown_robot_and_non_finite_commands_are_refused() -> None:
    world = make_world()
    with pytest.raises(ValueError, match="unknown robot"):
        world.step({"robot-9": DriveCommand(0.0, 0.0)})
    with pytest.raises(ValueError, match="non-finite"):
        PushCommand(0.1, math.nan, 1.0)


def test_sense_sees_the_box_only_within_range() -> None:
    world = make_world(robots=[(200, 228), (200, 380), (20, 20)])
    near, far, corner = (world.sense(r) for r in world.robot_ids)
    assert near.box is not None and (near.box.x, near.box.y) == (200.0, 200.0)
    assert near.touching_box and not far.touching_box
    assert far.box is None  # 160 units away from the box's top face
    assert {w.wall for w in corner.walls} == {"west", "south"}
    assert [o.id for o in near.robots] == []
    assert all(abs(w.distance - 20.0) < 1e-9 for w in corner.walls)


def test_odometry_is_noisy_small_and_repeatable() -> None:
    world = make_world(robots=[(100, 100)])
    a, b = world.sense("robot-1"), world.sense("robot-1")
    assert a == b
    assert 0 < math.hypot(a.pose.x - 100, a.pose.y - 100) < 3.0
    world.step({})
    assert world.sense("robot-1").pose != a.pose


def test_odometry_noise_depends_on_the_tick_alone_not_on_who_read_it() -> None:
    read_every_tick, read_at_the_end = make_world(robots=[(100, 100)]), make_world(
        robots=[(100, 100)])
    seen = set()
    for _ in range(300):  # past the first block of pre-drawn noise
        seen.add(read_every_tick.sense("robot-1").pose)
        read_every_tick.step({})
        read_at_the_end.step({})
    assert read_every_tick.sense("robot-1") == read_at_the_end.sense("robot-1")
    assert len(seen) == 300  # fresh noise every tick, also across blocks


def test_bumped_when_driving_into_a_wall() -> None:
    world = make_world(robots=[(20, 100)])
    world.step({"robot-1": DriveCommand(0.0, 0.0)})
    assert not world.sense("robot-1").bumped
    run(world, {"robot-1": DriveCommand(-40.0, 0.0)}, 10)
    reading = world.sense("robot-1")
    assert reading.bumped and not reading.touching_box


def test_goal_reached_and_angle_mod_half_turn() -> None:
    world = make_world(box=(200, 200, 0), goal=(205, 200))
    assert world.snapshot().complete
    world.set_goal(200.0, 200.0, math.pi)  # a half turn looks the same
    assert world.is_complete()
    world.set_goal(200.0, 200.0, math.pi / 2)
    assert not world.is_complete()
    assert not world.snapshot().complete  # a goal change is seen by the next snapshot
    target = world.set_goal(10.0, 380.0)
    assert (target.effective.x, target.effective.y) == (31.0, 369.0)
    assert world.snapshot().goal == target.effective


def test_goal_events_take_effect_at_their_time() -> None:
    world = make_world(extra="[[events]]\nat = 1.0\ngoal = [340, 60]\n")
    goals = [world.step({}).goal for _ in range(12)]
    assert (goals[9].x, goals[9].y) == (300.0, 300.0)  # ticks end at 0.1 ... 1.0 s
    assert (goals[10].x, goals[10].y) == (340.0, 60.0)  # the tick starting at 1.0 s


def test_snapshot_repeats_step_and_time_is_exact() -> None:
    world = make_world()
    snaps = run(world, {}, 30)
    assert world.snapshot() == snaps[-1]
    assert snaps[-1].sim_time == pytest.approx(3.0, abs=1e-12) and snaps[-1].tick == 30


def test_mean_footprint_radius_matches_a_grid() -> None:
    xs, ys = np.meshgrid(np.arange(-29.95, 30, 0.1), np.arange(-19.95, 20, 0.1))  # cell centres
    assert mean_footprint_radius(SIZE) == pytest.approx(float(np.hypot(xs, ys).mean()), rel=1e-3)


def test_bumping_a_corner_of_the_resting_box_neither_slides_nor_turns_it() -> None:
    # Robots driving at the box's corners, off its centre line. The impacts may jiggle it a
    # little, but static friction must then hold fully: a box treated as "sliding" at a
    # round-off speed would lose its spin friction and be turned by the robots' torque.
    world = make_world(robots=[(238, 215), (162, 185), (215, 160)])
    cmds: dict[str, RobotCommand] = {"robot-1": DriveCommand(-40.0, 0.0),
                                     "robot-2": DriveCommand(40.0, 0.0),
                                     "robot-3": DriveCommand(0.0, 40.0)}
    settled = run(world, cmds, 50)[-1].box
    box = run(world, cmds, 100)[-1].box
    assert math.hypot(box.x - 200, box.y - 200) < 0.1 and abs(box.theta) < 0.01
    assert abs(box.theta - settled.theta) < 1e-6 and abs(box.y - settled.y) < 1e-6


DETERMINISM_SCRIPT = """
import hashlib, math
from tests.world.test_physics import BOTTOM, UP, make_world, pushers, scripted, standing
w = make_world(robots=standing(BOTTOM))
h = hashlib.sha256()
for i, cmds in enumerate(scripted(5, w.robot_ids, 300)):
    snap = w.step(pushers(w, BOTTOM, UP) if i < 50 else cmds)
    h.update(repr(snap).encode())
    h.update(repr([w.sense(r) for r in w.robot_ids]).encode())
print(h.hexdigest())
"""


def test_same_trajectory_in_other_processes() -> None:
    # Bit-identical across processes too (hash seeds, addresses), which replay relies on.
    import os
    import subprocess
    import sys
    root = str(Path(__file__).resolve().parents[2])  # ``python -c`` imports from its cwd
    digests = {subprocess.run([sys.executable, "-c", DETERMINISM_SCRIPT], check=True, cwd=root,
                              capture_output=True, text=True,
                              env={**os.environ, "PYTHONHASHSEED": str(seed)}).stdout
               for seed in (1, 2)}
    assert len(digests) == 1 and len(next(iter(digests))) == 65


def test_public_names_exist_and_are_documented() -> None:
    import world.physics as module
    for name in module.__all__:
        assert getattr(module, name).__doc__, name


def test_sightings_are_every_other_robot_in_range_with_pymunk_s_distance() -> None:
    # Found for all robots at once (an array of gaps); each must still be exactly what
    # measuring one pair at a time gives, in id order, and nothing out of range.
    world = make_world(count=12, extra="[world]\nsize = [300, 300]\n")
    for cmds in scripted(3, world.robot_ids, 40):
        world.step(cmds)
        truth = {r.id: (r.x, r.y) for r in world.snapshot().robots}
        reach = world.resolved.scenario.robots.sensor_range
        radius = world.resolved.scenario.robots.radius
        for rid in world.robot_ids:
            mx, my = truth[rid]
            expected = [(other, x, y, math.sqrt((x - mx) ** 2 + (y - my) ** 2) - radius)
                        for other, (x, y) in truth.items()
                        if other != rid and math.sqrt((x - mx) ** 2 + (y - my) ** 2) - radius
                        <= reach]
            got = [(s.id, s.x, s.y, s.distance) for s in world.sense(rid).robots]
            assert got == expected
    assert any(world.sense(r).robots for r in world.robot_ids)  # some robot saw another
