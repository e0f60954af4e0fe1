"""Where a robot can stand to push: the learner's mask of usable contact points.

The leader refuses advice whose contact points no robot can get to (a standing point outside the
walls or on an obstacle, or no straight way in to it) and plans that round itself; from the logs
of paper runs, 45% of advice within 60 units of a wall was refused. So the learner checks the same
thing before it proposes: for the box's pose, each of the GA's 32 β codes is usable when

* the robot's standing point (just outside the face) keeps ``radius + margin`` from every wall
  and obstacle, and
* the point ``approach`` further out along the face's normal (where it comes in from) does too.

A contact a robot already failed to get to since the box last moved (``StrategyRequest.unreached``:
it was Blocked, or not Ready by the assemble timeout) is left out with its neighbours
(:func:`leave_out`): a free standing point says nothing of the way to it, and in the logs of the
obstacle scenario the GA and the Q-learner kept sending a robot back to the wall side of a box
whose way round was shut, one 30 s timeout after another.

``margin`` is ``ReachParams.stand_margin`` plus what the knowledge base learned from the leader's
rejections (:func:`agents.learner.decide.learn_rejection`): every rejection of a contact this mask
let through widens it a step, up to a cap, so the learner follows the leader's judgement rather
than copying its code. Pure numpy, deterministic.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from world.geometry import box_to_world, perimeter_point, robot_positions
from world.paths import Rect

__all__ = ["leave_out", "usable_codes"]

BoolArray = NDArray[np.bool_]


def usable_codes(box: tuple[float, float, float], size: tuple[float, float], radius: float,
                 arena: tuple[float, float], obstacles: Sequence[Rect], margin: float,
                 approach: float, codes: int = 32) -> BoolArray:
    """(codes,) True where a robot can stand at β = k/codes and come straight in to it."""
    local, normals = _contacts(size, radius, codes)
    stand = box_to_world(box, local)
    out = stand + approach * box_to_world(box, normals, points=False)
    keep = radius + margin
    return np.asarray(_free(stand, arena, obstacles, keep) & _free(out, arena, obstacles, keep))


def leave_out(usable: BoolArray, unreached: Sequence[float], width: int, needed: int) -> BoolArray:
    """``usable`` without the codes within ``width`` of an ``unreached`` β — unless fewer than
    ``needed`` (one per robot) would be left: then a contact that failed once beats none."""
    if not unreached:
        return usable
    codes = len(usable)
    near = np.rint(np.asarray(unreached, dtype=np.float64) * codes).astype(np.int64)
    out = usable.copy()
    out[(near[:, None] + np.arange(-width, width + 1)).ravel() % codes] = False
    return out if int(out.sum()) >= needed else usable


@functools.lru_cache(maxsize=16)
def _contacts(size: tuple[float, float], radius: float, codes: int
              ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The standing points and face normals of the β codes in the box frame (fixed per box and
    robot size, so made once: a twentieth of a decision went to making them again)."""
    beta = np.arange(codes) / codes
    local, (_, normals) = robot_positions(beta, size, radius), perimeter_point(beta, size)
    for array in (local, normals):  # cached and shared: read-only
        array.setflags(write=False)
    return local, normals


def _free(points: NDArray[np.float64], arena: tuple[float, float], obstacles: Sequence[Rect],
          keep: float) -> BoolArray:
    x, y = points[:, 0], points[:, 1]
    ok = (x >= keep) & (x <= arena[0] - keep) & (y >= keep) & (y <= arena[1] - keep)
    for o in obstacles:
        c, s = np.cos(o.angle), np.sin(o.angle)
        lx, ly = c * (x - o.x) + s * (y - o.y), -s * (x - o.x) + c * (y - o.y)
        ok &= ~((np.abs(lx) < o.hw + keep) & (np.abs(ly) < o.hh + keep))
    return np.asarray(ok)
