"""The Foxglove messages boxpush writes validate against the JSON schemas Foxglove itself
publishes (npm's ``@foxglove/schemas``, ``@foxglove/schemas/jsonschema``), read from the package
at test time (``schemas.mjs``), never copied into the repository: the 3D scene
(``foxglove.SceneUpdate``) and the camera images (``foxglove.CompressedImage`` for ``png``
frames, ``foxglove.RawImage`` for ``rgb8``).

Needs ``node`` and ``npm`` (``.ci/run`` installs ``tests/js``'s locked packages and sets
``BOXPUSH_REQUIRE_NODE=1``, so there a missing node fails instead of skipping).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path
from typing import Any

import jsonschema
import pytest

from protocol.log.foxglove import image_message
from protocol.log.scene import Arena, scene_update
from protocol.messages import CameraFrame, GoalPose, GroundTruth, Header, Pose, RobotPose
from world.png import encode_png

HERE = Path(__file__).resolve().parent
NAMES = ("SceneUpdate", "CompressedImage", "RawImage")


@pytest.fixture(scope="module")
def schemas() -> dict[str, Any]:
    """Foxglove's schemas by name, from the installed npm package."""
    node, npm = shutil.which("node"), shutil.which("npm")
    if node is None or npm is None:
        message = f"node and npm are needed (node: {node}, npm: {npm})"
        if os.environ.get("BOXPUSH_REQUIRE_NODE") == "1":
            pytest.fail(message)
        pytest.skip(message)
    if not (HERE / "node_modules" / "@foxglove" / "schemas").is_dir():
        done = subprocess.run([npm, "ci", "--no-audit", "--no-fund"], cwd=HERE,
                              capture_output=True, text=True, timeout=600, check=False)
        assert done.returncode == 0, f"npm ci failed:\n{done.stdout}\n{done.stderr}"
    done = subprocess.run([node, str(HERE / "schemas.mjs"), *NAMES], cwd=HERE,
                          capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 0, done.stderr
    found: dict[str, Any] = json.loads(done.stdout)
    return found


def errors(schema: dict[str, Any], payload: bytes) -> list[str]:
    validator = jsonschema.Draft7Validator(schema)
    return [f"{'/'.join(map(str, e.absolute_path))}: {e.message}"
            for e in validator.iter_errors(json.loads(payload))]


def truth() -> GroundTruth:
    return GroundTruth(header=Header(sender="world", seq=3, sim_time=4.5, wall_time=1.8e9),
                       tick=45, box=Pose(x=120.0, y=80.0, theta=0.4),
                       robots=[RobotPose(id=f"robot-{i}", x=50.0 * i, y=30.0, theta=0.1)
                               for i in (1, 2, 3)],
                       goal=GoalPose(x=340.0, y=60.0))


def test_the_scene_validates_against_foxglove_scene_update(schemas: dict[str, Any]) -> None:
    arena = Arena(obstacles=((200.0, 200.0, 40.0, 20.0),))
    payload = scene_update(truth(), arena, "robot-2", 1_800_000_000_123_456_789)
    assert errors(schemas["SceneUpdate"], payload) == []
    scene = json.loads(payload)
    ids = {e["id"] for e in scene["entities"]}
    assert ids == {"arena", "box", "robots", "goal"}
    robots = next(e for e in scene["entities"] if e["id"] == "robots")
    assert [t["text"] for t in robots["texts"]] == ["robot-1", "robot-2 (leader)", "robot-3"]
    arena_entity = next(e for e in scene["entities"] if e["id"] == "arena")
    assert len(arena_entity["cubes"]) == 1 and arena_entity["lines"][0]["type"] == 1
    assert scene["entities"][0]["timestamp"] == {"sec": 1_800_000_000, "nsec": 123_456_789}


def test_the_scene_carries_every_number_exactly() -> None:
    """Positions come through the encoder to the last bit (shortest round-trip floats)."""
    odd = [RobotPose(id=f"robot-{i}", x=0.1 * i + 1e-9, y=1 / 3 + i, theta=0.0)
           for i in range(1, 25)]
    payload = scene_update(truth().model_copy(update={"robots": odd}), Arena(), None, 5)
    robots = next(e for e in json.loads(payload)["entities"] if e["id"] == "robots")
    assert [(c["pose"]["position"]["x"], c["pose"]["position"]["y"])
            for c in robots["cylinders"]] == [(r.x, r.y) for r in odd]


def test_a_broken_scene_fails_the_schema(schemas: dict[str, Any]) -> None:
    scene = json.loads(scene_update(truth(), Arena(), None, 1))
    del scene["entities"][1]["cubes"][0]["color"]
    assert errors(schemas["SceneUpdate"], json.dumps(scene).encode())  # the check can fail


@pytest.mark.parametrize("encoding", ["png", "rgb8"])
def test_camera_images_validate_against_foxglove_images(schemas: dict[str, Any],
                                                        encoding: str) -> None:
    import numpy as np

    pixels = np.zeros((4, 6, 3), dtype=np.uint8)
    data = encode_png(pixels) if encoding == "png" else pixels.tobytes()
    frame = CameraFrame(frame=1, width=6, height=4, scale=0.5, encoding=encoding,
                        data=data)
    name = "CompressedImage" if encoding == "png" else "RawImage"
    assert errors(schemas[name], image_message(frame, 1_800_000_000_000_000_001)) == []
