"""A minimal PNG codec for the camera's 8-bit RGB frames (stdlib zlib + numpy).

Why not raw ``rgb8``: a 200x200 frame is 120 KB raw but a few KB as PNG (the arena is mostly
empty floor), and every frame crosses the router, the vision agent and the recorder at up to
hundreds of frames per wall second at ``--speed max``. PNG is also what Foxglove's
``CompressedImage`` shows directly. The encoder writes filter type 0 (none) rows, which zlib
compresses well on these images; the decoder reads filter types 0 (none) and 2 (up), which is
what this encoder and common writers use for such images, and refuses the rest by name.
"""

from __future__ import annotations

import functools
import struct
import zlib

import numpy as np
from numpy.typing import NDArray

__all__ = ["decode_png", "encode_png"]

_SIGNATURE = b"\x89PNG\r\n\x1a\n"
#: zlib level 1: nearly the size of level 6 on these images at a fraction of the time.
_LEVEL = 1
#: A zlib header (deflate, 32 KiB window, "fastest"; the pair is a multiple of 31, as required)
#: and the final, empty fixed-Huffman block that ends a deflate stream.
_ZLIB_HEADER = b"\x78\x01"
_FINAL_BLOCK = b"\x03\x00"
_ADLER_MOD = 65521
_MEM_LEVEL = 4
#: Empty rows between two bands of content below which both stay one band.
_MIN_GAP = 4


def _chunk(kind: bytes, data: bytes) -> bytes:
    crc = zlib.crc32(kind + data) & 0xFFFFFFFF
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", crc)


def encode_png(image: NDArray[np.uint8]) -> bytes:
    """PNG bytes of an ``H x W x 3`` uint8 image."""
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"expected an H x W x 3 uint8 image, got {image.dtype} {image.shape}")
    height, width = image.shape[:2]
    header = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)  # 8-bit RGB, no interlace
    return (_SIGNATURE + _chunk(b"IHDR", header)
            + _chunk(b"IDAT", _zlib_rows(image.reshape(height, 3 * width)))
            + _chunk(b"IEND", b""))


def _zlib_rows(pixels: NDArray[np.uint8]) -> bytes:
    """The zlib stream of the rows of ``pixels``, each prefixed by filter type 0 (none).

    Why not one ``zlib.compress``: an arena frame is mostly empty floor, and deflating those
    zero rows is most of the encoder's time. So only bands of rows that hold something are
    deflated; each run of empty rows between them is a deflate segment computed once per
    length and reused. Every segment comes from a fresh compressor and ends byte-aligned
    (``Z_SYNC_FLUSH``), so none refers back into another and they concatenate into one valid
    deflate stream. The Adler-32 of a run of n zero bytes has a closed form: A stays, B grows
    by n·A.
    """
    height, row = pixels.shape[0], 1 + pixels.shape[1]
    busy = np.flatnonzero(pixels.any(axis=1))
    segments, adler, done = [_ZLIB_HEADER], 1, 0
    for start, end in _bands(busy):
        if start > done:
            segments.append(_zero_segment((start - done) * row))
            adler = _adler_of_zeros(adler, (start - done) * row)
        rows = np.zeros((end - start, row), dtype=np.uint8)  # column 0: filter type 0
        rows[:, 1:] = pixels[start:end]
        data = rows.tobytes()
        segments.append(_deflate_segment(data))
        adler = zlib.adler32(data, adler)
        done = end
    if height > done:
        segments.append(_zero_segment((height - done) * row))
        adler = _adler_of_zeros(adler, (height - done) * row)
    segments.append(_FINAL_BLOCK)
    segments.append(struct.pack(">I", adler))
    return b"".join(segments)


def _bands(busy: NDArray[np.intp]) -> list[tuple[int, int]]:
    """``[start, end)`` row ranges covering ``busy`` rows; gaps shorter than
    :data:`_MIN_GAP` rows stay inside a band (a segment costs more than deflating them)."""
    if busy.size == 0:
        return []
    breaks = np.flatnonzero(np.diff(busy) > _MIN_GAP)
    starts = [int(busy[0]), *(int(busy[b + 1]) for b in breaks)]
    ends = [*(int(busy[b]) + 1 for b in breaks), int(busy[-1]) + 1]
    return list(zip(starts, ends, strict=True))


def _deflate_segment(data: bytes) -> bytes:
    # Raw deflate; memory level 4 (of 9) halves the time of the default 8 on these small
    # bands (a smaller hash table to set up per compressor) for about the same size.
    compressor = zlib.compressobj(_LEVEL, zlib.DEFLATED, -zlib.MAX_WBITS, _MEM_LEVEL)
    return compressor.compress(data) + compressor.flush(zlib.Z_SYNC_FLUSH)


@functools.lru_cache(maxsize=1024)
def _zero_segment(length: int) -> bytes:
    return _deflate_segment(bytes(length))


def _adler_of_zeros(adler: int, length: int) -> int:
    a, b = adler & 0xFFFF, adler >> 16
    return (((b + length * a) % _ADLER_MOD) << 16) | a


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
