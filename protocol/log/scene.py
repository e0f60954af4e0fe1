"""A Foxglove 3D scene of the arena, built from the world's ground truth.

:func:`scene_update` turns one :class:`~protocol.messages.GroundTruth` (plus what it does not
carry: the arena size, the obstacles, the box size, the robot radius and the current leader)
into the JSON of a ``foxglove.SceneUpdate``: the walls as a line loop, obstacles and the box as
cubes, robots as discs (the leader larger, in red, and labelled), the goal as a flat green disc.
Everything lies in the frame ``arena`` (x, y in arena units, z up). The recorder writes these on
the derived channel ``/scene`` (see :mod:`protocol.log.format`); the test validates them against
the schema Foxglove publishes (``@foxglove/schemas``).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import msgspec

from protocol.messages import GroundTruth

__all__ = ["SCENE_FRAME_ID", "SCENE_SCHEMA", "SCENE_SCHEMA_NAME", "SCENE_TOPIC", "Arena",
           "scene_update"]

SCENE_TOPIC = "/scene"
SCENE_SCHEMA_NAME = "foxglove.SceneUpdate"
SCENE_FRAME_ID = "arena"
#: The channel's schema: the top level of Foxglove's (the name is what Foxglove goes by).
SCENE_SCHEMA = json.dumps({
    "title": SCENE_SCHEMA_NAME, "type": "object",
    "description": "An update to the entities displayed in a 3D scene",
    "properties": {"deletions": {"type": "array"}, "entities": {"type": "array"}},
}, sort_keys=True).encode()

_HEIGHT = 10.0  # arena units: how tall boxes, obstacles and robots are drawn
_GREY = {"r": 0.5, "g": 0.5, "b": 0.5, "a": 1.0}
_BOX = {"r": 0.85, "g": 0.65, "b": 0.13, "a": 1.0}
_ROBOT = {"r": 0.12, "g": 0.47, "b": 0.71, "a": 1.0}
_LEADER = {"r": 0.84, "g": 0.15, "b": 0.16, "a": 1.0}
_GOAL = {"r": 0.17, "g": 0.63, "b": 0.17, "a": 0.8}
_WHITE = {"r": 1.0, "g": 1.0, "b": 1.0, "a": 1.0}


@dataclass(frozen=True)
class Arena:
    """What the scene needs besides the ground truth."""

    size: tuple[float, float] = (400.0, 400.0)
    box_size: tuple[float, float] = (60.0, 40.0)
    robot_radius: float = 10.0
    #: (centre x, centre y, width, height) of each obstacle.
    obstacles: Sequence[tuple[float, float, float, float]] = field(default_factory=tuple)


def _pose(x: float, y: float, z: float = 0.0, theta: float = 0.0) -> dict[str, Any]:
    return {"position": {"x": x, "y": y, "z": z},
            "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(theta / 2),
                            "w": math.cos(theta / 2)}}


def _cube(x: float, y: float, w: float, h: float, theta: float,
          color: dict[str, float]) -> dict[str, Any]:
    return {"pose": _pose(x, y, _HEIGHT / 2, theta), "size": {"x": w, "y": h, "z": _HEIGHT},
            "color": color}


def _disc(x: float, y: float, radius: float, height: float,
          color: dict[str, float]) -> dict[str, Any]:
    return {"pose": _pose(x, y, height / 2), "size": {"x": 2 * radius, "y": 2 * radius,
                                                      "z": height},
            "bottom_scale": 1.0, "top_scale": 1.0, "color": color}


def _text(x: float, y: float, text: str) -> dict[str, Any]:
    return {"pose": _pose(x, y, 2 * _HEIGHT), "billboard": True, "font_size": 14.0,
            "scale_invariant": True, "color": _WHITE, "text": text}


def _entity(stamp: dict[str, int], ident: str, **primitives: list[dict[str, Any]]
            ) -> dict[str, Any]:
    entity: dict[str, Any] = {
        "timestamp": stamp, "frame_id": SCENE_FRAME_ID, "id": ident,
        "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": False, "metadata": []}
    for kind in ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts",
                 "models"):
        entity[kind] = primitives.get(kind, [])
    return entity


def _walls(arena: Arena) -> dict[str, Any]:
    w, h = arena.size
    points = [{"x": x, "y": y, "z": 0.0} for x, y in ((0, 0), (w, 0), (w, h), (0, h))]
    return {"type": 1, "pose": _pose(0.0, 0.0), "thickness": 2.0, "scale_invariant": False,
            "points": points, "color": _GREY, "colors": [], "indices": []}


def scene_update(truth: GroundTruth, arena: Arena, leader: str | None,
                 stamp_ns: int) -> bytes:
    """The ``foxglove.SceneUpdate`` JSON of ``truth``, stamped ``stamp_ns`` (ns, epoch)."""
    sec, nsec = divmod(stamp_ns, 1_000_000_000)
    stamp = {"sec": sec, "nsec": nsec}
    box, goal = truth.box, truth.goal
    robots, labels = [], []
    for r in truth.robots:
        lead = r.id == leader
        robots.append(_disc(r.x, r.y, arena.robot_radius * (1.3 if lead else 1.0), _HEIGHT,
                            _LEADER if lead else _ROBOT))
        labels.append(_text(r.x, r.y, f"{r.id} (leader)" if lead else r.id))
    entities = [
        _entity(stamp, "arena", lines=[_walls(arena)],
                cubes=[_cube(x, y, w, h, 0.0, _GREY) for x, y, w, h in arena.obstacles]),
        _entity(stamp, "box", cubes=[_cube(box.x, box.y, *arena.box_size, box.theta, _BOX)]),
        _entity(stamp, "robots", cylinders=robots, texts=labels),
        _entity(stamp, "goal", cylinders=[_disc(goal.x, goal.y, 2 * arena.robot_radius, 0.5,
                                                _GOAL)], texts=[_text(goal.x, goal.y, "goal")]),
    ]
    # msgspec, not json.dumps: the recorder makes one for every GroundTruth (every tick), and
    # json.dumps was two thirds of the 1.1 ms it took with 24 robots (the same JSON values; no
    # spaces between them).
    return msgspec.json.encode({"deletions": [], "entities": entities})
