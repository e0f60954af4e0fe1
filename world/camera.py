"""The overhead camera: a top-down, class-coded, anti-aliased image of the arena.

Image conventions (the vision agent relies on every one of them):

* The image covers the arena ``[0, w] x [0, h]`` exactly, at ``scale`` pixels per arena unit, so
  it is ``round(h * scale)`` rows by ``round(w * scale)`` columns (choose ``scale`` so that both
  products are whole numbers). Row 0 is the **top** of the arena (``y = h``), column 0 is
  ``x = 0``. Continuous image coordinates ``(u, v)`` put pixel ``(row r, col c)`` on the square
  ``[c, c + 1) x [r, r + 1)``, so its centre is ``(c + 0.5, r + 0.5)``; see
  :func:`world_to_pixel` / :func:`pixel_to_world`.
* Channels carry classes, not colours, so vision separates bodies that touch: **R** = the box,
  **G** = robots, **B** = obstacles. Each channel is painted independently (a robot pressed
  against the box does not hide any of it) and holds coverage 0..255.
* Walls are **not drawn**: the image border is the wall. Drawing them inside the frame would merge
  them with any obstacle or body that touches them, and they never move.
* Edges are anti-aliased by analytic coverage, ``clip(0.5 - signed_distance * scale, 0, 1)`` at
  each pixel centre, which is area-preserving on average, so image moments locate bodies to a
  small fraction of a pixel.

Frames travel as raw ``rgb8``, row-major, ``step = 3 * width`` (Foxglove's ``RawImage``
encoding): :func:`encode_frame` / :func:`decode_frame`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "BOX_CHANNEL",
    "OBSTACLE_CHANNEL",
    "ROBOT_CHANNEL",
    "CameraScene",
    "decode_frame",
    "encode_frame",
    "image_shape",
    "pixel_to_world",
    "render",
    "world_to_pixel",
]

FloatArray = NDArray[np.float64]
Image = NDArray[np.uint8]

#: Channel index of each class of body.
BOX_CHANNEL, ROBOT_CHANNEL, OBSTACLE_CHANNEL = 0, 1, 2


@dataclass(frozen=True)
class CameraScene:
    """Everything the camera sees, as plain data in arena units (angles in radians).

    ``box_pose`` is ``(x, y, theta)`` or ``None`` when there is no box in view; ``box_size`` is
    ``(width, height)`` with ``width`` along the box's own +x axis. ``robots`` are
    ``(id, x, y, radius)`` discs and ``obstacles`` axis-aligned ``(cx, cy, w, h)`` rectangles.
    Sequences are stored as tuples so that a scene is immutable and hashable.
    """

    arena: tuple[float, float] = (400.0, 400.0)
    box_pose: tuple[float, float, float] | None = None
    box_size: tuple[float, float] = (60.0, 40.0)
    robots: Sequence[tuple[str, float, float, float]] = ()
    obstacles: Sequence[tuple[float, float, float, float]] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "robots", tuple(tuple(r) for r in self.robots))
        object.__setattr__(self, "obstacles", tuple(tuple(o) for o in self.obstacles))


def image_shape(arena: tuple[float, float], scale: float) -> tuple[int, int]:
    """``(rows, cols)`` of the image of an arena ``(w, h)`` at ``scale`` pixels per unit."""
    if not scale > 0.0:
        raise ValueError(f"scale must be positive, got {scale}")
    return round(arena[1] * scale), round(arena[0] * scale)


def world_to_pixel(
    x: ArrayLike, y: ArrayLike, scale: float, arena_height: float
) -> tuple[FloatArray, FloatArray]:
    """Continuous image coordinates ``(u, v)`` = (column, row) of world points ``(x, y)``.

    Pixel ``(r, c)`` spans ``u in [c, c + 1)``, ``v in [r, r + 1)``; its centre is at ``+0.5``.
    """
    u = np.asarray(x, dtype=np.float64) * scale
    v = (arena_height - np.asarray(y, dtype=np.float64)) * scale
    return u, v


def pixel_to_world(
    u: ArrayLike, v: ArrayLike, scale: float, arena_height: float
) -> tuple[FloatArray, FloatArray]:
    """World point ``(x, y)`` of continuous image coordinates ``(u, v)``; inverse of
    :func:`world_to_pixel`. Pass ``c + 0.5, r + 0.5`` for the centre of pixel ``(r, c)``."""
    x = np.asarray(u, dtype=np.float64) / scale
    y = arena_height - np.asarray(v, dtype=np.float64) / scale
    return x, y


def render(
    scene: CameraScene, scale: float = 0.5, *, noise_std: float = 0.0, seed: int = 0
) -> Image:
    """Render ``scene`` as an ``H x W x 3`` uint8 image (see the module docstring).

    ``noise_std`` > 0 adds Gaussian pixel noise of that standard deviation (0..255 units) drawn
    from ``seed``, so the same scene, scale and seed always give the same bytes.
    """
    rows, cols = image_shape(scene.arena, scale)
    # Painting straight into uint8 windows (quantising each body before the max, which commutes
    # with it) avoids whole-frame float passes, the bulk of the cost otherwise.
    image = np.zeros((rows, cols, 3), dtype=np.uint8)
    frame = _Frame(scale, scene.arena[1], rows, cols)
    if scene.box_pose is not None:
        _paint_rect(image[..., BOX_CHANNEL], frame, scene.box_pose, scene.box_size)
    _paint_discs(image[..., ROBOT_CHANNEL], frame, [(x, y, r) for _, x, y, r in scene.robots])
    for cx, cy, w, h in scene.obstacles:
        _paint_rect(image[..., OBSTACLE_CHANNEL], frame, (cx, cy, 0.0), (w, h))
    return _add_noise(image, noise_std, seed) if noise_std > 0.0 else image


def encode_frame(image: Image) -> bytes:
    """Raw ``rgb8`` bytes of an ``H x W x 3`` uint8 image: row-major, ``step = 3 * width``."""
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"expected an H x W x 3 uint8 image, got {image.dtype} {image.shape}")
    return np.ascontiguousarray(image).tobytes()


def decode_frame(data: bytes, width: int, height: int) -> Image:
    """The ``height x width x 3`` image of raw ``rgb8`` bytes (a read-only view, no copy)."""
    if len(data) != 3 * width * height:
        raise ValueError(f"{len(data)} bytes is not a {width}x{height} rgb8 frame")
    return np.frombuffer(data, dtype=np.uint8).reshape(height, width, 3)


@dataclass(frozen=True)
class _Frame:
    """The pixel grid a body is painted on."""

    scale: float
    arena_height: float
    rows: int
    cols: int

    def bounds(
        self, center: tuple[float, float], half_extent: float
    ) -> tuple[int, int, int, int] | None:
        """Pixel columns ``c0:c1`` and rows ``r0:r1`` of the square around ``center``, clipped
        to the image, or ``None`` if off-image."""
        # No margin needed for the anti-aliased fringe: coverage is zero half a pixel outside
        # the body, and flooring/ceiling the body's extent already keeps every pixel whose
        # centre is closer than that.
        # world_to_pixel, written out on scalars: a frame paints a handful of small windows, so
        # numpy's per-call cost is what counts.
        scale, height = self.scale, self.arena_height
        u0, u1 = (center[0] - half_extent) * scale, (center[0] + half_extent) * scale
        v0 = (height - (center[1] + half_extent)) * scale
        v1 = (height - (center[1] - half_extent)) * scale
        c0, c1 = max(0, math.floor(u0)), min(self.cols, math.ceil(u1))
        r0, r1 = max(0, math.floor(v0)), min(self.rows, math.ceil(v1))
        if c0 >= c1 or r0 >= r1:
            return None
        return c0, c1, r0, r1

    def window(
        self, center: tuple[float, float], half_extent: float
    ) -> tuple[tuple[slice, slice], FloatArray, FloatArray] | None:
        """Pixel slices of :meth:`bounds` and the world coordinates of their pixel centres (a
        column of ``y`` and a row of ``x``), or ``None`` if off-image.

        Painting only this window is what keeps a frame near a millisecond."""
        found = self.bounds(center, half_extent)
        if found is None:
            return None
        c0, c1, r0, r1 = found
        # pixel_to_world, written out: one arange per axis.
        scale, height = self.scale, self.arena_height
        xs: FloatArray = (np.arange(c0, c1, dtype=np.float64) + 0.5) / scale
        ys: FloatArray = height - (np.arange(r0, r1, dtype=np.float64) + 0.5) / scale
        return (slice(r0, r1), slice(c0, c1)), ys[:, None], xs[None, :]


def _paint_rect(
    plane: Image, frame: _Frame, pose: tuple[float, float, float], size: tuple[float, float]
) -> None:
    """Paint the coverage of a rectangle of ``size`` rotated by ``pose[2]`` onto ``plane``."""
    x, y, theta = pose
    hw, hh = size[0] / 2.0, size[1] / 2.0
    found = frame.window((x, y), math.hypot(hw, hh))
    if found is None:
        return
    window, ys, xs = found
    c, s = math.cos(theta), math.sin(theta)
    dx, dy = xs - x, ys - y
    # Box-frame coordinates of the pixel centres, folded into the first quadrant.
    qx = np.abs(c * dx + s * dy) - hw
    qy = np.abs(c * dy - s * dx) - hh
    outside = np.hypot(np.maximum(qx, 0.0), np.maximum(qy, 0.0))
    inside = np.minimum(np.maximum(qx, qy), 0.0)
    _blend(plane, window, outside + inside, frame.scale)


#: From this many discs on they are painted in one pass (below, one by one is faster: the pass
#: costs about as much as three windows).
_BATCH_FROM = 4


def _paint_disc(
    plane: Image, frame: _Frame, center: tuple[float, float], radius: float
) -> None:
    """Paint the coverage of a disc onto ``plane``."""
    found = frame.window(center, radius)
    if found is None:
        return
    window, ys, xs = found
    _blend(plane, window, np.hypot(xs - center[0], ys - center[1]) - radius, frame.scale)


def _paint_discs(
    plane: Image, frame: _Frame, discs: Sequence[tuple[float, float, float]]
) -> None:
    """Paint the coverage of every disc ``(x, y, radius)`` onto ``plane``: from
    :data:`_BATCH_FROM` discs on, all in one pass.

    Each disc's window is :meth:`_Frame.bounds`', and each pixel's coverage the same sum of the
    same numbers as painting the discs one by one; but a window per disc costs a dozen numpy
    calls, and with 24 robots those were most of a frame (1.4 ms of 24 discs against 0.4 ms
    so). Every window is widened to the largest one (the extra pixels, outside their disc's
    window, get no coverage) and merged with ``np.maximum.at``, which takes the max over
    overlapping discs whatever their order."""
    if len(discs) < _BATCH_FROM:
        for x, y, radius in discs:
            _paint_disc(plane, frame, (x, y), radius)
        return
    scale, height = frame.scale, frame.arena_height
    boxes = [(*found, x, y, radius) for x, y, radius in discs
             if (found := frame.bounds((x, y), radius)) is not None]
    if not boxes:
        return
    left, right, top, bottom = (np.array([b[k] for b in boxes], dtype=np.int64)
                                for k in range(4))
    cx, cy, cr = (np.array([b[k] for b in boxes], dtype=np.float64)[:, None, None]
                  for k in range(4, 7))
    step = np.arange(int(max((right - left).max(), (bottom - top).max())))
    cols, rows = left[:, None] + step, top[:, None] + step  # (discs, k) each
    xs = ((cols + 0.5) / scale)[:, None, :]
    ys = (height - (rows + 0.5) / scale)[:, :, None]
    coverage = _coverage(np.hypot(xs - cx, ys - cy) - cr, scale)
    inside = (rows < bottom[:, None])[:, :, None] & (cols < right[:, None])[:, None, :]
    coverage[~inside] = 0  # beyond its own window: nothing (and the index is clamped below)
    at_rows = np.broadcast_to(np.minimum(rows, frame.rows - 1)[:, :, None], coverage.shape)
    at_cols = np.broadcast_to(np.minimum(cols, frame.cols - 1)[:, None, :], coverage.shape)
    np.maximum.at(plane, (at_rows, at_cols), coverage)


def _blend(
    plane: Image, window: tuple[slice, slice], signed_distance: FloatArray, scale: float
) -> None:
    """Turn a signed distance (arena units) into coverage and merge it into ``plane``.

    ``max`` rather than a sum, so two bodies of one class that overlap still read as solid."""
    coverage = _coverage(signed_distance, scale)
    np.maximum(plane[window], coverage, out=plane[window])


def _coverage(signed_distance: FloatArray, scale: float) -> Image:
    """A body's coverage of the pixels ``signed_distance`` (arena units) from its edge."""
    # Coverage in [0, 1] maps to [0.5, 255.5): truncation rounds and cannot overflow.
    return (np.clip(0.5 - signed_distance * scale, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)


def _add_noise(image: Image, noise_std: float, seed: int) -> Image:
    """``image`` plus seeded Gaussian noise of ``noise_std`` (0..255 units), re-quantised."""
    # float32 draws are about twice as fast as float64 and far finer than the 8-bit output.
    noise = np.random.default_rng(seed).standard_normal(image.shape, dtype=np.float32)
    noisy = image + noise * np.float32(noise_std)
    return np.clip(np.rint(noisy), 0.0, 255.0).astype(np.uint8)
