"""What the world reports: ground truth after a tick, and what each robot's own sensors see.

Plain frozen dataclasses, returned by :meth:`world.physics.World.step`, ``snapshot`` and
``sense``; the constants their docstrings name (``CONTACT_TOLERANCE``, ``ODOMETRY_SIGMA_*``) are
:mod:`world.physics`'s.
"""

from __future__ import annotations

from dataclasses import dataclass

from world.scenario import Goal, Pose

__all__ = [
    "BoxState", "ObstacleReading", "RobotSighting", "RobotState", "SenseReading", "Snapshot",
    "WallReading",
]


@dataclass(frozen=True)
class BoxState:
    """The box's true pose and velocity (world frame)."""

    x: float
    y: float
    theta: float
    vx: float
    vy: float
    omega: float


@dataclass(frozen=True)
class RobotState:
    """A robot's true pose and velocity, and how its last Push fared.

    ``in_contact``: it stands within ``CONTACT_TOLERANCE`` of its Push's standing point (False
    when its last command was not a Push); ``push_applied``: a push force acted this tick.
    """

    id: str
    x: float
    y: float
    theta: float
    vx: float
    vy: float
    in_contact: bool
    push_applied: bool


@dataclass(frozen=True)
class Snapshot:
    """Ground truth after a tick: the effective goal and whether the task is complete."""

    tick: int
    sim_time: float
    box: BoxState
    robots: tuple[RobotState, ...]
    goal: Goal
    complete: bool


@dataclass(frozen=True)
class RobotSighting:
    """Another robot within sensor range: its id, true position and surface distance."""

    id: str
    x: float
    y: float
    distance: float


@dataclass(frozen=True)
class WallReading:
    """Distance from the robot's centre to a wall (``west`` x=0, ``south`` y=0, ...)."""

    wall: str
    distance: float


@dataclass(frozen=True)
class ObstacleReading:
    """An obstacle within range: index in the scenario, its rectangle, its distance."""

    index: int
    x: float
    y: float
    width: float
    height: float
    angle: float
    distance: float


@dataclass(frozen=True)
class SenseReading:
    """What one robot's own sensors report; distances are from the robot's centre.

    ``pose`` is odometry (truth plus seeded gaussian noise of ``ODOMETRY_SIGMA_*``, the same for
    the same tick); ``box`` is the box's world pose only when its nearest point is within
    ``sensor_range``; ``bumped``: it touched a wall, an obstacle or a robot during the last tick.
    """

    robot: str
    tick: int
    sim_time: float
    pose: Pose
    vx: float
    vy: float
    box: Pose | None
    robots: tuple[RobotSighting, ...]
    walls: tuple[WallReading, ...]
    obstacles: tuple[ObstacleReading, ...]
    touching_box: bool
    bumped: bool
