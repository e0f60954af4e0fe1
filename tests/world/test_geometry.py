"""Geometry's one angle wrap (floats and arrays alike), alpha and its bin."""

from __future__ import annotations

import math

import numpy as np
import pytest

from world.geometry import alpha_of, perimeter_point, perimeter_point_at, state_bin, wrap_angle


@pytest.mark.parametrize(("angle", "wrapped"), [
    (0.0, 0.0), (math.pi, -math.pi), (-math.pi, -math.pi), (3 * math.pi / 2, -math.pi / 2),
    (-3 * math.pi / 2, math.pi / 2), (7.0, 7.0 - 2 * math.pi), (-20.0, -20.0 + 6 * math.pi),
])
def test_a_float_wraps_into_the_half_open_turn(angle: float, wrapped: float) -> None:
    got = wrap_angle(angle)
    assert type(got) is float and -math.pi <= got < math.pi
    assert got == pytest.approx(wrapped)


def test_floats_and_arrays_wrap_alike() -> None:
    angles = np.linspace(-25.0, 25.0, 301)
    as_array = wrap_angle(angles)
    assert isinstance(as_array, np.ndarray) and as_array.shape == angles.shape
    assert as_array.tolist() == pytest.approx([wrap_angle(float(a)) for a in angles])
    assert np.allclose(np.cos(as_array), np.cos(angles)) and np.allclose(np.sin(as_array),
                                                                         np.sin(angles))


def test_alpha_is_the_goal_angle_in_the_box_frame() -> None:
    assert alpha_of((0.0, 0.0, 0.0), (5.0, 0.0)) == pytest.approx(0.0)
    assert alpha_of((0.0, 0.0, 0.0), (0.0, 5.0)) == pytest.approx(math.pi / 2)
    # box turned +90°: a goal to the world's +x lies along the box's -y
    assert alpha_of((1.0, 1.0, math.pi / 2), (6.0, 1.0)) == pytest.approx(-math.pi / 2)
    assert -math.pi <= alpha_of((0.0, 0.0, 0.0), (-5.0, 0.0)) < math.pi


def test_bins_are_centred_on_the_headings() -> None:
    width = 2 * math.pi / 16
    assert state_bin(0.0, 16) == 0
    assert state_bin(-0.49 * width, 16) == 0 and state_bin(0.49 * width, 16) == 0
    assert state_bin(0.51 * width, 16) == 1 and state_bin(-0.51 * width, 16) == 15
    assert state_bin(math.pi, 16) == 8 and state_bin(-math.pi, 16) == 8
    assert {state_bin(a, 16) for a in np.linspace(-math.pi, math.pi, 1000)} == set(range(16))


@pytest.mark.parametrize("size", [(60.0, 40.0), (120.0, 80.0), (50.0, 50.0)])
def test_the_scalar_perimeter_point_is_the_array_one(size: tuple[float, float]) -> None:
    # Every face, every corner (a corner belongs to the face the walk leaves), and betas
    # outside [0, 1) that wrap.
    w, h = size
    corners = np.array([h / 2, h / 2 + w, 1.5 * h + w, 1.5 * h + 2 * w]) / (2 * (w + h))
    betas = np.concatenate([np.linspace(-1.0, 2.0, 301), corners, corners - 1e-12, [0.0, 1.0]])
    points, normals = perimeter_point(betas, size)
    for beta, point, normal in zip(betas, points, normals, strict=True):
        got_point, got_normal = perimeter_point_at(float(beta), size)
        assert got_point == pytest.approx(tuple(point), abs=1e-9)
        assert got_normal == tuple(normal)
