"""Topics: each message model bound to its key expression under ``boxpush/<run>/``.

A topic's key may hold one ``{id}`` placeholder for per-agent streams
(``robot/{id}/sense``). :meth:`Topic.key` fills it; :meth:`Topic.pattern` puts ``*`` there so a
subscriber hears every agent's stream; :func:`topic_for_key` maps a concrete key back to its
topic (the recorder and the replay tools need that to pick a schema), :func:`topic_of` a model to
its topic. :data:`ALL_TOPICS` is the one table of models and keys; :data:`MESSAGE_TYPES` (schema
name to model) is derived from it.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from functools import lru_cache
from typing import Generic, TypeVar

from protocol import messages as m

__all__ = [
    "ADVICE",
    "AGENT_PARAMS",
    "ALIVE",
    "ALL_TOPICS",
    "BEGIN",
    "BLOCKED",
    "BOX_FOUND",
    "CAMERA",
    "COMMAND",
    "DONE",
    "DRIVE",
    "EXPERIENCE",
    "GOAL",
    "GROUND_TRUTH",
    "HEARTBEAT",
    "KNOWLEDGE",
    "LEADER",
    "MESSAGE_TYPES",
    "PREFIX",
    "PUSH",
    "READY",
    "SENSE",
    "STRATEGY_REQUEST",
    "WORLD_STATE",
    "Topic",
    "alive_key",
    "run_prefix",
    "topic_for_key",
    "topic_of",
    "validate_run_name",
]

M = TypeVar("M", bound=m.Message)

PREFIX = "boxpush"
#: Liveliness tokens live here: ``boxpush/<run>/alive/<agent-id>``.
ALIVE = "alive"
_RUN_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")
#: An agent id fills one key chunk: no '/', no wildcard.
_ID = re.compile(r"^[A-Za-z0-9_.-]+$")


def validate_run_name(run: str) -> str:
    """Return ``run`` if it is a usable key chunk, else raise ValueError naming the problem."""
    if not _RUN_NAME.match(run):
        raise ValueError(
            f"run name {run!r} must be 1-64 characters of letters, digits, '_', '.', '-' "
            "and start with a letter or digit (it becomes a zenoh key chunk)"
        )
    return run


def run_prefix(run: str) -> str:
    """The key prefix of every key of ``run``."""
    return f"{PREFIX}/{validate_run_name(run)}"


def alive_key(run: str, agent: str) -> str:
    """The liveliness token key of ``agent`` in ``run``."""
    return f"{run_prefix(run)}/{ALIVE}/{agent}"


@dataclass(frozen=True)
class Topic(Generic[M]):
    """A message type bound to a key expression, relative to the run prefix."""

    suffix: str
    model: type[M]
    #: Latency matters more than throughput (the control loop's request/reply): no batching.
    express: bool = False

    @property
    def per_agent(self) -> bool:
        """True when the key has an ``{id}`` placeholder (one stream per agent)."""
        return "{id}" in self.suffix

    def key(self, run: str, id: str | None = None) -> str:
        """The concrete key of this topic in ``run`` (``id`` fills the placeholder)."""
        if self.per_agent:
            if not id or not _ID.match(id):
                raise ValueError(f"topic {self.suffix!r} needs an id of letters, digits, "
                                 f"'_', '.', '-' (a single key chunk), not {id!r}")
            return f"{run_prefix(run)}/{self.suffix.replace('{id}', id)}"
        if id is not None:
            raise ValueError(f"topic {self.suffix!r} takes no id")
        return f"{run_prefix(run)}/{self.suffix}"

    def pattern(self, run: str) -> str:
        """A key expression that matches every stream of this topic in ``run``."""
        return f"{run_prefix(run)}/{self.suffix.replace('{id}', '*')}"

    def id_of(self, run: str, key: str) -> str | None:
        """The placeholder value of a concrete ``key`` of this topic, or None."""
        rx = _topic_regex(self.pattern(run))
        match = rx.match(key)
        return match.group(1) if match and self.per_agent else None


@lru_cache(maxsize=1024)
def _topic_regex(pattern: str) -> re.Pattern[str]:
    return re.compile("^" + re.escape(pattern).replace(r"\*", "([^/]+)") + "$")


HEARTBEAT = Topic("heartbeat/{id}", m.Heartbeat)
GROUND_TRUTH = Topic("world/truth", m.GroundTruth)
CAMERA = Topic("world/camera", m.CameraFrame)
# The world sends a tick's Senses as one burst (Bus.publish_all): batched, zenoh writes them in one
# frame to the router and the router in one to a container of robots, where express wrote one
# frame per robot. Side by side (benchmarks.world, load 2-4): 24 robots sharing a process
# 8.4-9.2x -> 12.3-12.8x real time; three robot processes unchanged (paired ratios 0.99-1.12).
# A robot's reply is one message and the tick waits for it: express, sent at once.
SENSE = Topic("robot/{id}/sense", m.Sense)
DRIVE = Topic("robot/{id}/drive", m.Drive, express=True)
PUSH = Topic("robot/{id}/push", m.Push, express=True)
GOAL = Topic("world/goal", m.Goal)
WORLD_STATE = Topic("vision/state", m.WorldState)
BOX_FOUND = Topic("team/found", m.BoxFound)
LEADER = Topic("team/leader", m.Leader)
STRATEGY_REQUEST = Topic("learner/request", m.StrategyRequest)
ADVICE = Topic("learner/advice", m.Advice)
COMMAND = Topic("team/command", m.Command)
READY = Topic("team/ready", m.Ready)
BLOCKED = Topic("team/blocked", m.Blocked)
BEGIN = Topic("team/begin", m.Begin)
EXPERIENCE = Topic("learner/experience", m.Experience)
DONE = Topic("team/done", m.Done)
KNOWLEDGE = Topic("learner/knowledge", m.KnowledgeSnapshot)
AGENT_PARAMS = Topic("params/{id}", m.AgentParams)

ALL_TOPICS: tuple[Topic[m.Message], ...] = (
    HEARTBEAT, GROUND_TRUTH, CAMERA, SENSE, DRIVE, PUSH, GOAL, WORLD_STATE, BOX_FOUND, LEADER,
    STRATEGY_REQUEST, ADVICE, COMMAND, READY, BLOCKED, BEGIN, EXPERIENCE, DONE, KNOWLEDGE,
    AGENT_PARAMS,
)  # type: ignore[assignment]

#: Every concrete message model, by its class name (= its MCAP schema name): the models the
#: topics carry, so this table and :data:`ALL_TOPICS` cannot disagree.
MESSAGE_TYPES: dict[str, type[m.Message]] = {topic.model.__name__: topic.model
                                               for topic in ALL_TOPICS}
_BY_MODEL: dict[type[m.Message], Topic[m.Message]] = {topic.model: topic for topic in ALL_TOPICS}


def topic_of(model: type[M]) -> Topic[M]:
    """The one topic that carries ``model`` (KeyError for a model no topic carries)."""
    return _BY_MODEL[model]  # type: ignore[return-value]


def topic_for_key(run: str, key: str) -> Topic[m.Message] | None:
    """The topic whose key expression matches the concrete ``key`` of ``run``, if any."""
    for topic in ALL_TOPICS:
        if _topic_regex(topic.pattern(run)).match(key):
            return topic
    return None
