"""The pymunk objects of one world: walls, obstacles, the box with its floor friction, robots.

:func:`build_scene` adds them to a fresh space in a fixed order, so the same resolved scenario
gives the same space; :mod:`world.physics` steps it (its docstring explains the control bodies).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import pymunk
from pymunk import Vec2d

from world.scenario import Pose, ResolvedScenario

__all__ = ["Scene", "build_scene"]

# Tuned constants (arena units are cm, so forces are in kg cm / s^2).
ROBOT_MASS = 2.0  # kg; a small mobile base
# Traction of a robot's drive: 500 cm/s^2 for a 2 kg robot, a fifth of the default box's sliding
# friction, so even three robots bumping into the box cannot slide it -- only a Push does.
DRIVE_FORCE = 1000.0
TURN_RATE = 2.0 * math.pi  # rad/s; a robot turns to face its motion within half a second
WALL_RADIUS = 5.0  # units; thick enough that nothing tunnels, placed outside the arena
SURFACE_FRICTION = 0.4  # between bodies (robot on box, box on wall), not the floor
ROBOT_TYPE, WALL_TYPE, OBSTACLE_TYPE, BOX_TYPE = 1, 2, 3, 4  # pymunk collision types


@dataclass
class Scene:
    """The pymunk objects of one world, always built in the same order (so, deterministically)."""

    space: pymunk.Space
    box: pymunk.Body
    box_shape: pymunk.Poly
    floor_pivot: pymunk.PivotJoint
    floor_gear: pymunk.GearJoint
    robots: tuple[pymunk.Body, ...]
    robot_shapes: tuple[pymunk.Circle, ...]
    controls: tuple[pymunk.Body, ...]
    obstacle_shapes: tuple[pymunk.Poly, ...]


def build_scene(resolved: ResolvedScenario) -> Scene:
    """Build the space: walls, obstacles, the box with floor friction, robots with drives."""
    s = resolved.scenario
    space = pymunk.Space()  # no gravity: a top-down floor
    _add_walls(space, s.world.size)
    obstacles = tuple(_add_obstacle(space, o.center, o.size, math.radians(o.angle))
                      for o in s.obstacles)
    box, box_shape = _add_box(space, s.box.size, s.box.mass, resolved.box_pose)
    pivot, gear = _add_floor_friction(space, box)
    parts = [_add_robot(space, s.robots.radius, pose) for pose in resolved.robot_poses]
    return Scene(space, box, box_shape, pivot, gear, tuple(p[0] for p in parts),
                 tuple(p[1] for p in parts), tuple(p[2] for p in parts), obstacles)


def _add_walls(space: pymunk.Space, size: tuple[float, float]) -> None:
    w, h, r = size[0], size[1], WALL_RADIUS
    ends = [((-r, -r), (-r, h + r)), ((w + r, -r), (w + r, h + r)),
            ((-r, -r), (w + r, -r)), ((-r, h + r), (w + r, h + r))]
    for a, b in ends:  # a segment's radius inflates it, so offset it to put its face on the edge
        shape = pymunk.Segment(space.static_body, a, b, r)
        shape.friction, shape.collision_type = SURFACE_FRICTION, WALL_TYPE
        space.add(shape)


def _rect_vertices(size: tuple[float, float], angle: float = 0.0) -> list[Vec2d]:
    hw, hh = size[0] / 2.0, size[1] / 2.0
    return [Vec2d(x, y).rotated(angle) for x, y in ((hw, hh), (-hw, hh), (-hw, -hh), (hw, -hh))]


def _add_obstacle(space: pymunk.Space, center: tuple[float, float], size: tuple[float, float],
                  angle: float) -> pymunk.Poly:
    vertices = [Vec2d(*center) + v for v in _rect_vertices(size, angle)]
    shape = pymunk.Poly(space.static_body, vertices)
    shape.friction, shape.collision_type = SURFACE_FRICTION, OBSTACLE_TYPE
    space.add(shape)
    return shape


def _add_box(space: pymunk.Space, size: tuple[float, float], mass: float,
             pose: Pose) -> tuple[pymunk.Body, pymunk.Poly]:
    body = pymunk.Body()
    body.position, body.angle = (pose.x, pose.y), pose.theta
    shape = pymunk.Poly(body, _rect_vertices(size))
    shape.mass, shape.friction, shape.collision_type = mass, SURFACE_FRICTION, BOX_TYPE
    space.add(body, shape)
    return body, shape


def _add_floor_friction(space: pymunk.Space,
                        box: pymunk.Body) -> tuple[pymunk.PivotJoint, pymunk.GearJoint]:
    pivot = pymunk.PivotJoint(space.static_body, box, (0, 0), (0, 0))
    gear = pymunk.GearJoint(space.static_body, box, 0.0, 1.0)
    for joint in (pivot, gear):
        joint.max_bias = 0.0  # never pull the box back: only resist its motion, like friction
    space.add(pivot, gear)
    return pivot, gear


def _add_robot(space: pymunk.Space, radius: float,
               pose: Pose) -> tuple[pymunk.Body, pymunk.Circle, pymunk.Body]:
    body = pymunk.Body()
    body.position, body.angle = (pose.x, pose.y), pose.theta
    shape = pymunk.Circle(body, radius)
    shape.mass, shape.friction, shape.collision_type = ROBOT_MASS, SURFACE_FRICTION, ROBOT_TYPE
    control = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
    control.position, control.angle = body.position, body.angle
    pivot = pymunk.PivotJoint(control, body, (0, 0), (0, 0))
    pivot.max_bias, pivot.max_force = 0.0, DRIVE_FORCE  # velocity servo with limited traction
    gear = pymunk.GearJoint(control, body, 0.0, 1.0)
    gear.error_bias, gear.max_bias = 0.0, TURN_RATE  # turn to the set heading at TURN_RATE
    gear.max_force = DRIVE_FORCE * radius  # the same traction, at the rim
    space.add(body, shape, control, pivot, gear)
    return body, shape, control
