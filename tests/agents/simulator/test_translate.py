"""The world's messages: built in one validation call, equal to what the constructors give."""

from __future__ import annotations

import math

import pytest

from agents.simulator.translate import WALL_NAMES, ground_truth, sense_message
from protocol import messages as m
from protocol.codec import encode
from world.physics import DriveCommand, SenseReading, Snapshot, World
from world.scenario import load_scenario, resolve
from world.scenarios import shipped_scenarios


def by_constructors(reading: SenseReading) -> m.Sense:
    box = reading.box
    return m.Sense(
        robot=reading.robot, tick=reading.tick,
        odometry=m.Pose(x=reading.pose.x, y=reading.pose.y, theta=reading.pose.theta),
        vx=reading.vx, vy=reading.vy,
        box=None if box is None else m.Pose(x=box.x, y=box.y, theta=box.theta),
        robots=[m.SensedRobot(id=r.id, x=r.x, y=r.y) for r in reading.robots],
        walls={WALL_NAMES[w.wall]: max(0.0, w.distance) for w in reading.walls},
        obstacles=[m.Obstacle(x=o.x, y=o.y, width=o.width, height=o.height)
                   for o in reading.obstacles],
        touching_box=reading.touching_box, bumped=reading.bumped)


def truth_by_constructors(snap: Snapshot) -> m.GroundTruth:
    return m.GroundTruth(
        tick=snap.tick, box=m.Pose(x=snap.box.x, y=snap.box.y, theta=snap.box.theta),
        robots=[m.RobotPose(id=r.id, x=r.x, y=r.y, theta=r.theta) for r in snap.robots],
        goal=m.GoalPose(x=snap.goal.x, y=snap.goal.y, theta=snap.goal.theta),
        complete=snap.complete)


@pytest.mark.parametrize("name", ["paper", "obstacles", "swarm-24"])
def test_senses_and_truth_equal_the_constructors_and_encode_alike(name: str) -> None:
    world = World(resolve(load_scenario(shipped_scenarios()[name])))
    seen_box = seen_robot = False
    for k in range(60):
        world.step({r: DriveCommand(40 * math.cos(k / 7 + i), 40 * math.sin(k / 5 + i))
                    for i, r in enumerate(world.robot_ids)})
        for rid in world.robot_ids:
            reading = world.sense(rid)
            got, want = sense_message(reading), by_constructors(reading)
            assert got == want and encode(got) == encode(want)
            assert got.model_fields_set == want.model_fields_set
            seen_box |= got.box is not None
            seen_robot |= bool(got.robots)
        snap = world.snapshot()
        assert encode(ground_truth(snap)) == encode(truth_by_constructors(snap))
    assert seen_box or seen_robot  # the comparison covered the optional parts too


def test_a_non_finite_reading_is_still_refused() -> None:
    world = World(resolve(load_scenario(shipped_scenarios()["paper"])))
    reading = world.sense(world.robot_ids[0])
    bad = SenseReading(**{**reading.__dict__, "vx": math.nan})
    with pytest.raises(ValueError, match="finite"):
        sense_message(bad)
