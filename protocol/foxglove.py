"""Foxglove's well-known schemas, so a recorded log shows pictures and not only JSON trees.

Foxglove's Image panel reads ``foxglove.RawImage``; a JSON-encoded message of it carries its
bytes as base64 (``contentEncoding: base64``), exactly as :class:`~protocol.messages.CameraFrame`
does, so the conversion only renames fields. The schema below follows the one Foxglove publishes
(``@foxglove/schemas``, ``RawImage.json``).
"""

from __future__ import annotations

import base64
import json

from protocol.messages import CameraFrame

__all__ = ["CAMERA_FRAME_ID", "RAW_IMAGE_SCHEMA", "RAW_IMAGE_SCHEMA_NAME", "raw_image"]

RAW_IMAGE_SCHEMA_NAME = "foxglove.RawImage"
#: The frame of reference named in every image: the overhead camera.
CAMERA_FRAME_ID = "camera"

_TIME = {
    "type": "object",
    "title": "time",
    "properties": {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999},
    },
}

RAW_IMAGE_SCHEMA: bytes = json.dumps({
    "title": RAW_IMAGE_SCHEMA_NAME,
    "description": "A raw image",
    "type": "object",
    "properties": {
        "timestamp": {**_TIME, "description": "Timestamp of image"},
        "frame_id": {"type": "string", "description": "Frame of reference for the image"},
        "width": {"type": "integer", "minimum": 0, "description": "Image width"},
        "height": {"type": "integer", "minimum": 0, "description": "Image height"},
        "encoding": {"type": "string", "description": "Encoding of the raw image data"},
        "step": {"type": "integer", "minimum": 0, "description": "Byte length of a single row"},
        "data": {"type": "string", "contentEncoding": "base64", "description": "Raw image data"},
    },
}, sort_keys=True).encode()


def raw_image(frame: CameraFrame, stamp_ns: int) -> bytes:
    """The ``foxglove.RawImage`` JSON of ``frame``, stamped ``stamp_ns`` (ns since the epoch)."""
    head = json.dumps({
        "timestamp": {"sec": stamp_ns // 1_000_000_000, "nsec": stamp_ns % 1_000_000_000},
        "frame_id": CAMERA_FRAME_ID,
        "width": frame.width,
        "height": frame.height,
        "encoding": frame.encoding,
        "step": 3 * frame.width,  # rgb8: three bytes a pixel, rows unpadded
    }).encode()
    # Splice the base64 in as bytes: a frame is ~0.5 MB and needs no JSON escaping.
    return head[:-1] + b', "data": "' + base64.b64encode(frame.data) + b'"}'
