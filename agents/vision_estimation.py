"""Poses from camera pixels, and their fusion with the robots' odometry.

Pure numpy, no bus and no clock: the ``vision`` agent feeds decoded frames (see
:mod:`world.camera` for the image conventions: R = box, G = robots, B = obstacles, row 0 at the
top) and odometry stamped with sim time, and publishes what comes out.

* :func:`estimate_box` — centre from the R channel's intensity-weighted first moments, heading
  from its second central moments. A rectangle's moments only know its axis, so the heading is
  defined **mod pi**: without a prior it is returned in ``[-pi/2, pi/2)``; with ``prior_theta``
  it is the representative within ``pi/2`` of the prior (not wrapped), so it stays continuous
  from frame to frame.
* :func:`estimate_robots` — connected blobs of the G channel, assigned to robot ids by nearest
  predicted (odometry) position. Robots that touch form one blob; those fall back to their
  prediction and are flagged ``fused_only``, as are robots that no blob was left for.
* :func:`estimate_obstacles` — axis-aligned extents of the B channel's blobs (walls are not
  drawn by the camera, so every blob is an obstacle).
* :class:`Fuser` — a per-robot complementary filter: odometry carries the motion, camera fixes
  remove its drift, weighted by inverse variance (:class:`FusionConfig` documents the numbers).

Blobs are found by a small run-length union-find (scipy is deliberately not a dependency).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import NDArray

from world.camera import BOX_CHANNEL, OBSTACLE_CHANNEL, ROBOT_CHANNEL, pixel_to_world

__all__ = [
    "DEFAULT_THRESHOLD",
    "BoxEstimate",
    "FusedPose",
    "Fuser",
    "FusionConfig",
    "ObstacleEstimate",
    "RobotEstimate",
    "estimate_box",
    "estimate_obstacles",
    "estimate_robots",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
Image = NDArray[np.uint8]

#: A pixel belongs to a body when its channel exceeds this (0..255). Low enough that the
#: anti-aliased fringe is kept, high enough (about 4 sigma of noise_std = 8) that pixel noise
#: does not join blobs or seed phantom ones.
DEFAULT_THRESHOLD = 32


# ---------------------------------------------------------------------------------- results


@dataclass(frozen=True)
class BoxEstimate:
    """The box as the camera sees it.

    ``theta`` is the heading of the box's +x (``box_size[0]``) axis, mod pi (see the module
    docstring). ``area`` is the visible area (arena units^2), ``pixels`` the pixel count of its
    blob, ``confidence`` = min(area/expected, expected/area) in [0, 1], and ``touches_edge`` says
    the blob reaches the image border, where the box may be cut off and the pose biased.
    """

    x: float
    y: float
    theta: float
    area: float
    pixels: int
    confidence: float
    touches_edge: bool

    def to_dict(self) -> dict[str, object]:
        """Plain-data form (JSON-ready)."""
        return asdict(self)


@dataclass(frozen=True)
class RobotEstimate:
    """One robot's position from the camera, or its prediction when the camera cannot tell.

    ``blob_robots`` is how many robots share the blob it was assigned to: 1 for a clean fix,
    2 or more when robots touch, 0 when no blob was found for it. ``fused_only`` is true whenever
    ``x, y`` is the prediction rather than a camera fix. ``area`` is the blob's area (units^2).
    """

    robot: str
    x: float
    y: float
    fused_only: bool
    blob_robots: int
    area: float

    def to_dict(self) -> dict[str, object]:
        """Plain-data form (JSON-ready)."""
        return asdict(self)


@dataclass(frozen=True)
class ObstacleEstimate:
    """An axis-aligned obstacle: centre ``(cx, cy)`` and size ``(w, h)``, arena units."""

    cx: float
    cy: float
    w: float
    h: float

    def as_tuple(self) -> tuple[float, float, float, float]:
        """``(cx, cy, w, h)``, the form :class:`world.camera.CameraScene` takes."""
        return self.cx, self.cy, self.w, self.h

    def to_dict(self) -> dict[str, object]:
        """Plain-data form (JSON-ready)."""
        return asdict(self)


# ------------------------------------------------------------------------------------ blobs


@dataclass(frozen=True)
class _Blobs:
    """8-connected blobs of one channel, as flat pixel lists plus per-blob moments (world units).

    ``mass`` is the summed coverage in pixels; ``mean`` is ``(n, 2)``; ``cov`` is ``(n, 3)`` =
    central second moments ``(xx, yy, xy)``."""

    count: int
    index: IntArray
    label: IntArray
    weight: FloatArray
    mass: FloatArray
    mean: FloatArray
    cov: FloatArray


def _runs(mask: NDArray[np.bool_]) -> tuple[IntArray, IntArray, IntArray]:
    """Horizontal runs of ``mask`` in row-major order: ``(row, start, stop)`` (stop exclusive)."""
    edges = np.diff(np.pad(mask.view(np.int8), ((0, 0), (1, 1))), axis=1)
    # Starts and stops alternate in row-major order; one flat search finds both (a 2-D
    # nonzero costs several times more).
    flat = np.flatnonzero(edges)
    rows, cols = np.divmod(flat, edges.shape[1])
    return rows[0::2], cols[0::2], cols[1::2]


def _touching_runs(
    rows: IntArray, starts: IntArray, stops: IntArray, width: int
) -> tuple[IntArray, IntArray]:
    """Pairs ``(a, b)`` of runs in consecutive rows that touch, diagonals included.

    Keys ``row * (width + 2) + column`` are sorted in row-major run order, so every run's partners
    in the next row are one contiguous range, found by two binary searches for all runs at once.
    """
    k = width + 2
    start_key, stop_key = rows * k + starts, rows * k + stops
    lo = np.searchsorted(stop_key, (rows + 1) * k + starts, side="left")
    hi = np.searchsorted(start_key, (rows + 1) * k + stops, side="right")
    counts = np.maximum(hi - lo, 0)
    a = np.repeat(np.arange(rows.size), counts)
    first = np.repeat(np.cumsum(counts) - counts, counts)
    b = np.repeat(lo, counts) + np.arange(a.size) - first
    return a, b


def _union_find(n: int, a: IntArray, b: IntArray) -> IntArray:
    """Component index (0..count-1, in order of first run) of each of ``n`` nodes."""
    parent = list(range(n))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]  # path halving keeps the trees flat
            i = parent[i]
        return i

    for i, j in zip(a.tolist(), b.tolist(), strict=True):
        ri, rj = find(i), find(j)
        if ri != rj:
            parent[max(ri, rj)] = min(ri, rj)
    roots = np.array([find(i) for i in range(n)], dtype=np.int64)
    return np.unique(roots, return_inverse=True)[1].astype(np.int64)


def _blobs(channel: Image, threshold: int, scale: float) -> _Blobs:
    """Label the blobs of ``channel > threshold`` and take their moments in world units."""
    height, width = channel.shape
    channel = np.ascontiguousarray(channel)  # one copy of the strided plane, then flat reads
    rows, starts, stops = _runs(channel > threshold)
    run_label = _union_find(rows.size, *_touching_runs(rows, starts, stops, width))
    lengths = stops - starts
    offsets = np.arange(lengths.sum()) - np.repeat(np.cumsum(lengths) - lengths, lengths)
    index = np.repeat(rows * width + starts, lengths) + offsets
    label = np.repeat(run_label, lengths)
    count = int(run_label.max()) + 1 if run_label.size else 0
    weight = channel.ravel()[index] / 255.0
    x, y = pixel_to_world(index % width + 0.5, index // width + 0.5, scale, height / scale)
    return _Blobs(count, index, label, weight, *_moments(label, weight, x, y, count))


def _moments(
    label: IntArray, weight: FloatArray, x: FloatArray, y: FloatArray, count: int
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Per-blob mass, weighted mean ``(n, 2)`` and central second moments ``(n, 3)``."""

    def total(values: FloatArray) -> FloatArray:
        return np.asarray(np.bincount(label, weights=weight * values, minlength=count),
                          dtype=np.float64)

    mass = np.asarray(np.bincount(label, weights=weight, minlength=count), dtype=np.float64)
    safe = np.maximum(mass, 1e-12)
    mx, my = total(x) / safe, total(y) / safe
    # Centre on each blob before squaring so large coordinates cannot cost precision.
    dx, dy = x - mx[label], y - my[label]
    cov = np.stack([total(dx * dx), total(dy * dy), total(dx * dy)], axis=1) / safe[:, None]
    return mass, np.stack([mx, my], axis=1), cov


def _touches_edge(blobs: _Blobs, blob: int, shape: tuple[int, int]) -> bool:
    """Whether ``blob`` has a pixel on the image border."""
    index = blobs.index[blobs.label == blob]
    r, c = index // shape[1], index % shape[1]
    return bool((r.min() == 0) | (c.min() == 0) | (r.max() == shape[0] - 1)
                | (c.max() == shape[1] - 1))


# -------------------------------------------------------------------------------------- box


def estimate_box(
    image: Image,
    scale: float,
    box_size: tuple[float, float],
    *,
    prior_theta: float | None = None,
    min_fraction: float = 0.2,
    threshold: int = DEFAULT_THRESHOLD,
) -> BoxEstimate | None:
    """The box's pose from the R channel, or ``None`` if less than ``min_fraction`` of its area
    is visible. The largest R blob is taken, so stray noise pixels cannot skew the moments."""
    blobs = _blobs(image[..., BOX_CHANNEL], threshold, scale)
    if blobs.count == 0:
        return None
    blob = int(np.argmax(blobs.mass))
    area = float(blobs.mass[blob]) / scale**2
    expected = box_size[0] * box_size[1]
    if area < min_fraction * expected:
        return None
    xx, yy, xy = blobs.cov[blob]
    theta = _box_heading(float(xx), float(yy), float(xy), box_size, prior_theta)
    return BoxEstimate(
        x=float(blobs.mean[blob, 0]), y=float(blobs.mean[blob, 1]), theta=theta, area=area,
        pixels=int(np.count_nonzero(blobs.label == blob)),
        confidence=min(area / expected, expected / area),
        touches_edge=_touches_edge(blobs, blob, image.shape[:2]),
    )


def _box_heading(
    xx: float, yy: float, xy: float, box_size: tuple[float, float], prior: float | None
) -> float:
    """Heading of the box's +x axis from its second moments, mod pi, resolved near ``prior``.

    The moments give the direction of the *major* axis; when the box is taller than wide its +x
    axis is the minor one, a quarter turn away. A square box has no major axis: any answer is
    as good, so the prior (if any) is returned."""
    if prior is not None and math.isclose(box_size[0], box_size[1]):
        return prior
    axis = 0.5 * math.atan2(2.0 * xy, xx - yy)
    if box_size[0] < box_size[1]:
        axis -= math.pi / 2.0
    reference = 0.0 if prior is None else prior
    # The representative of axis (mod pi) in [reference - pi/2, reference + pi/2).
    return reference + (axis - reference + math.pi / 2.0) % math.pi - math.pi / 2.0


# ----------------------------------------------------------------------------------- robots


def estimate_robots(
    image: Image,
    scale: float,
    radius: float,
    predictions: Mapping[str, tuple[float, float]],
    *,
    min_fraction: float = 0.3,
    threshold: int = DEFAULT_THRESHOLD,
) -> dict[str, RobotEstimate]:
    """Each predicted robot's position from the G channel (see :class:`RobotEstimate`).

    A blob of area ``k`` discs holds ``round(k)`` robots (at least one); blobs under
    ``min_fraction`` of a disc are noise. Robot-blob pairs are matched greedily, nearest first,
    within each blob's capacity — cheap, deterministic (ties go to the earlier id), and for
    a handful of robots as good as an optimal assignment."""
    blobs = _blobs(image[..., ROBOT_CHANNEL], threshold, scale)
    disc = math.pi * radius**2
    area = blobs.mass / scale**2
    keep = np.flatnonzero(area >= min_fraction * disc)
    capacity = {int(b): max(1, round(float(area[b]) / disc)) for b in keep}
    ids = sorted(predictions)
    match = _assign(ids, predictions, blobs.mean, capacity)
    return {rid: _robot_result(rid, predictions[rid], match.get(rid), blobs, area, capacity)
            for rid in ids}


def _assign(
    ids: list[str],
    predictions: Mapping[str, tuple[float, float]],
    centers: FloatArray,
    capacity: Mapping[int, int],
) -> dict[str, int]:
    """Greedy nearest-first matching of robot ids to blobs with capacities."""
    pairs = sorted(
        (math.dist(predictions[rid], centers[b]), i, b)
        for i, rid in enumerate(ids) for b in capacity
    )
    left, match = dict(capacity), {}
    for _, i, b in pairs:
        if ids[i] not in match and left[b] > 0:
            match[ids[i]] = b
            left[b] -= 1
    return match


def _robot_result(
    rid: str,
    prediction: tuple[float, float],
    blob: int | None,
    blobs: _Blobs,
    area: FloatArray,
    capacity: Mapping[int, int],
) -> RobotEstimate:
    """The estimate for one robot given the blob it was matched to (if any)."""
    px, py = float(prediction[0]), float(prediction[1])
    if blob is None:
        return RobotEstimate(rid, px, py, True, 0, 0.0)
    shared = capacity[blob]
    if shared > 1:  # touching robots: the blob's centroid is nobody's position
        return RobotEstimate(rid, px, py, True, shared, float(area[blob]))
    x, y = blobs.mean[blob]
    return RobotEstimate(rid, float(x), float(y), False, 1, float(area[blob]))


# -------------------------------------------------------------------------------- obstacles


def estimate_obstacles(
    image: Image, scale: float, *, min_area: float = 4.0, threshold: int = DEFAULT_THRESHOLD
) -> list[ObstacleEstimate]:
    """Axis-aligned obstacles from the B channel, largest first; blobs under ``min_area``
    (arena units^2) are noise.

    The centre is the blob's centroid. Each side is the blob's coverage projected on that axis
    divided by the projection's peak: the solid interior counts whole pixels and the
    anti-aliased edges their fraction, so the extent is good to a fraction of a pixel."""
    blobs = _blobs(image[..., OBSTACLE_CHANNEL], threshold, scale)
    rows, cols = image.shape[:2]
    width = _extent(blobs, blobs.index % cols, cols)
    height = _extent(blobs, blobs.index // cols, rows)
    order = np.argsort(-blobs.mass, kind="stable")
    return [
        ObstacleEstimate(float(blobs.mean[b, 0]), float(blobs.mean[b, 1]),
                         float(width[b]) / scale, float(height[b]) / scale)
        for b in order
        if blobs.mass[b] / scale**2 >= min_area
    ]


def _extent(blobs: _Blobs, coordinate: IntArray, size: int) -> FloatArray:
    """Per-blob extent in pixels along one image axis (see :func:`estimate_obstacles`)."""
    profile = np.bincount(blobs.label * size + coordinate, weights=blobs.weight,
                          minlength=blobs.count * size).reshape(blobs.count, size)
    return np.asarray(profile.sum(axis=1) / np.maximum(profile.max(axis=1), 1e-12))


# ----------------------------------------------------------------------------------- fusion


@dataclass(frozen=True)
class FusionConfig:
    """Noise model of the fusion; standard deviations in arena units, times in sim seconds.

    * ``camera_sigma`` — one camera fix. The benchmark measures about 0.1 at scale 0.5;
      0.5 leaves room for frames and odometry that are not quite simultaneous.
    * ``drift_rate`` — growth of the odometry's position variance per sim second (units^2/s):
      wheel slip and pushing the box make dead reckoning wander.
    * ``initial_sigma`` — a robot's odometry before its first camera fix (its start is known
      only roughly), so the first fix is taken almost whole.
    """

    camera_sigma: float = 0.5
    drift_rate: float = 1.0
    initial_sigma: float = 10.0


@dataclass(frozen=True)
class FusedPose:
    """A robot's fused pose. ``theta`` is the odometry's (the camera sees discs).

    ``sim_time`` is the time of the odometry it rests on; ``sigma`` the position's standard
    deviation; ``odometry_age`` and ``vision_age`` are sim seconds since the last odometry and
    the last camera fix (``None``: never fixed); ``corrected`` says this call applied a fix.
    """

    robot: str
    x: float
    y: float
    theta: float
    sim_time: float
    sigma: float
    odometry_age: float
    vision_age: float | None
    corrected: bool

    def to_dict(self) -> dict[str, object]:
        """Plain-data form (JSON-ready)."""
        return asdict(self)


@dataclass
class _Track:
    """One robot's filter state: fused position = odometry + ``offset``."""

    odometry: tuple[float, float, float]
    odometry_time: float
    variance: float
    variance_time: float
    speed: float = 0.0
    offset: tuple[float, float] = (0.0, 0.0)
    last_vision: RobotEstimate | None = None
    last_vision_time: float | None = None

    def position(self) -> tuple[float, float]:
        """Odometry corrected by the camera."""
        return self.odometry[0] + self.offset[0], self.odometry[1] + self.offset[1]


class Fuser:
    """Per-robot fusion of odometry (the motion) with camera fixes (the absolute position).

    A complementary filter in Kalman form: odometry moves the estimate, its variance grows by
    ``drift_rate`` per sim second, and each camera fix pulls the estimate by the gain
    ``P / (P + R)``, ``R = camera_sigma^2 + (speed * lag)^2`` where ``lag`` is the sim time
    between the frame and the odometry it is compared with. Deterministic; all times come from
    the caller (sim time), none from a clock.
    """

    def __init__(self, config: FusionConfig | None = None) -> None:
        self.config = config or FusionConfig()
        self._tracks: dict[str, _Track] = {}

    def update_odometry(
        self, robot: str, x: float, y: float, theta: float, sim_time: float
    ) -> bool:
        """Record a robot's odometry; returns ``False`` (and ignores it) if it is older than
        the last one, so a late message cannot move the robot backwards."""
        track = self._tracks.get(robot)
        if track is None:
            self._tracks[robot] = _Track((x, y, theta), sim_time,
                                         self.config.initial_sigma**2, sim_time)
            return True
        if sim_time < track.odometry_time:
            return False
        dt = sim_time - track.odometry_time
        if dt > 0.0:
            travelled = math.dist(track.odometry[:2], (x, y))
            track.speed = travelled / dt
        track.odometry, track.odometry_time = (x, y, theta), sim_time
        return True

    def predictions(self) -> dict[str, tuple[float, float]]:
        """Current fused positions, the predictions :func:`estimate_robots` matches against."""
        return {rid: track.position() for rid, track in sorted(self._tracks.items())}

    def last_vision(self, robot: str) -> RobotEstimate | None:
        """The last camera fix applied to ``robot``, if any."""
        track = self._tracks.get(robot)
        return None if track is None else track.last_vision

    def fuse(self, estimates: Mapping[str, RobotEstimate], frame_time: float
             ) -> dict[str, FusedPose]:
        """Apply the camera fixes of a frame taken at ``frame_time`` and return every known
        robot's pose. ``fused_only`` estimates and unknown robots carry no fix and are skipped."""
        poses = {}
        for rid, track in sorted(self._tracks.items()):
            self._propagate(track, frame_time)
            estimate = estimates.get(rid)
            corrected = estimate is not None and not estimate.fused_only
            if estimate is not None and corrected:
                self._correct(track, estimate, frame_time)
            poses[rid] = self._pose(rid, track, frame_time, corrected)
        return poses

    def _propagate(self, track: _Track, now: float) -> None:
        """Grow the variance for the sim time since it was last brought up to date."""
        if now > track.variance_time:
            track.variance += self.config.drift_rate * (now - track.variance_time)
            track.variance_time = now

    def _correct(self, track: _Track, estimate: RobotEstimate, frame_time: float) -> None:
        """Inverse-variance blend of the fused position with one camera fix."""
        lag = abs(frame_time - track.odometry_time)
        noise = self.config.camera_sigma**2 + (track.speed * lag) ** 2
        gain = track.variance / (track.variance + noise)
        px, py = track.position()
        track.offset = (track.offset[0] + gain * (estimate.x - px),
                        track.offset[1] + gain * (estimate.y - py))
        track.variance *= 1.0 - gain
        track.last_vision, track.last_vision_time = estimate, frame_time

    @staticmethod
    def _pose(rid: str, track: _Track, now: float, corrected: bool) -> FusedPose:
        """The public view of one track at sim time ``now``."""
        x, y = track.position()
        age = None if track.last_vision_time is None else now - track.last_vision_time
        return FusedPose(rid, x, y, track.odometry[2], track.odometry_time,
                         math.sqrt(track.variance), now - track.odometry_time, age, corrected)
