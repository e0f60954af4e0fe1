"""The camera: pixel mapping, class channels, anti-aliasing, determinism and the frame codec."""

from __future__ import annotations

import ast
import inspect
import math

import numpy as np
import pytest

from world import camera
from world.camera import (
    BOX_CHANNEL,
    OBSTACLE_CHANNEL,
    ROBOT_CHANNEL,
    CameraScene,
    decode_frame,
    encode_frame,
    image_shape,
    pixel_to_world,
    render,
    world_to_pixel,
)

SCENE = CameraScene(
    arena=(400.0, 400.0),
    box_pose=(200.0, 150.0, 0.3),
    box_size=(60.0, 40.0),
    robots=[("robot-1", 100.0, 100.0, 10.0), ("robot-2", 300.0, 300.0, 10.0)],
    obstacles=[(60.0, 340.0, 40.0, 30.0)],
)


def coverage_area(image: np.ndarray, channel: int, scale: float) -> float:
    """Area (arena units^2) painted on one channel."""
    return float(image[..., channel].sum()) / 255.0 / scale**2


def test_default_scale_gives_200_by_200_rgb8() -> None:
    image = render(SCENE)
    assert image.shape == (200, 200, 3)
    assert image.dtype == np.uint8
    assert render(SCENE, scale=1.0).shape == (400, 400, 3)
    assert image_shape((400.0, 300.0), 0.5) == (150, 200)


@pytest.mark.parametrize("scale", [0.0, -1.0])
def test_scale_must_be_positive(scale: float) -> None:
    with pytest.raises(ValueError, match="scale"):
        render(SCENE, scale=scale)


def test_pixel_mapping_round_trip() -> None:
    rng = np.random.default_rng(3)
    x, y = rng.uniform(0, 400, 1000), rng.uniform(0, 400, 1000)
    u, v = world_to_pixel(x, y, 0.5, 400.0)
    back_x, back_y = pixel_to_world(u, v, 0.5, 400.0)
    np.testing.assert_allclose(back_x, x, atol=1e-9)
    np.testing.assert_allclose(back_y, y, atol=1e-9)


def test_pixel_centres_and_row_zero_at_the_top() -> None:
    # Pixel (row 0, col 0) is the top-left 2 x 2 unit square at scale 0.5: centre (1, 399).
    x, y = pixel_to_world(0.5, 0.5, 0.5, 400.0)
    assert (float(x), float(y)) == (1.0, 399.0)
    u, v = world_to_pixel(400.0, 0.0, 0.5, 400.0)
    assert (float(u), float(v)) == (200.0, 200.0)
    image = render(CameraScene(robots=[("r", 20.0, 380.0, 10.0)]))
    rows, cols = np.nonzero(image[..., ROBOT_CHANNEL])
    assert rows.max() < 25 and cols.max() < 25  # top-left corner of the image


def test_channels_carry_classes() -> None:
    only_box = render(CameraScene(box_pose=(200.0, 200.0, 0.0)))
    only_robot = render(CameraScene(robots=[("r", 200.0, 200.0, 10.0)]))
    only_obstacle = render(CameraScene(obstacles=[(200.0, 200.0, 30.0, 30.0)]))
    for image, channel in [(only_box, BOX_CHANNEL), (only_robot, ROBOT_CHANNEL),
                           (only_obstacle, OBSTACLE_CHANNEL)]:
        others = [c for c in range(3) if c != channel]
        assert image[..., channel].any()
        assert not image[..., others].any()


def test_touching_bodies_do_not_hide_each_other() -> None:
    # A robot pressed against the box's right face: the box keeps its full area.
    scene = CameraScene(box_pose=(200.0, 200.0, 0.0), robots=[("r", 240.0, 200.0, 10.0)])
    image = render(scene)
    assert coverage_area(image, BOX_CHANNEL, 0.5) == pytest.approx(2400.0, rel=2e-3)
    assert coverage_area(image, ROBOT_CHANNEL, 0.5) == pytest.approx(math.pi * 100, rel=5e-3)


@pytest.mark.parametrize("theta", [0.0, 0.1, 0.7, math.pi / 4, 2.0, -1.3])
def test_coverage_preserves_area_at_any_heading(theta: float) -> None:
    image = render(CameraScene(box_pose=(200.3, 150.7, theta)))
    assert coverage_area(image, BOX_CHANNEL, 0.5) == pytest.approx(2400.0, rel=3e-3)


def reference_coverage(signed_distance: np.ndarray, scale: float) -> np.ndarray:
    """The documented coverage rule, quantised to 0..255."""
    return np.asarray(np.rint(np.clip(0.5 - signed_distance * scale, 0.0, 1.0) * 255.0))


def test_windowed_painting_matches_a_full_frame_reference() -> None:
    # Evaluated on every pixel, the coverage rule must give the same image: nothing of the
    # anti-aliased fringe may be lost to the per-body windows.
    rng = np.random.default_rng(9)
    scale = 0.5
    xs, ys = pixel_to_world(np.arange(200) + 0.5, np.arange(200) + 0.5, scale, 400.0)
    gx, gy = np.meshgrid(xs, ys)
    for _ in range(20):
        x, y, theta, rx, ry = rng.uniform(0, 400), rng.uniform(0, 400), rng.uniform(-4, 4), \
            rng.uniform(0, 400), rng.uniform(0, 400)
        image = render(CameraScene(box_pose=(x, y, theta), robots=[("r", rx, ry, 10.0)]), scale)
        c, s = math.cos(theta), math.sin(theta)
        qx = np.abs(c * (gx - x) + s * (gy - y)) - 30.0
        qy = np.abs(c * (gy - y) - s * (gx - x)) - 20.0
        box = np.hypot(np.maximum(qx, 0), np.maximum(qy, 0)) + np.minimum(np.maximum(qx, qy), 0)
        disc = np.hypot(gx - rx, gy - ry) - 10.0
        for channel, distance in [(BOX_CHANNEL, box), (ROBOT_CHANNEL, disc)]:
            diff = np.abs(image[..., channel] - reference_coverage(distance, scale))
            assert diff.max() <= 1.0


@pytest.mark.parametrize("count", [2, 3, 24])
@pytest.mark.parametrize("scale", [0.5, 1.0, 0.37])
def test_many_discs_painted_at_once_match_each_disc_on_the_full_frame(scale: float,
                                                                      count: int) -> None:
    """Robots of mixed sizes, overlapping each other and the image's edges, painted one by one
    (few) or in one pass (many): every pixel is the max over the discs of each disc's coverage
    evaluated on the whole frame, to the last bit (no fringe lost to a window, none left from
    another's)."""
    rng = np.random.default_rng(4)
    rows, cols = image_shape((800.0, 600.0), scale)
    xs, ys = pixel_to_world(np.arange(cols) + 0.5, np.arange(rows) + 0.5, scale, 600.0)
    gx, gy = np.meshgrid(xs, ys)
    for _ in range(10):
        robots = [(f"r{i}", float(rng.uniform(-30, 830)), float(rng.uniform(-30, 630)),
                   float(rng.uniform(3, 25))) for i in range(count)]
        robots += [("twin", robots[0][1] + 4.0, robots[0][2], robots[0][3])]  # overlapping
        image = render(CameraScene(arena=(800.0, 600.0), box_pose=None, robots=robots), scale)
        expected = np.zeros((rows, cols), dtype=np.uint8)
        for _, rx, ry, r in robots:
            expected = np.maximum(expected, camera._coverage(np.hypot(gx - rx, gy - ry) - r,
                                                             scale))
        assert np.array_equal(image[..., ROBOT_CHANNEL], expected)
        assert not image[..., BOX_CHANNEL].any() and not image[..., OBSTACLE_CHANNEL].any()


def test_edges_are_anti_aliased() -> None:
    box = render(CameraScene(box_pose=(200.3, 150.7, 0.4)))[..., BOX_CHANNEL]
    partial = np.count_nonzero((box > 0) & (box < 255))
    assert partial > 50  # roughly the perimeter in pixels (2 * (30 + 20) at scale 0.5)
    assert np.count_nonzero(box == 255) > 400


def test_bodies_off_the_image_are_clipped_or_absent() -> None:
    gone = render(CameraScene(box_pose=(-100.0, 200.0, 0.0), robots=[("r", 500.0, 500.0, 10.0)]))
    assert not gone.any()
    half = render(CameraScene(obstacles=[(0.0, 200.0, 40.0, 40.0)]))
    assert coverage_area(half, OBSTACLE_CHANNEL, 0.5) == pytest.approx(800.0, rel=1e-3)


def test_render_is_deterministic_and_noise_is_seeded() -> None:
    assert render(SCENE).tobytes() == render(SCENE).tobytes()
    clean = render(SCENE)
    noisy = render(SCENE, noise_std=8.0, seed=1)
    assert np.array_equal(noisy, render(SCENE, noise_std=8.0, seed=1))
    assert not np.array_equal(noisy, render(SCENE, noise_std=8.0, seed=2))
    assert not np.array_equal(noisy, clean)
    assert abs(float(noisy.astype(float).mean() - clean.astype(float).mean())) < 4.0


def test_scene_is_immutable_and_hashable() -> None:
    assert isinstance(SCENE.robots, tuple) and isinstance(SCENE.obstacles, tuple)
    assert hash(SCENE) == hash(CameraScene(**{f: getattr(SCENE, f) for f in
                                             ("arena", "box_pose", "box_size", "robots",
                                              "obstacles")}))
    with pytest.raises(AttributeError):
        SCENE.box_pose = None  # type: ignore[misc]


def test_frame_codec_is_raw_rgb8_row_major() -> None:
    image = render(SCENE, noise_std=20.0, seed=5)
    height, width = image.shape[:2]
    data = encode_frame(image)
    assert len(data) == 3 * width * height
    r, c = 17, 123
    assert tuple(data[(r * width + c) * 3:(r * width + c) * 3 + 3]) == tuple(image[r, c])
    assert np.array_equal(decode_frame(data, width, height), image)


def test_frame_codec_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="rgb8"):
        decode_frame(b"\x00" * 10, 2, 2)
    with pytest.raises(ValueError, match="uint8"):
        encode_frame(np.zeros((2, 2, 3), dtype=np.float32))
    with pytest.raises(ValueError, match="uint8"):
        encode_frame(np.zeros((2, 2), dtype=np.uint8))


def test_public_names_exist() -> None:
    assert all(hasattr(camera, name) for name in camera.__all__)


def test_camera_imports_only_numpy_and_the_standard_library() -> None:
    tree = ast.parse(inspect.getsource(camera))
    imported = {alias.name.split(".")[0] for node in ast.walk(tree)
                if isinstance(node, ast.Import) for alias in node.names}
    imported |= {node.module.split(".")[0] for node in ast.walk(tree)
                 if isinstance(node, ast.ImportFrom) and node.module}
    assert imported <= {"__future__", "math", "collections", "dataclasses", "numpy"}
