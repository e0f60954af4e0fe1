"""Box geometry shared by the physics, the robots and the learner's fitness.

Conventions (one place, so the world and the learner cannot disagree):

* All quantities are in the **box frame** unless a function says otherwise: origin at the box
  centre, +x along the box's long side (its ``width``), angles counter-clockwise in radians.
* ``beta`` in [0, 1) is a force *location*: the fraction of the perimeter walked
  counter-clockwise from the middle of the +x face. So ``beta = 0`` is the middle of the +x
  face, ``0.5`` the middle of the -x face for a square box (for a rectangle, see
  :func:`perimeter_point`).
* ``theta`` is a force *direction*: the angle of the pushing force in the box frame.
* Robots only push: a force is feasible at a contact point when it points into the box within
  ``push_cone`` of the inward normal. Infeasible forces contribute nothing.

``alpha`` is the box-frame angle of the goal seen from the box centre (the paper's Fig. 3), and
:func:`state_bin` its bin: the Q-learning state, the same for the learner and the leader.

Every function of ``beta`` and ``theta`` is vectorised: they may have any shape ``(...)`` and the
results broadcast accordingly, so the GA evaluates a whole population in one call.
"""

from __future__ import annotations

import math
from typing import Any, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "DEFAULT_ALPHA_BINS",
    "DEFAULT_ORIENTATION_WEIGHT",
    "DEFAULT_PUSH_CONE",
    "Point",
    "alpha_of",
    "box_to_world",
    "feasible",
    "half_turn_error",
    "net_wrench",
    "perimeter_point",
    "perimeter_point_at",
    "robot_positions",
    "spread_area",
    "state_bin",
    "world_to_box",
    "wrap_angle",
]

FloatArray = NDArray[np.float64]
#: A point (or a vector) in the plane, in arena units: the one name for it everywhere.
Point = tuple[float, float]

#: Largest angle between a push and the face's inward normal that still pushes (a friction cone).
DEFAULT_PUSH_CONE = math.radians(60.0)
#: Bins of alpha (22.5 deg each): the Q state, so the learner's and the leader's must agree.
DEFAULT_ALPHA_BINS = 16
#: Reward per radian of orientation error removed, when the goal has an angle: about the default
#: box's half-diagonal, so a radian of rotation is worth the arc its corner sweeps. The learner
#: and the leader reward the same way.
DEFAULT_ORIENTATION_WEIGHT = 36.0


@overload
def wrap_angle(angle: float) -> float: ...


@overload
def wrap_angle(angle: NDArray[Any]) -> FloatArray: ...


def wrap_angle(angle: float | NDArray[Any]) -> float | FloatArray:
    """Wrap an angle (a float) or angles (an array) to [-pi, pi): the one wrap of the project.

    A float stays a plain float (math, not numpy: the physics wraps a few angles every tick).
    """
    if isinstance(angle, int | float):  # np.float64 is a float too
        return (float(angle) + math.pi) % math.tau - math.pi
    a = np.asarray(angle, dtype=np.float64)
    return np.asarray((a + np.pi) % (2.0 * np.pi) - np.pi)


def alpha_of(box: tuple[float, float, float], target: Point) -> float:
    """alpha: the box-frame angle of ``target`` seen from the box centre, in [-pi, pi)."""
    dx, dy = target[0] - box[0], target[1] - box[1]
    c, s = math.cos(box[2]), math.sin(box[2])
    return wrap_angle(math.atan2(-s * dx + c * dy, c * dx + s * dy))


def state_bin(alpha: float, n_bins: int) -> int:
    """The bin of alpha; bins are centred on multiples of 2 pi/n_bins, bin 0 on alpha = 0."""
    width = 2 * math.pi / n_bins
    return math.floor((alpha + width / 2) / width) % n_bins


def half_turn_error(angle: float, target: float) -> float:
    """How far ``angle`` is from ``target``, in [0, pi/2]: modulo a half turn, because a
    rectangle turned by pi looks, and is judged, the same."""
    return abs((angle - target + math.pi / 2) % math.pi - math.pi / 2)


def perimeter_point(beta: ArrayLike, size: tuple[float, float]) -> tuple[FloatArray, FloatArray]:
    """Contact point and outward unit normal of perimeter location ``beta``, in the box frame.

    Returns ``(points, normals)``, each of shape ``beta.shape + (2,)``. The walk starts at the
    middle of the +x face and goes counter-clockwise: up the +x face, along +y, down -x, along -y,
    and back up +x to the start. A corner belongs to the face that the walk leaves.
    """
    w, h = float(size[0]), float(size[1])
    b = np.mod(np.asarray(beta, dtype=np.float64), 1.0)
    s = b * 2.0 * (w + h)  # arc length from the start
    # Face boundaries along the walk.
    e1 = h / 2.0  # end of upper half of +x face (corner +w/2, +h/2)
    e2 = e1 + w  # corner (-w/2, +h/2)
    e3 = e2 + h  # corner (-w/2, -h/2)
    e4 = e3 + w  # corner (+w/2, -h/2)
    x = np.empty_like(s)
    y = np.empty_like(s)
    nx = np.zeros_like(s)
    ny = np.zeros_like(s)
    right_up = s < e1
    top = (s >= e1) & (s < e2)
    left = (s >= e2) & (s < e3)
    bottom = (s >= e3) & (s < e4)
    right_low = s >= e4
    x[right_up], y[right_up], nx[right_up] = w / 2.0, s[right_up], 1.0
    x[top], y[top], ny[top] = w / 2.0 - (s[top] - e1), h / 2.0, 1.0
    x[left], y[left], nx[left] = -w / 2.0, h / 2.0 - (s[left] - e2), -1.0
    x[bottom], y[bottom], ny[bottom] = -w / 2.0 + (s[bottom] - e3), -h / 2.0, -1.0
    x[right_low], y[right_low], nx[right_low] = w / 2.0, -h / 2.0 + (s[right_low] - e4), 1.0
    return np.stack([x, y], axis=-1), np.stack([nx, ny], axis=-1)


def perimeter_point_at(beta: float, size: tuple[float, float]) -> tuple[Point, Point]:
    """:func:`perimeter_point` of one location, in plain floats: the same walk, ten times
    faster than the array version on a scalar (a robot asks for its standing point, and its
    team-mates', every tick)."""
    w, h = float(size[0]), float(size[1])
    s = (float(beta) % 1.0) * 2.0 * (w + h)
    e1 = h / 2.0
    e2, e3, e4 = e1 + w, e1 + w + h, e1 + 2.0 * w + h
    if s < e1:
        return (w / 2.0, s), (1.0, 0.0)
    if s < e2:
        return (w / 2.0 - (s - e1), h / 2.0), (0.0, 1.0)
    if s < e3:
        return (-w / 2.0, h / 2.0 - (s - e2)), (-1.0, 0.0)
    if s < e4:
        return (-w / 2.0 + (s - e3), -h / 2.0), (0.0, -1.0)
    return (w / 2.0, -h / 2.0 + (s - e4)), (1.0, 0.0)


def feasible(
    beta: ArrayLike,
    theta: ArrayLike,
    size: tuple[float, float],
    push_cone: float = DEFAULT_PUSH_CONE,
) -> NDArray[np.bool_]:
    """True where a push of direction ``theta`` at ``beta`` points into the box within the cone."""
    _, normals = perimeter_point(beta, size)
    t = np.asarray(theta, dtype=np.float64)
    direction = np.stack([np.cos(t), np.sin(t)], axis=-1)
    inward = -np.sum(direction * normals, axis=-1)
    return np.asarray(inward >= math.cos(push_cone) - 1e-12)


def net_wrench(
    beta: ArrayLike,
    theta: ArrayLike,
    size: tuple[float, float],
    force: ArrayLike = 1.0,
    push_cone: float = DEFAULT_PUSH_CONE,
) -> tuple[FloatArray, FloatArray]:
    """Net force ``(..., 2)`` and torque ``(...)`` about the centre of pushes along the last axis.

    ``beta``, ``theta`` and ``force`` have shape ``(..., n_robots)``. Infeasible pushes (see
    :func:`feasible`) contribute nothing, because a robot cannot pull.
    """
    points, _ = perimeter_point(beta, size)
    t = np.asarray(theta, dtype=np.float64)
    ok = feasible(beta, t, size, push_cone)
    magnitude = np.where(ok, np.broadcast_to(np.asarray(force, dtype=np.float64), t.shape), 0.0)
    fx = magnitude * np.cos(t)
    fy = magnitude * np.sin(t)
    torque = points[..., 0] * fy - points[..., 1] * fx
    return np.stack([fx.sum(axis=-1), fy.sum(axis=-1)], axis=-1), torque.sum(axis=-1)


def robot_positions(beta: ArrayLike, size: tuple[float, float], radius: float) -> FloatArray:
    """Where a disc robot of ``radius`` stands to push at ``beta``: just outside the face."""
    points, normals = perimeter_point(beta, size)
    return np.asarray(points + radius * normals)


def spread_area(beta: ArrayLike, size: tuple[float, float], radius: float = 0.0) -> FloatArray:
    """How spread out the robots are: the paper's ``S``.

    For three or more robots, the area of their convex hull. The robots stand on a convex curve
    (the box's perimeter offset by ``radius``), so their hull is the polygon of the robots taken
    in perimeter order, and a shoelace over the sorted points is exact and vectorises. For two
    robots (no area) it is their spacing; for one robot it is zero.
    """
    b = np.mod(np.asarray(beta, dtype=np.float64), 1.0)
    n = b.shape[-1]
    order = np.argsort(b, axis=-1)
    pts = robot_positions(np.take_along_axis(b, order, axis=-1), size, radius)
    if n == 1:
        return np.zeros(b.shape[:-1])
    if n == 2:
        return np.asarray(np.linalg.norm(pts[..., 0, :] - pts[..., 1, :], axis=-1))
    x, y = pts[..., 0], pts[..., 1]
    cross = x * np.roll(y, -1, axis=-1) - np.roll(x, -1, axis=-1) * y
    return np.asarray(0.5 * np.abs(cross.sum(axis=-1)))


def box_to_world(pose: tuple[float, float, float], vectors: ArrayLike, *, points: bool = True
                 ) -> FloatArray:
    """Map box-frame points (or, with ``points=False``, directions) ``(..., 2)`` to the world."""
    x, y, th = pose
    c, s = math.cos(th), math.sin(th)
    v = np.asarray(vectors, dtype=np.float64)
    out = np.stack([c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1]], axis=-1)
    if points:
        out = out + np.array([x, y])
    return np.asarray(out)


def world_to_box(pose: tuple[float, float, float], vectors: ArrayLike, *, points: bool = True
                 ) -> FloatArray:
    """Map world points (or, with ``points=False``, directions) ``(..., 2)`` into the box frame."""
    x, y, th = pose
    c, s = math.cos(th), math.sin(th)
    v = np.asarray(vectors, dtype=np.float64)
    if points:
        v = v - np.array([x, y])
    return np.asarray(np.stack([c * v[..., 0] + s * v[..., 1], -s * v[..., 0] + c * v[..., 1]],
                               axis=-1))
