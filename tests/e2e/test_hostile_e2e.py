"""Lying to a live run: a plain zenoh client publishes 10 000 bad payloads on every topic of the
run, from the world's first tick on — malformed bytes and JSON, wrong types, and schema-valid
messages with spoofed senders, absurd clocks, huge numbers, stale terms and clocks a week ahead
(tests/e2e/hostile.py). The team still delivers the box, no agent crashes or restarts, and every
bad payload an agent got is counted as invalid, refused or dropped in its bus statistics (its
heartbeats, read back from the log). The generator's own test proves that no payload is a
perfect impersonation."""

from __future__ import annotations

import asyncio
import threading
import time
from pathlib import Path
from typing import Any

import pytest
import zenoh
from pydantic import ValidationError

from agents.system.episode import EpisodeOptions, run_episode
from protocol import messages as m
from protocol import topics as t
from protocol.bus.guard import Guard
from protocol.bus.transport import TransportConfig, free_loopback_endpoint
from protocol.log.sets import LogSet
from tests.e2e.hostile import AGENTS, ROBOTS, hostile_payloads, keys_of
from world.scenario import load_scenario, resolve
from world.scenarios import find_scenario

PER_TOPIC = 10_000
#: Bad payloads a robot may have been sent but not yet counted (its heartbeats say how many it
#: has): the flood keeps step with the slowest robot instead of piling 200 000 messages into
#: zenoh's queues, where a run that ends first would leave them unread.
WINDOW = 3_000
#: Sim seconds per wall second: a live run at a fixed speed (not --speed max, where the world
#: outruns agents busy refusing), slow enough that the run lasts, even on a slow machine, until
#: every agent has read its share of the 200 000. At 0.5 a loaded CI run ended after 7 850 per
#: topic, once failed rounds stopped costing the team a wall second each (issue 13): seed 2's
#: episode is ~40 s of sim time, 160 s of wall time at 0.25.
SPEED = "0.25"
RUN = "hostile"
SEED = 2
#: What a robot subscribes to (agents/robot/agent.py): its own Sense key and these topics' keys.
ROBOT_TOPICS = (t.WORLD_STATE, t.GOAL, t.BOX_FOUND, t.LEADER, t.COMMAND, t.BEGIN, t.DONE,
                t.READY, t.BLOCKED, t.ADVICE, t.HEARTBEAT)


def robot_keys(robot: str) -> frozenset[str]:
    """The concrete keys of the flood that reach ``robot``'s subscriptions."""
    return frozenset({t.SENSE.key(RUN, robot)} | {key for topic in ROBOT_TOPICS
                                                   for key, _ in keys_of(RUN, topic)})


def counted(info: dict[str, Any]) -> int:
    """What an agent's bus counted as not delivered: invalid, refused or dropped."""
    return int(info["bus_invalid"]) + int(info["bus_refused"]) + int(info["bus_dropped"])


class Flood(threading.Thread):
    """Waits for the world's first tick, then publishes every bad payload, reliable and
    blocking (zenoh never drops one), never more than ``WINDOW`` ahead of what each robot's
    own heartbeats say it has counted."""

    def __init__(self, endpoint: str) -> None:
        super().__init__(daemon=True)
        self.endpoint = endpoint
        self.sent: dict[str, int] = {}
        self.error: BaseException | None = None
        self.episode_over = threading.Event()
        self.finished = threading.Event()
        self._live = threading.Event()
        self._keys = {r: robot_keys(r) for r in ROBOTS}
        self._to = dict.fromkeys(ROBOTS, 0)
        self._counted = dict.fromkeys(ROBOTS, 0)
        self._heard = threading.Condition()

    def run(self) -> None:
        try:
            self._flood()
        except BaseException as exc:  # reported by the test, never swallowed
            self.error = exc
        finally:
            self.finished.set()

    def _on_heartbeat(self, sample: zenoh.Sample) -> None:
        try:
            beat = m.Heartbeat.model_validate_json(sample.payload.to_bytes())
        except ValidationError:
            return  # one of ours
        if beat.agent in self._counted and beat.header.sender == beat.agent \
                and "bus_refused" in beat.info:
            with self._heard:
                self._counted[beat.agent] = max(self._counted[beat.agent], counted(beat.info))
                self._heard.notify_all()

    def _caught_up(self) -> bool:
        """Wait until every robot has counted all but ``WINDOW`` of what it was sent; False
        when the episode ended first."""
        with self._heard:
            while any(self._to[r] - self._counted[r] > WINDOW for r in ROBOTS):
                if self.episode_over.is_set():
                    return False
                self._heard.wait(0.5)
        return True

    def _flood(self) -> None:
        config = TransportConfig(connect=(self.endpoint,)).to_zenoh()
        config.insert_json5("connect/timeout_ms", "-1")  # the router is not up yet: retry
        with zenoh.open(config) as session:
            session.declare_subscriber(t.GROUND_TRUTH.key(RUN), lambda _: self._live.set())
            session.declare_subscriber(t.HEARTBEAT.pattern(RUN), self._on_heartbeat)
            while not self._live.wait(0.5):
                if self.episode_over.is_set():
                    return
            for n, (key, payload) in enumerate(hostile_payloads(RUN, PER_TOPIC)):
                if n % 500 == 0 and not self._caught_up():
                    return  # the episode ended first: the test reports what was not sent
                session.put(key, payload, congestion_control=zenoh.CongestionControl.BLOCK)
                self.sent[key] = self.sent.get(key, 0) + 1
                for robot, keys in self._keys.items():
                    self._to[robot] += key in keys
            # Closing the session at once would lose the puts still queued in it (the last
            # batch): stay connected until the run is over.
            self.episode_over.wait()


def test_payloads_that_lie_are_all_refused_by_a_fresh_guard() -> None:
    """The generator itself: no payload is a perfect impersonation (the live test relies on it).
    The guard has heard term 1 begin, as in a live run once a leader is elected."""
    guard = Guard(ROBOTS)
    leader = m.Leader(term=1, leader="robot-2").model_copy(update={"header": m.Header(
        sender="robot-2", seq=1, sim_time=20.0, wall_time=time.time())})
    assert guard.refuse(t.LEADER.suffix, t.LEADER.key(RUN), None, leader) is None
    by_key = {key: topic for topic in t.ALL_TOPICS for key, _ in keys_of(RUN, topic)}
    for key, payload in hostile_payloads(RUN, 8 * 3):
        topic = by_key[key]
        try:
            msg = topic.model.model_validate_json(payload)
        except ValidationError:
            continue
        key_id = topic.id_of(RUN, key)
        assert guard.refuse(topic.suffix, key, key_id, msg) is not None, (key, payload[:200])


def _last_heartbeats(log: Path) -> dict[str, m.Heartbeat]:
    """Each agent's own last heartbeat (the flood's forged ones carry no bus counters)."""
    last: dict[str, m.Heartbeat] = {}
    for logged in LogSet(log).messages(topics=None):
        if logged.schema_name != "Heartbeat":
            continue
        try:
            beat = m.Heartbeat.model_validate_json(logged.data)
        except ValidationError:
            continue
        if beat.agent == beat.header.sender and "bus_refused" in beat.info:
            last[beat.agent] = beat
    return last


@pytest.mark.timeout(900)
def test_a_flood_of_lies_during_a_live_run_changes_nothing(tmp_path: Path) -> None:
    endpoint = free_loopback_endpoint()
    scenario = find_scenario("paper")
    resolved = resolve(load_scenario(scenario).model_copy(update={"seed": SEED}))
    out = tmp_path / "hostile.mcap"
    options = EpisodeOptions(scenario_path=scenario, resolved=resolved, seed=SEED, speed=SPEED,
                             run=RUN, endpoint=endpoint, out=out, json_output=True)
    flood = Flood(endpoint)
    flood.start()
    try:
        code, summary = asyncio.run(run_episode(options, asyncio.Event()))
    finally:
        flood.episode_over.set()
    assert flood.finished.wait(60), "the flood did not stop with the episode"
    assert flood.error is None, flood.error
    # The flood ran to the end while the team worked: every topic got its 10 000.
    per_topic = {topic.suffix: sum(n for key, n in flood.sent.items()
                                   if key in {k for k, _ in keys_of(RUN, topic)})
                 for topic in t.ALL_TOPICS}
    assert all(n == PER_TOPIC for n in per_topic.values()), per_topic
    assert code == 0 and summary["success"], {k: summary[k] for k in (
        "reason", "rounds", "leaders", "terms", "time_to_find", "restarts")}
    assert all(n == 0 for n in summary["restarts"].values()), summary["restarts"]

    beats = _last_heartbeats(out)
    assert set(AGENTS) <= set(beats), sorted(beats)
    for agent in ("world", "vision", "learner", *ROBOTS):
        info: dict[str, Any] = beats[agent].info
        assert int(info["bus_refused"]) > 0 and int(info["bus_invalid"]) > 0, (agent, info)
    # Every bad payload a robot got is counted (drops included: a full inbox drops the oldest,
    # bad or good), and so none of them reached its handlers unseen.
    for robot in ROBOTS:
        keys = robot_keys(robot)
        got = sum(n for key, n in flood.sent.items() if key in keys)
        assert counted(beats[robot].info) >= got, (robot, got, beats[robot].info)
