"""The physical world: a top-down pymunk simulation of the arena, the box and the robots.

* Fixed ``dt``; :meth:`World.step` is one control tick of ``physics.substeps`` steps. There is
  no gravity (the floor is the x-y plane); walls are static segments, obstacles static boxes.
* Floor friction on the box follows the "control body" idea of pymunk's ``examples/tank.py``: a
  ``PivotJoint`` and a ``GearJoint`` to the static body with ``max_bias = 0`` only cancel velocity,
  up to their ``max_force``. The forces are the sliding friction ``mu m g`` and its rotational
  equivalent, shared between translation and rotation by an ellipsoidal limit surface (Lee &
  Cutkosky 1991): a box that is already sliding turns easily, as a real one does.
* Robots are discs joined to kinematic control bodies (tank.py again): a :class:`DriveCommand`
  sets the control body's velocity, and the joints' ``max_force`` (the robot's traction) is far
  below the box's friction, so a robot driving into the box does not move it.
* A :class:`PushCommand` applies a force at the robot's contact point only while the robot stands
  at the push's standing point (see ``world.geometry``); the robot then tracks that point as the box
  moves. The force falls linearly with the contact's speed and vanishes at ``max_speed`` -- a
  motor's force-speed line -- which caps the box's speed (Coulomb friction alone would not).

Deterministic: no clock, no global random state; same scenario and commands, same floats.

The pymunk objects are built by :mod:`world.scene`; the readings returned are in
:mod:`world.readings` (every name of ``__all__`` is importable from here too).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
import pymunk
from pymunk import Vec2d

from world.geometry import (
    feasible,
    half_turn_error,
    perimeter_point,
    robot_positions,
    wrap_angle,
)
from world.readings import (
    BoxState,
    ObstacleReading,
    RobotSighting,
    RobotState,
    SenseReading,
    Snapshot,
    WallReading,
)
from world.scenario import Goal, GoalEvent, GoalTarget, Pose, ResolvedScenario, effective_goal
from world.scene import OBSTACLE_TYPE, ROBOT_TYPE, WALL_TYPE, Scene, build_scene

__all__ = [
    "BoxState", "DriveCommand", "ObstacleReading", "PushCommand", "RobotCommand", "RobotSighting",
    "RobotState", "Scene", "SenseReading", "Snapshot", "WallReading", "World", "build_scene",
    "mean_footprint_radius",
]

# Tuned constants (arena units are cm, so forces are in kg cm / s^2).
GRAVITY = 981.0  # cm/s^2: turns the scenario's mass and mu into a friction force
CREEP_SPEED = 0.05  # units/s; a box slower than this (also at its rim) is at rest
TRACK_TIME = 0.1  # s; a pushing robot closes its offset from the standing point in about this
CONTACT_TOLERANCE = 3.0  # units; a push only counts this close to its standing point
TOUCH_TOLERANCE = 1.0  # units; beyond pymunk's collision slop (0.1), so resting contact counts
ODOMETRY_SIGMA_XY = 0.5  # units; a few wheel-slip millimetres per reading
ODOMETRY_SIGMA_THETA = 0.01  # rad; about half a degree
_ODOMETRY_STREAM = 0x0D0  # salts the odometry seed so its noise is independent of resolve()'s
#: Ticks of odometry noise drawn at once: one generator per block of ticks, because seeding a
#: generator (~25 µs) costs far more than the draws of a tick.
_NOISE_BLOCK = 256
_WALLS = ("west", "east", "south", "north")


@dataclass(frozen=True)
class DriveCommand:
    """Velocity set-point for one tick, world frame, units/s (clipped to ``max_speed``)."""

    vx: float
    vy: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.vx) and math.isfinite(self.vy)):
            raise ValueError(f"non-finite DriveCommand {self}")


@dataclass(frozen=True)
class PushCommand:
    """Push at perimeter location ``beta`` in direction ``theta`` (box frame) with ``force``."""

    beta: float
    theta: float
    force: float

    def __post_init__(self) -> None:
        if not all(math.isfinite(v) for v in (self.beta, self.theta, self.force)):
            raise ValueError(f"non-finite PushCommand {self}")


#: What one robot's body is told for a tick.
RobotCommand = DriveCommand | PushCommand


def mean_footprint_radius(size: tuple[float, float]) -> float:
    """Mean distance of a w x h rectangle's points from its centre (closed form).

    Uniform floor pressure makes the friction torque of a box spinning in place ``mu m g`` times
    this (about 19.4 for the 60 x 40 box).
    """
    a, b = size[0] / 2.0, size[1] / 2.0
    d = math.hypot(a, b)
    total = 2 * a * b * d + a**3 * math.log((b + d) / a) + b**3 * math.log((a + d) / b)
    return total / (6.0 * a * b)


#: Push shapes remembered (a round's pushes are a few per robot; NaN keys never match, so a
#: stream of them only fills this up).
_PUSH_SHAPES = 1024


@dataclass
class _PushPlan:
    """One robot's push for the current tick, precomputed in the box frame."""

    index: int
    stand: Vec2d
    contact: Vec2d
    direction: Vec2d
    force: float
    applied: bool = False


@dataclass
class _TickLog:
    """The last tick's push plans and bumps, and the odometry noise of the tick after it."""

    plans: dict[str, _PushPlan] = field(default_factory=dict)
    bumped: set[str] = field(default_factory=set)
    snapshot: Snapshot | None = None  # ground truth now, until the goal changes
    #: Every robot's (x, y) now, read from pymunk once per tick: each robot's sense needs all
    #: of them (its sightings), and N senses reading N positions each cost O(N^2) reads.
    positions: tuple[tuple[float, float], ...] | None = None
    #: Every robot's sightings now, found for all robots at once (one array of the N^2 gaps,
    #: not N Python loops over N robots: with 24 robots that loop was most of a tick's sensing).
    sightings: tuple[tuple[RobotSighting, ...], ...] | None = None


class World:
    """The simulated arena: step it with commands, read ground truth and per-robot senses."""

    def __init__(self, resolved: ResolvedScenario) -> None:
        s = resolved.scenario
        self._resolved, self._scenario = resolved, s
        self._scene = build_scene(resolved)
        self._ids = resolved.robot_ids
        self._index = {rid: i for i, rid in enumerate(self._ids)}
        self._shape_ids: dict[pymunk.Shape, str] = dict(
            zip(self._scene.robot_shapes, self._ids, strict=True))
        self._tick, self._goal = 0, resolved.goal.effective
        self._pending = [e for e in resolved.events if isinstance(e, GoalEvent)]
        self._log = _TickLog()
        # A push's stand point, contact and direction in the box frame, by (β, θ, force): a
        # robot sends the same Push every tick of a round, and working them out again (three
        # small numpy calls) was a sixth of a 24-robot world's busy time.
        self._push_shapes: dict[tuple[float, float, float],
                                tuple[Vec2d, Vec2d, Vec2d, float]] = {}
        self._noise_block = -1
        self._noise = np.empty((0, len(self._ids), 3))
        self._friction = s.box.friction * s.box.mass * GRAVITY
        self._footprint = mean_footprint_radius(s.box.size)
        self._spin_friction = self._friction * self._footprint
        self._limits = (math.inf, math.inf)
        for other in (WALL_TYPE, OBSTACLE_TYPE, ROBOT_TYPE):
            self._scene.space.on_collision(ROBOT_TYPE, other, pre_solve=self._on_bump)

    @property
    def resolved(self) -> ResolvedScenario:
        """The scenario this world was built from."""
        return self._resolved

    @property
    def tick(self) -> int:
        """Control ticks stepped so far."""
        return self._tick

    @property
    def sim_time(self) -> float:
        """Sim seconds so far (computed from the tick, so it never drifts)."""
        return self._tick * self._scenario.physics.substeps * self._scenario.physics.dt

    @property
    def robot_ids(self) -> tuple[str, ...]:
        """``robot-1`` ... ``robot-N``."""
        return self._ids

    def step(self, commands: Mapping[str, RobotCommand]) -> Snapshot:
        """Advance one control tick; robots without a command hold still.

        Goal events of the scenario that are due (``at <= sim_time``) take effect first.
        """
        if not self._index.keys() >= commands.keys():
            unknown = sorted(set(commands) - set(self._index))
            raise ValueError(f"unknown robot ids {unknown}; expected {list(self._ids)}")
        self._apply_due_events()
        self._log = _TickLog()
        for rid in self._ids:
            self._plan(rid, commands.get(rid))
        self._substeps()
        self._tick += 1
        return self.snapshot()  # cached in the new tick's log: the publisher reads it again

    def _substeps(self) -> None:
        space, plans = self._scene.space, self._log.plans.values()
        dt, n = self._scenario.physics.dt, self._scenario.physics.substeps
        self._update_floor_friction()
        # A box at rest that nobody pushes keeps its static friction for the whole tick: drives
        # alone are too weak to slide it, so re-checking every substep would only cost time.
        idle = not plans and self._limits == (self._friction, self._spin_friction)
        for k in range(n):
            if k and not idle:
                self._update_floor_friction()
            for plan in plans:
                self._push_substep(plan)
            space.step(dt)

    def set_goal(self, x: float, y: float, theta: float | None = None) -> GoalTarget:
        """Change the goal (theta in radians); it is clamped off the walls as in a scenario."""
        s = self._scenario
        target = effective_goal(Goal(x, y, theta), s.world.size, s.box.size)
        self._goal = target.effective
        self._log.snapshot = None
        return target

    def is_complete(self) -> bool:
        """Box centre within tolerance of the effective goal (and, if it has one, its angle)."""
        box = self._scene.box
        return self._complete(box.position, box.angle)

    def snapshot(self) -> Snapshot:
        """Ground truth now (the same values :meth:`step` returned, if nothing moved since).

        Bodies move only in :meth:`step`, so the snapshot is computed once per tick (and again
        after :meth:`set_goal`)."""
        if self._log.snapshot is not None:
            return self._log.snapshot
        box = self._scene.box
        pos, vel, angle = box.position, box.velocity, box.angle
        state = BoxState(pos.x, pos.y, wrap_angle(angle), vel.x, vel.y, box.angular_velocity)
        robots = tuple([self._robot_state(i, rid) for i, rid in enumerate(self._ids)])
        self._log.snapshot = Snapshot(self._tick, self.sim_time, state, robots, self._goal,
                                      self._complete(pos, angle))
        return self._log.snapshot

    def sense(self, robot_id: str) -> SenseReading:
        """What ``robot_id``'s local sensors see now (pure: reading twice gives the same)."""
        i, robots = self._index[robot_id], self._scenario.robots
        body, box = self._scene.robots[i], self._scene.box
        pos, vel = body.position, body.velocity
        box_gap = self._scene.box_shape.point_query(pos).distance  # < 0 would be inside
        seen = Pose(box.position.x, box.position.y, wrap_angle(box.angle))
        return SenseReading(
            robot=robot_id, tick=self._tick, sim_time=self.sim_time, pose=self._odometry(i),
            vx=vel.x, vy=vel.y, box=seen if box_gap <= robots.sensor_range else None,
            robots=self._sightings(i), walls=self._walls(pos), obstacles=self._obstacles(pos),
            touching_box=box_gap <= robots.radius + TOUCH_TOLERANCE,
            bumped=robot_id in self._log.bumped)

    # -- stepping ---------------------------------------------------------------------------

    def _apply_due_events(self) -> None:
        while self._pending and self._pending[0].at <= self.sim_time + 1e-9:
            self._goal = self._pending.pop(0).target.effective

    def _plan(self, rid: str, command: RobotCommand | None) -> None:
        i = self._index[rid]
        if isinstance(command, PushCommand):
            self._log.plans[rid] = self._push_plan(i, command)
            return
        control = self._scene.controls[i]
        if command is None or (command.vx == 0.0 and command.vy == 0.0):
            control.velocity = (0.0, 0.0)  # hold still, keep the heading
            return
        vx, vy, limit = command.vx, command.vy, self._scenario.robots.max_speed
        scale = min(1.0, limit / math.hypot(vx, vy))
        control.velocity = (vx * scale, vy * scale)
        _face(control, self._scene.robots[i], math.atan2(vy, vx))

    def _push_plan(self, i: int, push: PushCommand) -> _PushPlan:
        key = (push.beta, push.theta, push.force)
        shape = self._push_shapes.get(key)
        if shape is None:
            size, robots = self._scenario.box.size, self._scenario.robots
            stand = robot_positions(push.beta, size, robots.radius)
            points, _ = perimeter_point(push.beta, size)
            ok = bool(feasible(push.beta, push.theta, size))
            force = min(max(push.force, 0.0), robots.max_force) if ok else 0.0
            if len(self._push_shapes) >= _PUSH_SHAPES:
                self._push_shapes.clear()  # a long run's old rounds: start over
            shape = self._push_shapes[key] = (
                Vec2d(*stand.tolist()), Vec2d(*points.tolist()),
                Vec2d(math.cos(push.theta), math.sin(push.theta)), force)
        return _PushPlan(i, *shape)

    def _push_substep(self, plan: _PushPlan) -> None:
        box, max_speed = self._scene.box, self._scenario.robots.max_speed
        robot, control = self._scene.robots[plan.index], self._scene.controls[plan.index]
        stand = box.local_to_world(plan.stand)
        offset = stand - robot.position
        if offset.length > CONTACT_TOLERANCE:
            control.velocity = (0.0, 0.0)  # not at its standing point: no force, hold still
            return
        direction = plan.direction.rotated(box.angle)
        if plan.force > 0.0:
            point = box.local_to_world(plan.contact)
            gain = 1.0 - box.velocity_at_world_point(point).dot(direction) / max_speed
            if gain > 0.0:  # the motor's force-speed line: no force at or beyond max_speed
                box.apply_force_at_world_point(direction * (plan.force * min(gain, 1.0)), point)
                plan.applied = True
        velocity = box.velocity_at_world_point(stand) + offset / TRACK_TIME
        control.velocity = _clip(velocity, max_speed)
        _face(control, robot, direction.angle)

    def _update_floor_friction(self) -> None:
        # Ellipsoidal limit surface: the friction wrench is split between sliding and spinning
        # in proportion to F|v| and T|w|. Below a creep speed the box is at rest and both resist
        # fully (static friction) -- else a velocity of 1e-17 would already free its rotation.
        box, f, t = self._scene.box, self._friction, self._spin_friction
        v, w = box.velocity.length, abs(box.angular_velocity)
        if v < CREEP_SPEED and w * self._footprint < CREEP_SPEED:
            limits = (f, t)
        else:
            a, b = f * v, t * w
            n = math.hypot(a, b)
            limits = (f * a / n, t * b / n)
        if limits != self._limits:  # setting a pymunk property costs more than comparing
            self._limits = limits
            self._scene.floor_pivot.max_force, self._scene.floor_gear.max_force = limits

    def _on_bump(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: object) -> None:
        for shape in arbiter.shapes:
            rid = self._shape_ids.get(shape)
            if rid is not None:
                self._log.bumped.add(rid)

    # -- reading ----------------------------------------------------------------------------

    def _complete(self, pos: Vec2d, angle: float) -> bool:
        goal, g = self._goal, self._scenario.goal
        if math.hypot(pos.x - goal.x, pos.y - goal.y) > g.tolerance:
            return False
        if goal.theta is None:
            return True
        return half_turn_error(angle, goal.theta) <= math.radians(g.angle_tolerance)

    def _robot_state(self, i: int, rid: str) -> RobotState:
        body, plan = self._scene.robots[i], self._log.plans.get(rid)
        pos, vel = body.position, body.velocity
        in_contact = plan is not None and (self._scene.box.local_to_world(plan.stand)
                                           - pos).length <= CONTACT_TOLERANCE
        return RobotState(rid, pos.x, pos.y, wrap_angle(body.angle), vel.x, vel.y, in_contact,
                          plan is not None and plan.applied)

    def _odometry(self, i: int) -> Pose:
        # The noise of a tick is a function of (seed, tick) alone: one generator per block of
        # _NOISE_BLOCK ticks, drawn for all its ticks and robots at once. So it never depends
        # on how often anyone called sense(), and reading cannot change a run.
        block, row = divmod(self._tick, _NOISE_BLOCK)
        if block != self._noise_block:
            rng = np.random.default_rng((self._scenario.seed, _ODOMETRY_STREAM, block))
            self._noise = rng.normal(size=(_NOISE_BLOCK, len(self._ids), 3))
            self._noise_block = block
        nx, ny, nt = self._noise[row, i].tolist()
        body = self._scene.robots[i]
        pos = body.position
        theta = wrap_angle(body.angle + ODOMETRY_SIGMA_THETA * nt)
        return Pose(pos.x + ODOMETRY_SIGMA_XY * nx, pos.y + ODOMETRY_SIGMA_XY * ny, theta)

    def _positions(self) -> tuple[tuple[float, float], ...]:
        if self._log.positions is None:
            self._log.positions = tuple((b.position.x, b.position.y) for b in self._scene.robots)
        return self._log.positions

    def _sightings(self, i: int) -> tuple[RobotSighting, ...]:
        if self._log.sightings is None:
            self._log.sightings = self._all_sightings()
        return self._log.sightings[i]

    def _all_sightings(self) -> tuple[tuple[RobotSighting, ...], ...]:
        positions, r = self._positions(), self._scenario.robots.radius
        at = np.array(positions, dtype=np.float64).reshape(-1, 2)
        dx = at[:, 0][None, :] - at[:, 0][:, None]  # row i: every robot's x minus robot i's
        dy = at[:, 1][None, :] - at[:, 1][:, None]
        # The same floats as pymunk's ``(other.position - me).length``: squares, a sum and a
        # correctly rounded square root, as math.sqrt((x - mx) ** 2 + (y - my) ** 2) does.
        gaps = np.sqrt(dx * dx + dy * dy) - r
        near = gaps <= self._scenario.robots.sensor_range
        np.fill_diagonal(near, False)
        ids = self._ids
        seen: list[list[RobotSighting]] = [[] for _ in ids]
        rows, cols = np.nonzero(near)  # row-major: each robot's sightings in id order
        for i, j in zip(rows.tolist(), cols.tolist(), strict=True):
            x, y = positions[j]
            seen[i].append(RobotSighting(ids[j], x, y, float(gaps[i, j])))
        return tuple(tuple(row) for row in seen)

    def _walls(self, pos: Vec2d) -> tuple[WallReading, ...]:
        w, h = self._scenario.world.size
        gaps = (pos.x, w - pos.x, pos.y, h - pos.y)
        reach = self._scenario.robots.sensor_range
        return tuple(WallReading(n, d) for n, d in zip(_WALLS, gaps, strict=True) if d <= reach)

    def _obstacles(self, pos: Vec2d) -> tuple[ObstacleReading, ...]:
        out = []
        for k, (cfg, shape) in enumerate(zip(self._scenario.obstacles,
                                             self._scene.obstacle_shapes, strict=True)):
            gap = shape.point_query(pos).distance
            if gap <= self._scenario.robots.sensor_range:
                out.append(ObstacleReading(k, *cfg.center, *cfg.size, math.radians(cfg.angle),
                                           gap))
        return tuple(out)


def _clip(v: Vec2d, limit: float) -> Vec2d:
    speed = v.length
    return v if speed <= limit else v * (limit / speed)


def _face(control: pymunk.Body, robot: pymunk.Body, heading: float) -> None:
    # Set the target relative to the current angle so the gear never turns the long way round.
    control.angle = robot.angle + wrap_angle(heading - robot.angle)
