"""Translation between the pure world's dataclasses and the protocol's messages.

``world/`` must not import ``protocol/`` (both are ground floor); this module is where the world
process meets the wire.
"""

from __future__ import annotations

from typing import Literal

from protocol import messages as m
from world import camera
from world.physics import DriveCommand, PushCommand, RobotCommand, SenseReading, Snapshot
from world.png import encode_png
from world.scenario import ResolvedScenario

__all__ = ["WALL_NAMES", "camera_frame", "ground_truth", "sense_message", "to_command"]

#: The robots read walls by side of the arena; the physics names them by compass point.
WALL_NAMES = {"west": "left", "east": "right", "south": "bottom", "north": "top"}


# Messages are validated from one nested dict in one call into pydantic-core: a constructor
# per nested model (a Pose, every SensedRobot...) costs a Python __init__ frame each, and for
# 24 robots' Senses a tick that was a third of building them. Still validated: a NaN out of
# the physics is refused here, not on the robots' side.
_SENSE = m.Sense.__pydantic_validator__.validate_python
_GROUND_TRUTH = m.GroundTruth.__pydantic_validator__.validate_python


def sense_message(reading: SenseReading) -> m.Sense:
    """A robot's ``Sense`` from its local reading."""
    box, pose = reading.box, reading.pose
    sense: m.Sense = _SENSE({
        "robot": reading.robot, "tick": reading.tick,
        "odometry": {"x": pose.x, "y": pose.y, "theta": pose.theta},
        "vx": reading.vx, "vy": reading.vy,
        "box": None if box is None else {"x": box.x, "y": box.y, "theta": box.theta},
        "robots": [{"id": r.id, "x": r.x, "y": r.y} for r in reading.robots],
        "walls": {WALL_NAMES.get(w.wall, w.wall): max(0.0, w.distance) for w in reading.walls},
        "obstacles": [{"x": o.x, "y": o.y, "width": o.width, "height": o.height}
                      for o in reading.obstacles],
        "touching_box": reading.touching_box, "bumped": reading.bumped,
    })
    return sense


def ground_truth(snap: Snapshot) -> m.GroundTruth:
    """``GroundTruth`` of a snapshot."""
    box, goal = snap.box, snap.goal
    truth: m.GroundTruth = _GROUND_TRUTH({
        "tick": snap.tick,
        "box": {"x": box.x, "y": box.y, "theta": box.theta},
        "robots": [{"id": r.id, "x": r.x, "y": r.y, "theta": r.theta} for r in snap.robots],
        "goal": {"x": goal.x, "y": goal.y, "theta": goal.theta},
        "complete": snap.complete,
    })
    return truth


def camera_frame(snap: Snapshot, resolved: ResolvedScenario, frame: int,
                 scale: float, encoding: Literal["png", "rgb8"] = "png") -> m.CameraFrame:
    """Render the top-down camera image of a snapshot."""
    s = resolved.scenario
    radius = s.robots.radius
    scene = camera.CameraScene(
        arena=(s.world.size[0], s.world.size[1]),
        box_pose=(snap.box.x, snap.box.y, snap.box.theta),
        box_size=(s.box.size[0], s.box.size[1]),
        robots=tuple((r.id, r.x, r.y, radius) for r in snap.robots),
        obstacles=tuple((o.center[0], o.center[1], o.size[0], o.size[1]) for o in s.obstacles),
    )
    image = camera.render(scene, scale)
    height, width = image.shape[:2]
    data = encode_png(image) if encoding == "png" else camera.encode_frame(image)
    return m.CameraFrame(frame=frame, width=width, height=height, scale=scale,
                         encoding=encoding, data=data)


def to_command(msg: m.Drive | m.Push) -> RobotCommand:
    """The physics command of a robot's message."""
    if isinstance(msg, m.Push):
        return PushCommand(beta=msg.beta, theta=msg.theta, force=msg.force)
    return DriveCommand(vx=msg.vx, vy=msg.vy)
