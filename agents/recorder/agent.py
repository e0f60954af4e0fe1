"""The recorder agent: every message of the run, into one MCAP file.

It subscribes raw to ``boxpush/<run>/**`` (no decoding on the bus: it must keep what is invalid
too) and hands each burst of samples to :class:`~protocol.log.TrafficWriter`, which stamps each
with the time it is written as its log time. ``run`` is the flush clock: every
:data:`FLUSH_PERIOD_S` it closes the open chunk, so the file on disk is never more than that behind
and a SIGKILL loses at most that much. ``teardown`` (SIGTERM, SIGINT, failure) first stops the
subscription, then finishes the file: the ``boxpush.summary`` metadata, the index, the footer.

A restarted recorder never writes over an earlier file of its run: it writes the next part of
the split set (``R.mcap``, then ``R.1.mcap``…, :func:`protocol.log.sets.next_part`), so what an
earlier recorder wrote stays, and the tools read the parts as one log with the restart as a gap.

Options: ``--out`` (default ``runs/<run>.mcap``, the set's first part), ``--scenario`` and
``--seed`` (recorded in the ``boxpush`` metadata), ``--param inbox=N`` (samples the
subscription buffers before it drops the oldest; drops are counted in heartbeats and in the
summary).

Each ``KnowledgeSnapshot`` (the learner's knowledge base at start and at end) is recorded on its
channel like any message and also stored as an MCAP attachment ``knowledge/<sender>/<phase>.json``
holding the knowledge base's JSON, so a replay can start a learner where the run's started.
Each ``GroundTruth`` also becomes a Foxglove ``SceneUpdate`` on the derived channel ``/scene``
(arena, obstacles, box, robots with the latest ``Leader`` marked, goal).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
from pathlib import Path

from agents.recorder.metadata import run_metadata
from agents.runtime.agent import Agent, AgentOptions, default_log
from agents.runtime.periodic import every
from protocol.bus.bus import Subscription
from protocol.codec import DecodeError, decode
from protocol.log import TrafficWriter
from protocol.log.format import wall_time_ns
from protocol.log.scene import SCENE_SCHEMA, SCENE_SCHEMA_NAME, SCENE_TOPIC, Arena, scene_update
from protocol.log.sets import next_part
from protocol.messages import GroundTruth, KnowledgeSnapshot, Leader
from protocol.topics import GROUND_TRUTH, KNOWLEDGE, LEADER
from world.scenario import Scenario, load_scenario

log = logging.getLogger(__name__)

__all__ = ["DEFAULT_INBOX", "FLUSH_PERIOD_S", "Recorder"]

#: How often the open chunk is closed and written (at most this much is lost to a SIGKILL).
FLUSH_PERIOD_S = 0.5
#: At shutdown the recorder goes on recording until nothing has arrived for this long: the
#: supervisor stops it last, and what the others said last may still be on its way (behind a
#: backlog, after the recorder was frozen) ...
DRAIN_QUIET_S = 0.25
#: ... but for no longer than this (the supervisor's grace before SIGKILL is 5 s).
DRAIN_MAX_S = 2.0
#: Samples buffered between zenoh's thread and the loop; a recorder would rather hold a burst
#: than drop it, so far more than the bus default.
DEFAULT_INBOX = 65536


class Recorder(Agent):
    """Records all traffic of its run; see the module docstring."""

    kind = "recorder"

    def __init__(self, options: AgentOptions) -> None:
        super().__init__(options)
        #: The set's first part; :attr:`path` is the part this recorder writes.
        self.out = options.out or default_log(options.run)
        self.path = self.out
        self._inbox = int(options.params.get("inbox", DEFAULT_INBOX))
        self._writer: TrafficWriter | None = None
        self._subscription: Subscription | None = None
        self._knowledge_key = KNOWLEDGE.key(options.run)
        self._truth_key, self._leader_key = GROUND_TRUTH.key(options.run), LEADER.key(options.run)
        self._arena = _arena(options.scenario)
        self._leader: str | None = None

    @property
    def writer(self) -> TrafficWriter:
        """The log being written (exists from ``setup`` on)."""
        if self._writer is None:
            raise RuntimeError("the recorder has not started")
        return self._writer

    async def setup(self) -> None:
        """Open the file, write the run's metadata, subscribe to everything of the run."""
        self.out.parent.mkdir(parents=True, exist_ok=True)
        self.path = next_part(self.out)
        metadata = await asyncio.to_thread(run_metadata, self.options)  # runs git: off the loop
        self._writer = TrafficWriter(self.path, self.options.run, metadata=metadata,
                                     library=f"boxpush-recorder/{metadata['version']}")
        self._subscription = self.bus.subscribe_raw_batches("**", self._ingest,
                                                            capacity=self._inbox)

    def _ingest(self, samples: list[tuple[str, bytes]]) -> None:
        self.writer.write_many(samples)  # log time: the wall clock as each sample is written
        for key, payload in samples:
            if key == self._truth_key:
                self._scene(payload)
            elif key == self._leader_key:
                with contextlib.suppress(DecodeError):
                    self._leader = decode(Leader, payload).leader
            elif key == self._knowledge_key:  # rare: twice per learner process
                self._attach_knowledge(payload)

    def _scene(self, payload: bytes) -> None:
        """The Foxglove scene of one GroundTruth, on the derived ``/scene`` channel."""
        try:
            truth = decode(GroundTruth, payload)
        except DecodeError:
            return  # recorded and counted invalid on its own channel
        now = time.time_ns()
        stamp = wall_time_ns(truth.header.wall_time, now)
        self.writer.write_derived(SCENE_TOPIC, (SCENE_SCHEMA_NAME, SCENE_SCHEMA), self._truth_key,
                                  scene_update(truth, self._arena, self._leader, stamp),
                                  now, stamp)

    def _attach_knowledge(self, payload: bytes) -> None:
        try:
            snapshot = decode(KnowledgeSnapshot, payload)
        except DecodeError:
            return  # recorded (and counted invalid) on its channel; nothing to attach
        name = f"knowledge/{snapshot.header.sender or 'unknown'}/{snapshot.phase}.json"
        self.writer.attach(name, snapshot.knowledge.encode())

    async def run(self) -> None:
        """Close the open chunk every :data:`FLUSH_PERIOD_S` until asked to stop."""
        await every(FLUSH_PERIOD_S, self.writer.flush, self.stopping)  # teardown writes the rest

    async def teardown(self) -> None:
        """Hear the last words, stop listening, then finish the file (summary, index, footer).
        Idempotent."""
        if self._subscription is not None:
            await self._drain()
            self._subscription.close()
        if self._writer is not None and not self._writer.finished:
            self._writer.finish({"dropped": str(self._dropped()),
                                 "finished_wall_time": f"{time.time():.6f}"})

    def heartbeat_info(self) -> dict[str, str | int | float | bool | None]:
        """Counts for the status line and for tests: recorded, valid, invalid, written…"""
        if self._writer is None:
            return {"out": str(self.path)}
        stats = self._writer.statistics()
        return {
            "out": str(self.path), "messages": stats.messages, "valid": stats.valid,
            "invalid": stats.invalid, "channels": len(stats.channels),
            "written": stats.written_messages, "chunks": stats.written_chunks,
            "bytes": stats.written_bytes, "dropped": self._dropped(),
            "overflow": stats.overflow,
        }

    async def _drain(self) -> None:
        """Record until the traffic has been quiet for :data:`DRAIN_QUIET_S` (at most
        :data:`DRAIN_MAX_S`)."""
        began = last_change = time.monotonic()
        seen = self._received()
        while time.monotonic() - last_change < DRAIN_QUIET_S:
            if time.monotonic() - began >= DRAIN_MAX_S:
                return
            # A poll: nothing announces that the others have said everything.
            await asyncio.sleep(DRAIN_QUIET_S / 5)
            if (now := self._received()) != seen:
                seen, last_change = now, time.monotonic()

    def _received(self) -> int:
        """Samples the subscription has received so far."""
        if self._subscription is None:
            return 0
        counters = self.bus.statistics().topics.get(self._subscription.keyexpr)
        return counters.received if counters is not None else 0

    def _dropped(self) -> int:
        """Samples the subscription's inbox dropped because the loop fell behind."""
        if self._subscription is None:
            return 0
        counters = self.bus.statistics().topics.get(self._subscription.keyexpr)
        return counters.dropped if counters is not None else 0


def _arena(path: Path | None) -> Arena:
    """The scene's static parts from the scenario (defaults when there is none or it cannot be
    read: the log matters more than its picture)."""
    try:
        s = load_scenario(path) if path else Scenario()
    except (OSError, ValueError) as exc:
        log.warning("scene without the scenario's arena: %s", exc)
        s = Scenario()
    return Arena(size=(s.world.size[0], s.world.size[1]), box_size=(s.box.size[0], s.box.size[1]),
                 robot_radius=s.robots.radius,
                 obstacles=tuple((o.center[0], o.center[1], o.size[0], o.size[1])
                                 for o in s.obstacles))
