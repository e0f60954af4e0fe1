"""Bad payloads for every topic of a run, as a plain zenoh client would publish them.

Eight kinds, cycled: malformed bytes, truncated JSON, another model's message (wrong types), and
schema-valid messages that lie: a spoofed sender, an absurd sim clock, huge numbers (a term of
10⁷, poses a billion units away), a wall clock a week ahead, and a stale term (term 0, older than
every term: the schema refuses it, so it is counted invalid; a term older than the current one
but valid is the guard's to refuse, tested in tests/protocol/bus/test_guard.py). On topics
without a term, and on ``Experience`` (never refused as stale), "stale" is a spoofed sender.
None is a perfect impersonation (the real sender's name, a current term and a plausible clock):
that no receiver can tell from the real thing, so every payload here must be refused or fail
validation, and be counted.
"""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from typing import Any

from protocol import messages as m
from protocol import topics as t
from protocol.codec import encode
from tests.protocol.examples import EXAMPLES

__all__ = ["KINDS", "hostile_payloads", "keys_of"]

ROBOTS = ("robot-1", "robot-2", "robot-3")
AGENTS = ("world", "vision", "learner", "recorder", *ROBOTS)
KINDS = ("bytes", "json", "wrong-type", "spoofed", "clock", "huge", "future", "stale")
_OWNER = {"world/truth": "world", "world/camera": "world", "robot/{id}/sense": "world",
          "world/goal": "world", "vision/state": "vision", "learner/advice": "learner",
          "learner/knowledge": "learner"}


def keys_of(run: str, topic: t.Topic[Any]) -> list[tuple[str, str | None]]:
    """Every concrete key of ``topic`` in a run of three robots, with its id."""
    if not topic.per_agent:
        return [(topic.key(run), None)]
    ids = AGENTS if topic is t.HEARTBEAT else ROBOTS
    return [(topic.key(run, i), i) for i in ids]


def _owner(topic: t.Topic[Any], key_id: str | None) -> str:
    """The name a liar would pretend to be (the topic's owner, or the key's robot)."""
    return _OWNER.get(topic.suffix) or key_id or "robot-1"


def _with(msg: m.Message, **header: Any) -> bytes:
    base = {"sender": "robot-1", "seq": 1, "sim_time": 0.0, "wall_time": time.time()}
    return encode(msg.model_copy(update={"header": m.Header(**{**base, **header})}))


def _huge(value: Any, key: str = "") -> Any:
    """Every number a billion (ints ten million) and every robot named ``robot-9``, header
    aside; the result may no longer validate, which is also a refusal the bus counts."""
    if isinstance(value, dict):
        return {k: v if k == "header" else _huge(v, k) for k, v in value.items()}
    if isinstance(value, list):
        return [_huge(v, key) for v in value]
    if isinstance(value, bool) or value is None:
        return value
    if isinstance(value, int):
        return 10**7
    if isinstance(value, float):
        return 1.0e9
    return "robot-9" if key in ("robot", "agent", "leader") else value


def _payload(kind: str, topic: t.Topic[Any], key_id: str | None, n: int) -> bytes:
    example = EXAMPLES[topic.model.__name__]
    owner = _owner(topic, key_id)
    if kind == "bytes":
        return bytes([0xFF, 0x00, n % 256]) * 3
    if kind == "json":
        return b'{"header": {"sender": "' + owner.encode() + b'", "seq": '
    if kind == "wrong-type":
        other = EXAMPLES["Sense" if topic.model is not m.Sense else "Drive"]
        return _with(other, sender=owner, seq=n)
    if kind == "stale" and "term" in type(example).model_fields and topic is not t.EXPERIENCE:
        return _with(example.model_copy(update={"term": 0}), sender=owner, seq=n)
    if kind in ("spoofed", "stale"):
        return _with(example, sender="mallory", seq=n)
    if kind == "clock":
        return _with(example, sender=owner, seq=n, sim_time=1.0e9 + n)
    if kind == "future":
        return _with(example, sender=owner, seq=n, wall_time=time.time() + 7 * 86400.0)
    data = json.loads(_with(example, sender=owner, seq=n))
    return json.dumps(_huge(data)).encode()


def hostile_payloads(run: str, per_topic: int) -> Iterator[tuple[str, bytes]]:
    """``per_topic`` bad payloads on every topic (spread over its keys), interleaved across
    topics so that no subscription gets one topic's whole flood in a single burst."""
    streams = [(topic, keys_of(run, topic)) for topic in t.ALL_TOPICS]
    for n in range(per_topic):
        kind = KINDS[n % len(KINDS)]
        for topic, keys in streams:
            key, key_id = keys[n % len(keys)]
            yield key, _payload(kind, topic, key_id, n + 1)
