"""Recording a run's traffic into one MCAP file, following :mod:`protocol.log.format`.

:meth:`TrafficWriter.write_many` is the recorder's hot path: per sample a dict lookup from key to
channel (the first payload of a key pays for ``topic_for_key`` and the channel registration), one
judgement of the payload, one append to the open chunk. Judging is what makes a log trustworthy
(every payload is counted valid or invalid, per channel) and it also yields the header, so the
publish time and sequence number cost nothing extra.

The judge is the key's model itself (``model_validate_json``): whatever the model accepts is
valid, lax-mode JSON (``"seq": 1.0``) included. It is the simplest judge there is, and measured
beside two faster ones (a dict-building rewrite of the model's pydantic-core schema, and msgspec
Structs before it) it still keeps over 20 times the message rate the heaviest shipped scenario
can reach on this machine (``benchmarks/README.md``, "Recorder: which judge"); the two were
removed.

A payload the model refuses takes the slow path: it is recorded as it came, counted, and its
header salvaged if it has one.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

from pydantic import ValidationError

from protocol.codec import schema_bytes, schema_name
from protocol.log.format import (
    CAMERA_TOPIC,
    CHUNK_SIZE,
    DERIVED_FROM,
    MESSAGE_ENCODING,
    RUN_METADATA,
    SCHEMA_ENCODING,
    SUMMARY_METADATA,
    payload_problem,
    salvage_stamp,
)
from protocol.log.foxglove import image_message, image_schema
from protocol.log.mcap_writer import McapWriter
from protocol.messages import CameraFrame, Message
from protocol.topics import topic_for_key

__all__ = ["MAX_CHANNELS", "ChannelCounts", "LogStatistics", "TrafficWriter"]

#: Distinct keys recorded at most; payloads on further new keys are dropped and counted as
#: ``overflow`` (MCAP channel ids are uint16, and a flood of random keys must not exhaust them).
MAX_CHANNELS = 4096
_MAX_WALL_S = 2**63 / 1e9


@dataclass(frozen=True)
class ChannelCounts:
    """The verdicts on one key's payloads; ``last_error`` says why the latest invalid one was."""

    valid: int = 0
    invalid: int = 0
    last_error: str | None = None

    @property
    def messages(self) -> int:
        """Every payload recorded on the key."""
        return self.valid + self.invalid


@dataclass(frozen=True)
class LogStatistics:
    """An immutable snapshot of a :class:`TrafficWriter`; ``written_*`` reached the OS."""

    messages: int
    valid: int
    invalid: int
    overflow: int
    written_messages: int
    written_chunks: int
    written_bytes: int
    channels: dict[str, ChannelCounts]


class _Channel:
    """A recorded key: its MCAP channel, its judge, its counts (mutable, hot)."""

    __slots__ = ("camera", "id", "invalid", "key", "last_invalid", "model", "valid", "validate")

    def __init__(self, key: str, channel_id: int, model: type[Message] | None) -> None:
        self.key = key
        self.id = channel_id
        self.model = model
        self.camera = model is CameraFrame  # also written as a Foxglove image
        self.validate: Callable[[bytes], Message] | None = (
            None if model is None else model.model_validate_json)
        self.valid = self.invalid = 0
        #: The latest invalid payload: why it is invalid is worked out only when asked (the
        #: message of a validation error costs more than the validation, and a flood of
        #: garbage must not slow the recorder down).
        self.last_invalid: bytes | None = None

    def counts(self) -> ChannelCounts:
        error = None if self.last_invalid is None else (
            payload_problem(self.model, self.last_invalid) or "invalid")
        return ChannelCounts(self.valid, self.invalid, error)


class TrafficWriter:
    """Writes the traffic of run ``run`` into ``out`` (a path, or a binary stream).

    ``metadata`` becomes the ``boxpush`` metadata record, written first. Call :meth:`flush`
    periodically (it closes the open chunk), and :meth:`finish` once (again is a no-op).
    """

    def __init__(self, out: Path | BinaryIO, run: str, *,
                 metadata: Mapping[str, str] | None = None, chunk_size: int = CHUNK_SIZE,
                 library: str = "boxpush") -> None:
        self.run = run
        self._mcap = McapWriter(out, chunk_size=chunk_size, library=library)
        self._add = self._mcap.add_message  # bound once: write() is the hot path
        self._channels: dict[str, _Channel] = {}
        self._schemas: dict[str, int] = {}
        self._image_channels: dict[str, int] = {}  # Foxglove schema name → derived channel
        self._derived: dict[str, int] = {}  # other derived topics → channel
        self._overflow = 0
        if metadata is not None:
            self._mcap.add_metadata(RUN_METADATA, dict(metadata))

    # --- the hot path ----------------------------------------------------------------------

    def write(self, key: str, payload: bytes, log_time: int) -> bool:
        """Record ``payload`` received on ``key`` at ``log_time`` (ns); True when it is valid."""
        return self.write_many(((key, payload),), lambda: log_time) == 1

    def write_many(self, samples: Iterable[tuple[str, bytes]],
                   clock: Callable[[], int] = time.time_ns) -> int:
        """Record ``(key, payload)`` samples in order, each with ``clock()`` (ns) as it is
        written for its log time; returns how many were valid.

        The recorder's hot path (one call per burst the bus delivers): per sample a dict lookup
        from key to channel, one judgement (the model's), one append to the open chunk. The
        clock is read per sample, not once per burst, so log times keep the order of arrival.
        """
        channels, add, valid = self._channels, self._add, 0
        for key, payload in samples:
            log_time = clock()
            channel = channels.get(key) or self._open(key)
            if channel is None:
                self._overflow += 1
                continue
            validate = channel.validate
            if validate is None:
                valid += self._write_schemaless(channel, payload, log_time)
                continue
            try:
                msg = validate(payload)
            except ValidationError:
                self._write_invalid(channel, payload, log_time)
                continue
            channel.valid += 1
            valid += 1
            header = msg.header
            wall = header.wall_time
            # log_format.wall_time_ns's rule, inlined: this line runs for every message.
            publish = int(wall * 1e9) if 0.0 < wall < _MAX_WALL_S else log_time
            add(channel.id, log_time, publish, header.seq, payload)
            if channel.camera:
                self._write_image(channel, msg, payload, publish, log_time)
        return valid

    # --- the slow paths --------------------------------------------------------------------

    def _write_invalid(self, channel: _Channel, payload: bytes, log_time: int) -> bool:
        channel.invalid += 1
        channel.last_invalid = payload
        sequence, publish = salvage_stamp(payload, log_time)
        self._mcap.add_message(channel.id, log_time, publish, sequence, payload)
        return False

    def _write_schemaless(self, channel: _Channel, payload: bytes, log_time: int) -> bool:
        problem = payload_problem(None, payload)
        if problem is not None:
            return self._write_invalid(channel, payload, log_time)
        channel.valid += 1
        sequence, publish = salvage_stamp(payload, log_time)
        self._mcap.add_message(channel.id, log_time, publish, sequence, payload)
        return True

    def _write_image(self, channel: _Channel, frame: Message, payload: bytes, publish: int,
                     log_time: int) -> None:
        """The Foxglove copy of a camera frame, on its derived channel."""
        assert isinstance(frame, CameraFrame)
        name, schema = image_schema(frame)
        image_channel = self._image_channels.get(name)
        if image_channel is None:
            # One derived channel per image schema, all on CAMERA_TOPIC: a run's frames share
            # one encoding, so in practice the topic has a single schema.
            schema_id = self._mcap.register_schema(name, SCHEMA_ENCODING, schema)
            image_channel = self._image_channels[name] = self._mcap.register_channel(
                CAMERA_TOPIC, MESSAGE_ENCODING, schema_id, {DERIVED_FROM: channel.key})
        self._add(image_channel, log_time, publish, frame.header.seq,
                  image_message(frame, publish, payload))

    def _open(self, key: str) -> _Channel | None:
        """Register the channel of a key seen for the first time (None when over the cap)."""
        if len(self._channels) >= MAX_CHANNELS:
            return None
        topic = topic_for_key(self.run, key)
        model = topic.model if topic is not None else None
        schema_id = self._schema(model) if model is not None else 0
        channel_id = self._mcap.register_channel(key, MESSAGE_ENCODING, schema_id)
        channel = self._channels[key] = _Channel(key, channel_id, model)
        return channel

    def _schema(self, model: type[Message]) -> int:
        name = schema_name(model)
        if name not in self._schemas:
            self._schemas[name] = self._mcap.register_schema(name, SCHEMA_ENCODING,
                                                             schema_bytes(model))
        return self._schemas[name]

    def write_derived(self, topic: str, schema: tuple[str, bytes], source: str, payload: bytes,
                      log_time: int, publish_time: int) -> None:
        """Write ``payload`` on a derived channel ``topic`` (for Foxglove: the ``/scene``),
        registered on first use with ``schema`` (name, JSON Schema) and ``DERIVED_FROM``."""
        channel = self._derived.get(topic)
        if channel is None:
            schema_id = self._mcap.register_schema(schema[0], SCHEMA_ENCODING, schema[1])
            channel = self._derived[topic] = self._mcap.register_channel(
                topic, MESSAGE_ENCODING, schema_id, {DERIVED_FROM: source})
        self._add(channel, log_time, publish_time, 0, payload)

    def attach(self, name: str, data: bytes, log_time: int | None = None) -> None:
        """Store a file in the log as an MCAP attachment (e.g. ``knowledge/learner/start.json``)."""
        self._mcap.add_attachment(name, data, time.time_ns() if log_time is None else log_time)

    # --- lifecycle -------------------------------------------------------------------------

    def flush(self) -> None:
        """Close the open chunk so it reaches the file soon (no-op once finished)."""
        if not self._mcap.finished:
            self._mcap.close_chunk()

    def wait_written(self) -> None:
        """Block until everything closed so far is in the file (tests, benchmarks)."""
        self._mcap.wait_written()

    def statistics(self) -> LogStatistics:
        """Counts so far, per key and in total."""
        written = self._mcap.statistics()
        channels = {key: c.counts() for key, c in self._channels.items()}
        return LogStatistics(
            messages=sum(c.messages for c in channels.values()),
            valid=sum(c.valid for c in channels.values()),
            invalid=sum(c.invalid for c in channels.values()),
            overflow=self._overflow, written_messages=written.written_messages,
            written_chunks=written.written_chunks, written_bytes=written.written_bytes,
            channels=channels)

    @property
    def finished(self) -> bool:
        """True once :meth:`finish` ran."""
        return self._mcap.finished

    def finish(self, extra: Mapping[str, str] | None = None) -> None:
        """Write the ``boxpush.summary`` metadata (counts, plus ``extra``), the index and the
        footer, and close the file. Safe to call twice: the second call does nothing."""
        if self._mcap.finished:
            return
        self._mcap.add_metadata(SUMMARY_METADATA, self._summary(extra or {}))
        self._mcap.finish()

    def _summary(self, extra: Mapping[str, str]) -> dict[str, str]:
        stats = self.statistics()
        per_key = {key: {"valid": c.valid, "invalid": c.invalid, "last_error": c.last_error}
                   for key, c in stats.channels.items()}
        return {
            "messages": str(stats.messages), "valid": str(stats.valid),
            "invalid": str(stats.invalid), "overflow": str(stats.overflow),
            "channels": json.dumps(per_key, sort_keys=True), **extra,
        }
