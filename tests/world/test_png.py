"""The camera's PNG codec: lossless round trip, small on arena images, clear errors."""

from __future__ import annotations

import zlib

import numpy as np
import pytest

from world.camera import CameraScene, render
from world.png import decode_png, encode_png


def test_round_trip_is_lossless_and_small() -> None:
    image = render(CameraScene(box_pose=(200.0, 180.0, 0.4), robots=(("robot-1", 90, 90, 8),),
                               obstacles=((300.0, 300.0, 40.0, 60.0),)), 0.5)
    data = encode_png(image)
    assert np.array_equal(decode_png(data), image)
    assert len(data) < image.nbytes / 20


def test_random_image_round_trip() -> None:
    image = np.random.default_rng(3).integers(0, 256, (7, 5, 3), dtype=np.uint8)
    assert np.array_equal(decode_png(encode_png(image)), image)


def test_up_filter_rows_are_read() -> None:
    image = np.random.default_rng(4).integers(0, 256, (4, 3, 3), dtype=np.uint8)
    rows = image.reshape(4, 9).astype(np.int16)
    up = np.vstack([rows[:1], (rows[1:] - rows[:-1]) % 256]).astype(np.uint8)
    raw = np.hstack([np.full((4, 1), 2, np.uint8), up]).tobytes()
    data = encode_png(image)
    start = data.index(b"IDAT") - 4
    head, tail = data[:start], data[data.index(b"IEND") - 4:]
    body = zlib.compress(raw)
    idat = len(body).to_bytes(4, "big") + b"IDAT" + body + zlib.crc32(b"IDAT" + body
                                                                       ).to_bytes(4, "big")
    assert np.array_equal(decode_png(head + idat + tail), image)


@pytest.mark.parametrize("data, problem", [(b"GIF89a", "signature"),
                                           (b"\x89PNG\r\n\x1a\n", "IHDR")])
def test_bad_input_is_named(data: bytes, problem: str) -> None:
    with pytest.raises(ValueError, match=problem):
        decode_png(data)


def test_wrong_image_type_is_refused() -> None:
    with pytest.raises(ValueError, match="H x W x 3"):
        encode_png(np.zeros((4, 4), np.uint8))


@pytest.mark.parametrize("busy_rows", [
    [], [0], [9], [0, 9], [3, 4, 5], [1, 3], [1, 8], list(range(10)), [2, 7, 8, 9],
])
def test_bands_of_content_between_empty_rows_round_trip(busy_rows: list[int]) -> None:
    # Empty rows are deflated once per run length and spliced in; the stream must still be one
    # valid zlib stream (zlib.decompress checks its Adler-32) wherever the content lies.
    image = np.zeros((10, 6, 3), np.uint8)
    rng = np.random.default_rng(len(busy_rows))
    for row in busy_rows:
        image[row] = rng.integers(1, 256, (6, 3), dtype=np.uint8)
    data = encode_png(image)
    assert np.array_equal(decode_png(data), image)
    idat = data[data.index(b"IDAT") + 4:data.index(b"IEND") - 8]
    assert zlib.decompress(idat) == np.hstack(
        [np.zeros((10, 1), np.uint8), image.reshape(10, 18)]).tobytes()


def test_same_image_same_bytes() -> None:
    image = render(CameraScene(box_pose=(100.0, 300.0, 1.0), robots=(("robot-1", 50, 50, 8),)),
                   0.5)
    assert encode_png(image) == encode_png(image.copy())
