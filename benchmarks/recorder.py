"""The recorder's write path against a raw ``mcap`` Writer, on the same payloads, side by side.

    .venv/bin/python benchmarks/recorder.py [--messages 200000] [--reps 5] [--camera-every 0]

Cases, each writing a real file in a temporary directory and finishing it (summary included):

* ``(a) mcap Writer``: ``mcap.writer.Writer`` with the recorder's chunking (256 KiB) and
  compression (zstd), one channel per key looked up in a dict, log time = ``time.time_ns()``;
  no validation. The baseline.
* ``(b) recorder ingest``: :meth:`protocol.log.TrafficWriter.write` with ``time.time_ns()``,
  exactly what the recorder's subscription handler does: key → channel lookup, pydantic
  validation, publish time and sequence from the validated header, append to the open chunk
  (compressed and written by the writer's background thread), the Foxglove camera copy.
* ``(v) validation alone`` and ``(w) McapWriter alone`` (no validation): where (b)'s time goes.

The traffic imitates a run of three robots: per world tick three ``Sense``, three ``Drive``, one
``GroundTruth`` and one ``WorldState``, a ``Heartbeat`` of each of seven agents every ten ticks,
and with ``--camera-every K`` a 200x200 ``CameraFrame`` every K ticks. Payloads are encoded
before the clock starts. Cases alternate within every repetition (this machine is shared, its
load drifts); the table shows the median rate and the median of the per-repetition ratios b/a.
"""

from __future__ import annotations

import argparse
import io
import json
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from mcap.writer import CompressionType, Writer

from protocol import messages as m
from protocol import topics as t
from protocol.codec import encode, schema_bytes
from protocol.log import CHUNK_SIZE, TrafficWriter
from protocol.mcap_writer import McapWriter

RUN = "bench"
ROBOTS = ("robot-1", "robot-2", "robot-3")
AGENTS = ("world", "vision", "learner", "recorder", *ROBOTS)
Traffic = list[tuple[str, bytes, type[m.Message]]]


def _header(sender: str, seq: int, tick: int) -> m.Header:
    return m.Header(sender=sender, seq=seq, sim_time=tick / 60.0, wall_time=time.time())


def _camera_frame(seq: int, tick: int) -> m.CameraFrame:
    side = 200
    pixels = bytearray(side * side * 3)
    for row in range(60, 100):  # a "box" in the red channel; the rest stays black, as in a run
        start = (row * side + 40 + tick % 50) * 3
        pixels[start:start + 90:3] = b"\xff" * 30
    return m.CameraFrame(header=_header("world", seq, tick), frame=tick, width=side, height=side,
                         scale=0.5, data=bytes(pixels))


def _tick(tick: int, seq: int, camera_every: int) -> list[tuple[str, m.Message]]:
    pose = m.Pose(x=100.0 + tick * 0.01, y=200.0, theta=0.1)
    robots = [m.RobotPose(id=r, x=50.0 * i, y=60.0, theta=0.0) for i, r in enumerate(ROBOTS)]
    out: list[tuple[str, m.Message]] = []
    for robot in ROBOTS:
        out.append((t.SENSE.key(RUN, robot), m.Sense(
            header=_header("world", seq, tick), robot=robot, tick=tick, odometry=pose,
            robots=[m.SensedRobot(id="robot-2", x=3.0, y=4.0)], walls={"north": 12.5})))
        out.append((t.DRIVE.key(RUN, robot), m.Drive(
            header=_header(robot, seq, tick), robot=robot, tick=tick, vx=1.5, vy=-0.5)))
    out.append((t.GROUND_TRUTH.key(RUN), m.GroundTruth(
        header=_header("world", seq, tick), tick=tick, box=pose, robots=robots,
        goal=m.GoalPose(x=340.0, y=60.0))))
    out.append((t.WORLD_STATE.key(RUN), m.WorldState(
        header=_header("vision", seq, tick), frame=tick, box=pose, robots=robots)))
    if tick % 10 == 0:
        out += [(t.HEARTBEAT.key(RUN, a), m.Heartbeat(
            header=_header(a, seq, tick), agent=a, kind=a.split("-")[0],
            info={"messages": tick, "state": "ok"})) for a in AGENTS]
    if camera_every and tick % camera_every == 0:
        out.append((t.CAMERA.key(RUN), _camera_frame(seq, tick)))
    return out


def traffic(n: int, camera_every: int) -> Traffic:
    """``n`` encoded payloads of a three-robot run, in publication order."""
    out: Traffic = []
    tick = 0
    while len(out) < n:
        tick += 1
        out += [(key, encode(msg), type(msg)) for key, msg in _tick(tick, tick, camera_every)]
    return out[:n]


def raw_mcap(payloads: Traffic, path: Path) -> None:
    """(a) the baseline: the mcap library's Writer, same chunking and compression."""
    with path.open("wb") as f:
        writer = Writer(f, chunk_size=CHUNK_SIZE, compression=CompressionType.ZSTD)
        writer.start()
        channels: dict[str, int] = {}
        schemas: dict[str, int] = {}
        for key, payload, model in payloads:
            channel = channels.get(key)
            if channel is None:
                name = model.__name__
                if name not in schemas:
                    schemas[name] = writer.register_schema(name, "jsonschema",
                                                           schema_bytes(model))
                channel = channels[key] = writer.register_channel(key, "json", schemas[name])
            now = time.time_ns()
            writer.add_message(channel, now, payload, now, 0)
        writer.finish()


def recorder_ingest(payloads: Traffic, path: Path) -> None:
    """(b) what the recorder runs for every sample it receives."""
    writer = TrafficWriter(path, RUN)
    for key, payload, _model in payloads:
        writer.write(key, payload, time.time_ns())
    writer.finish()


def validation_alone(payloads: Traffic, path: Path) -> None:
    """(v) pydantic validation of every payload, nothing written."""
    for _key, payload, model in payloads:
        model.__pydantic_validator__.validate_json(payload)


def writer_alone(payloads: Traffic, path: Path) -> None:
    """(w) the recorder's McapWriter without validation."""
    writer = McapWriter(path)
    channels: dict[str, int] = {}
    for key, payload, _model in payloads:
        channel = channels.get(key)
        if channel is None:
            channel = channels[key] = writer.register_channel(key, "json", 0)
        now = time.time_ns()
        writer.add_message(channel, now, now, 0, payload)
    writer.finish()


CASES: dict[str, Callable[[Traffic, Path], None]] = {
    "(a) mcap Writer": raw_mcap,
    "(b) recorder ingest": recorder_ingest,
    "(v) validation alone": validation_alone,
    "(w) McapWriter alone": writer_alone,
}


def rate(case: Callable[[Traffic, Path], None], payloads: Traffic, folder: Path) -> float:
    """Messages per second of one run of ``case``."""
    path = folder / "out.mcap"
    start = time.perf_counter()
    case(payloads, path)
    elapsed = time.perf_counter() - start
    path.unlink(missing_ok=True)
    return len(payloads) / elapsed


def measure(payloads: Traffic, reps: int) -> dict[str, list[float]]:
    """Rates of every case, ``reps`` times, cases alternating."""
    rates: dict[str, list[float]] = {name: [] for name in CASES}
    with tempfile.TemporaryDirectory() as folder:
        for _ in range(reps):
            for name, case in CASES.items():
                rates[name].append(rate(case, payloads, Path(folder)))
    return rates


def main(argv: list[str] | None = None) -> int:
    """Run the comparison and print the table (or ``--json``)."""
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--messages", type=int, default=200_000)
    p.add_argument("--reps", type=int, default=5)
    p.add_argument("--camera-every", type=int, default=0, help="a CameraFrame every K ticks")
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    payloads = traffic(args.messages, args.camera_every)
    megabytes = sum(len(payload) for _, payload, _ in payloads) / 1e6
    rates = measure(payloads, args.reps)
    ratios = [b / a for a, b in zip(rates["(a) mcap Writer"], rates["(b) recorder ingest"],
                                    strict=True)]
    result = {
        "messages": len(payloads), "megabytes": round(megabytes, 1), "reps": args.reps,
        "camera_every": args.camera_every,
        "msgs_per_s": {name: round(statistics.median(r)) for name, r in rates.items()},
        "ratio_b_over_a": round(statistics.median(ratios), 3),
        "ratios": [round(r, 3) for r in ratios],
    }
    out = io.StringIO()
    if args.json:
        json.dump(result, out)
    else:
        out.write(f"{len(payloads)} messages, {megabytes:.1f} MB, median of {args.reps}\n")
        for name, value in result["msgs_per_s"].items():  # type: ignore[attr-defined]
            out.write(f"  {name:<24} {value:>10,} msgs/s\n")
        out.write(f"  ratio (b)/(a)            {result['ratio_b_over_a']:>10}  "
                  f"(target >= 0.8; per rep {result['ratios']})")
    print(out.getvalue())
    return 0


if __name__ == "__main__":
    sys.exit(main())
