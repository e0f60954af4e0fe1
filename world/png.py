"""A minimal PNG codec for the camera's 8-bit RGB frames (stdlib zlib + numpy).

Why not raw ``rgb8``: a 200x200 frame is 120 KB raw but a few KB as PNG (the arena is mostly
empty floor), and every frame crosses the router, the vision agent and the recorder at up to
hundreds of frames per wall second at ``--speed max``. PNG is also what Foxglove's
``CompressedImage`` shows directly. The encoder writes filter type 0 (none) rows, which zlib
compresses well on these images; the decoder reads filter types 0 (none) and 2 (up), which is
what this encoder and common writers use for such images, and refuses the rest by name.
"""

from __future__ import annotations

import struct
import zlib

import numpy as np
from numpy.typing import NDArray

__all__ = ["decode_png", "encode_png"]

_SIGNATURE = b"\x89PNG\r\n\x1a\n"
#: zlib level 1: nearly the size of level 6 on these images at a fraction of the time.
_LEVEL = 1


def _chunk(kind: bytes, data: bytes) -> bytes:
    crc = zlib.crc32(kind + data) & 0xFFFFFFFF
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", crc)


def encode_png(image: NDArray[np.uint8]) -> bytes:
    """PNG bytes of an ``H x W x 3`` uint8 image."""
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"expected an H x W x 3 uint8 image, got {image.dtype} {image.shape}")
    height, width = image.shape[:2]
    rows = np.zeros((height, 1 + 3 * width), dtype=np.uint8)  # column 0: filter type 0
    rows[:, 1:] = image.reshape(height, 3 * width)
    header = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)  # 8-bit RGB, no interlace
    return (_SIGNATURE + _chunk(b"IHDR", header)
            + _chunk(b"IDAT", zlib.compress(rows.tobytes(), _LEVEL)) + _chunk(b"IEND", b""))


def decode_png(data: bytes) -> NDArray[np.uint8]:
    """The ``H x W x 3`` image of an 8-bit RGB, non-interlaced PNG; ValueError otherwise."""
    if not data.startswith(_SIGNATURE):
        raise ValueError("not a PNG (bad signature)")
    pos, idat, header = len(_SIGNATURE), [], None
    while pos + 8 <= len(data):
        (length,), kind = struct.unpack(">I", data[pos:pos + 4]), data[pos + 4:pos + 8]
        body = data[pos + 8:pos + 8 + length]
        if len(body) != length:
            raise ValueError("truncated PNG chunk")
        if kind == b"IHDR":
            header = struct.unpack(">IIBBBBB", body)
        elif kind == b"IDAT":
            idat.append(body)
        elif kind == b"IEND":
            break
        pos += 12 + length
    if header is None or not idat:
        raise ValueError("PNG without IHDR or IDAT")
    width, height, depth, colour, _, _, interlace = header
    if (depth, colour, interlace) != (8, 2, 0):
        raise ValueError(f"only 8-bit RGB non-interlaced PNGs are read, not depth {depth} "
                         f"colour type {colour} interlace {interlace}")
    raw = np.frombuffer(zlib.decompress(b"".join(idat)), dtype=np.uint8)
    if raw.size != height * (1 + 3 * width):
        raise ValueError("PNG image data does not match its size")
    rows = raw.reshape(height, 1 + 3 * width)
    return _unfilter(rows).reshape(height, width, 3)


def _unfilter(rows: NDArray[np.uint8]) -> NDArray[np.uint8]:
    filters = rows[:, 0]
    out = rows[:, 1:].copy()
    if np.all(filters == 0):
        return out
    bad = sorted(set(filters.tolist()) - {0, 2})
    if bad:
        raise ValueError(f"PNG row filter types {bad} are not supported (only 0 and 2)")
    # "Up" adds the row above, modulo 256; above the first row is zero, so it stays as it is.
    for r in range(1, out.shape[0]):
        if filters[r] == 2:
            out[r] = out[r] + out[r - 1]
    return out
