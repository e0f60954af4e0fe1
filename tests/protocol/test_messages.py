"""The protocol's models, topics and module surface: what other processes and tools rely on."""

from __future__ import annotations

import importlib
import json
import math
import pkgutil
from pathlib import Path
from typing import Any

import pytest
from pydantic import ValidationError

from protocol import messages as m
from protocol import topics as t
from protocol.codec import DecodeError, decode, encode, schema_bytes, schema_name

RUN = "test-run"
POSE = m.Pose(x=1.0, y=2.0, theta=0.5)
GOAL = m.GoalPose(x=10.0, y=380.0)
ASSIGN = [m.Assignment(robot="robot-1", theta=0.1, beta=0.25, force=3.0)]
HEADER = m.Header(sender="robot-1", seq=7, sim_time=1.5, wall_time=1.7e9)

#: One realistic instance of every model in MESSAGE_TYPES (a new model must add one here).
EXAMPLES: dict[str, m.Message] = {
    "Heartbeat": m.Heartbeat(agent="robot-1", kind="robot", info={"a": 1, "b": "x", "c": None}),
    "GroundTruth": m.GroundTruth(
        tick=3, box=POSE, robots=[m.RobotPose(id="robot-1", x=1, y=2)], goal=GOAL
    ),
    "CameraFrame": m.CameraFrame(frame=1, width=2, height=1, scale=0.5, data=b"\x00\xff" * 3),
    "Sense": m.Sense(
        robot="robot-1", tick=9, odometry=POSE, box=POSE,
        robots=[m.SensedRobot(id="robot-2", x=3, y=4)], walls={"north": 12.0},
        obstacles=[m.Obstacle(x=5, y=6, width=7, height=8)], touching_box=True,
    ),
    "Drive": m.Drive(robot="robot-1", tick=1, vx=0.5, vy=-0.5),
    "Push": m.Push(robot="robot-1", tick=1, beta=0.5, theta=3.0, force=2.0),
    "Goal": m.Goal(goal=m.GoalPose(x=340, y=60, theta=1.0), reason="scenario"),
    "WorldState": m.WorldState(frame=2, box=POSE, goal=GOAL, stale=True, age=0.2),
    "BoxFound": m.BoxFound(robot="robot-2", box=POSE, found_at=4.5),
    "Leader": m.Leader(term=2, leader="robot-2", box=POSE, found_at=4.5),
    "StrategyRequest": m.StrategyRequest(
        term=1, round=0, leader="robot-1", robots=["robot-1"], box=POSE, goal=GOAL
    ),
    "Advice": m.Advice(
        term=1, round=0, subgoal=GOAL, alpha=0.3, state=2,
        ga=m.Proposal(source="ga", assignments=ASSIGN, score=1.0, generations=50),
        rl=m.Proposal(source="rl", assignments=ASSIGN, action=4, visits=3),
        p_ga=0.4, p_rl=0.6, choice="rl", assignments=ASSIGN, arbitration={"q": 0.5},
    ),
    "Command": m.Command(term=1, round=2, assignments=ASSIGN, source="ga"),
    "Ready": m.Ready(term=1, round=2, robot="robot-3"),
    "Blocked": m.Blocked(term=1, round=2, robot="robot-3", reason="obstacle"),
    "Begin": m.Begin(term=1, round=2),
    "Experience": m.Experience(
        term=1, round=2, source="rl", state=1, action=0, assignments=ASSIGN, reward=-0.5,
        next_state=2, box_before=POSE, box_after=POSE, goal=GOAL, duration=2.0,
    ),
    "Done": m.Done(term=1, rounds=12, sim_time=80.0),
}


def with_header(msg: m.Message) -> m.Message:
    """``msg`` with a non-default header, as the bus would send it."""
    return msg.model_copy(update={"header": HEADER})


# --- models ----------------------------------------------------------------------------------


def test_every_model_has_an_example() -> None:
    assert set(EXAMPLES) == set(m.MESSAGE_TYPES)


@pytest.mark.parametrize("name", sorted(m.MESSAGE_TYPES))
def test_json_round_trip(name: str) -> None:
    msg = with_header(EXAMPLES[name])
    assert decode(m.MESSAGE_TYPES[name], encode(msg)) == msg


@pytest.mark.parametrize("name", sorted(m.MESSAGE_TYPES))
def test_models_are_frozen(name: str) -> None:
    with pytest.raises(ValidationError, match="frozen"):
        EXAMPLES[name].header = HEADER  # type: ignore[misc]


@pytest.mark.parametrize("name", sorted(m.MESSAGE_TYPES))
def test_unknown_fields_are_rejected(name: str) -> None:
    model = m.MESSAGE_TYPES[name]
    data = json.loads(encode(EXAMPLES[name]))
    with pytest.raises(DecodeError, match="surprise: Extra inputs"):
        decode(model, json.dumps({**data, "surprise": 1}).encode())
    nested = {**data, "header": {**data["header"], "surprise": 1}}
    with pytest.raises(DecodeError, match=r"header\.surprise: Extra inputs"):
        decode(model, json.dumps(nested).encode())
    with pytest.raises(ValidationError):
        model(**data, surprise=1)


@pytest.mark.parametrize("name", sorted(m.MESSAGE_TYPES))
def test_schema_name_is_class_name(name: str) -> None:
    model = m.MESSAGE_TYPES[name]
    assert model.__name__ == name == schema_name(model)
    schema = json.loads(schema_bytes(model))
    assert schema["title"] == name
    assert "header" in schema["properties"]


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_floats_rejected_at_construction(bad: float) -> None:
    with pytest.raises(ValidationError):
        m.Pose(x=bad, y=0.0)
    with pytest.raises(ValidationError):
        m.Header(sim_time=bad)


@pytest.mark.parametrize("literal", ["NaN", "Infinity", "-Infinity", "1e999", "-1e999"])
def test_non_finite_floats_rejected_at_decode(literal: str) -> None:
    raw = b'{"robot": "robot-1", "tick": 1, "vx": %s, "vy": 0.0}' % literal.encode()
    with pytest.raises(DecodeError, match="vx"):
        decode(m.Drive, raw)


@pytest.mark.parametrize(
    "payload",
    [b"", b"\xff\xfe garbage", b"[1, 2, 3]", b'{"robot": "r"', b'{"term": 1, "round": 0}'],
)
def test_decode_error_names_the_model(payload: bytes) -> None:
    with pytest.raises(DecodeError, match="invalid Ready"):
        decode(m.Ready, payload)


def test_header_rejects_negative_counts_and_times() -> None:
    for bad in ({"seq": -1}, {"sim_time": -0.1}, {"wall_time": -1.0}):
        with pytest.raises(ValidationError):
            m.Header(**bad)  # type: ignore[arg-type]


def test_fixed_field_names_of_design() -> None:
    # DESIGN.md §3: tools outside the repository read these paths from the logs.
    cmd: dict[str, Any] = json.loads(encode(with_header(EXAMPLES["Command"])))
    assert set(cmd["header"]) >= {"sender", "seq", "sim_time", "wall_time"}
    assert {"term", "round", "assignments"} <= set(cmd)
    assert {"robot", "theta", "beta"} <= set(cmd["assignments"][0])
    truth: dict[str, Any] = json.loads(encode(EXAMPLES["GroundTruth"]))
    assert set(truth["box"]) == {"x", "y", "theta"}
    assert {"id", "x", "y", "theta"} <= set(truth["robots"][0])
    assert truth["goal"]["theta"] is None


# --- topics ----------------------------------------------------------------------------------


def test_every_message_type_has_exactly_one_topic() -> None:
    carried = [topic.model for topic in t.ALL_TOPICS]
    assert sorted(model.__name__ for model in carried) == sorted(m.MESSAGE_TYPES)


def test_topic_keys_are_distinct_and_map_back() -> None:
    for topic in t.ALL_TOPICS:
        key = topic.key(RUN, "robot-1" if topic.per_agent else None)
        assert key.startswith(f"boxpush/{RUN}/")
        assert t.topic_for_key(RUN, key) is topic
    assert len({topic.suffix for topic in t.ALL_TOPICS}) == len(t.ALL_TOPICS)


def test_per_agent_topic_key_pattern_and_id() -> None:
    assert t.SENSE.per_agent and not t.COMMAND.per_agent
    assert t.SENSE.key(RUN, "robot-2") == f"boxpush/{RUN}/robot/robot-2/sense"
    assert t.SENSE.pattern(RUN) == f"boxpush/{RUN}/robot/*/sense"
    assert t.SENSE.id_of(RUN, f"boxpush/{RUN}/robot/robot-2/sense") == "robot-2"
    assert t.SENSE.id_of(RUN, f"boxpush/{RUN}/robot/robot-2/drive") is None
    assert t.SENSE.id_of("other", f"boxpush/{RUN}/robot/robot-2/sense") is None
    assert t.COMMAND.id_of(RUN, t.COMMAND.key(RUN)) is None


def test_topic_key_checks_the_id() -> None:
    with pytest.raises(ValueError, match="needs an id"):
        t.SENSE.key(RUN)
    with pytest.raises(ValueError, match="takes no id"):
        t.COMMAND.key(RUN, "robot-1")


def test_topic_for_key_rejects_foreign_keys() -> None:
    assert t.topic_for_key(RUN, f"boxpush/{RUN}/nothing/here") is None
    assert t.topic_for_key(RUN, t.COMMAND.key("other-run")) is None
    assert t.topic_for_key(RUN, f"boxpush/{RUN}/robot/a/b/sense") is None


def test_alive_key() -> None:
    assert t.alive_key(RUN, "robot-1") == f"boxpush/{RUN}/alive/robot-1"


@pytest.mark.parametrize("run", ["default", "a", "Run_2.b-c", "9" * 64])
def test_valid_run_names(run: str) -> None:
    assert t.validate_run_name(run) == run
    assert t.run_prefix(run) == f"boxpush/{run}"


@pytest.mark.parametrize(
    "run", ["", "a/b", "a*", "**", "$x", "with space", "-lead", ".hidden", "x" * 65, "é"]
)
def test_invalid_run_names(run: str) -> None:
    with pytest.raises(ValueError, match="run name"):
        t.validate_run_name(run)
    with pytest.raises(ValueError, match="run name"):
        t.COMMAND.key(run)


# --- module surface --------------------------------------------------------------------------


def protocol_modules() -> list[str]:
    """Every module of the ``protocol`` package (those added later are checked too)."""
    # Listed from the package's own folder, not ``protocol.__path__``: with ``tests/`` on
    # sys.path (conftest) ``tests/protocol`` can shadow the package as a namespace portion.
    folder = Path(m.__file__).parent
    return sorted(f"protocol.{info.name}" for info in pkgutil.iter_modules([str(folder)]))


@pytest.mark.parametrize("name", protocol_modules())
def test_all_resolves(name: str) -> None:
    module = importlib.import_module(name)
    exported = getattr(module, "__all__", None)
    assert exported, f"{name} has no __all__"
    assert len(set(exported)) == len(exported)
    missing = [symbol for symbol in exported if not hasattr(module, symbol)]
    assert not missing, f"{name}.__all__ names what it lacks: {missing}"
