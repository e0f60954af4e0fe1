"""The recorder: its write path against a raw ``mcap`` Writer, its judges side by side, and its
headroom over the heaviest shipped scenario, in one run.

    python -m benchmarks.recorder [--messages 200000] [--reps 7] [--camera-every K ...]
                                  [--camera-encoding png|rgb8] [--scenarios NAME ...]
                                  [--logs F.mcap ... | --bar RATE] [--factor 20]
                                  [--live-seconds 5] [--json]

First the shipped scenarios run (:mod:`benchmarks.scenario_rates`: ``boxpush run NAME --speed
max``; ``--logs`` reads existing logs instead). The bar is the highest of their peak rates over
one second and of their CPU bounds (the cores over the CPU time per message: the rate a run could
reach with the machine to itself); the recorder must hold ``--factor`` times the bar. Then the
in-process cases, each writing a real file in a temporary directory and finishing it (summary
included). All take the payloads in bursts of :data:`BURST`, as the bus delivers them to the
recorder, and stamp each message with ``time.time_ns()`` as its log time:

* ``(a) mcap Writer``: ``mcap.writer.Writer`` with the recorder's chunking (256 KiB) and
  compression (zstd), one channel per key looked up in a dict; no validation. The baseline.
* ``(b) recorder ingest``: :meth:`protocol.log.TrafficWriter.write_many` of every burst,
  exactly what the recorder's subscription handler does: key → channel lookup, the payload judged
  by its model (``model_validate_json``), publish time and sequence from the judged header, append
  to the open chunk (compressed and written by the writer's background thread), the Foxglove
  camera copy.
* ``(m) model validation`` and ``(w) McapWriter alone`` (no validation): where (b)'s time goes.

(Until the judge was chosen, (b) judged in two steps, msgspec Structs and then a dict-building
pydantic verdict, and this benchmark ran the writer with each judge side by side: that table is
in ``benchmarks/README.md``, "Recorder: which judge"; the code is in the history.)

Last, a real recorder process is fed the same traffic over a router at ``--factor`` times the
bar for ``--live-seconds`` (:mod:`benchmarks.recorder_live`), and its log says whether
it dropped anything.

The traffic imitates a run of three robots: per world tick three ``Sense``, three ``Drive``, one
``GroundTruth`` and one ``WorldState``, a ``Heartbeat`` of each of seven agents every ten ticks,
and a 200x200 ``CameraFrame`` every ``--camera-every`` K ticks: by default the table is made
twice, without frames (control traffic) and with one every tick (as in a run: the camera runs at
the control rate); ``--camera-encoding``: png, the world's default, or raw rgb8. Payloads are
encoded before the clock starts. Cases alternate within every repetition. The machine is shared
and its load drifts, so the table shows the best run of each case (the least disturbed, as
``timeit`` does), the median, and the CPU-time rate (all threads of the process: (b) compresses
on a second thread, (a) on the caller's), with the ratios (b)/(a) of each, and every ingest
case's rates divided by the bar: its headroom. The CPU-time rates are what to judge by on a loaded
machine: they move by a few percent from run to run, the wall rates by a factor of two or three.
"""

from __future__ import annotations

import argparse
import io
import json
import statistics
import sys
import tempfile
import time
import zlib
from collections.abc import Callable, Iterator
from pathlib import Path

from mcap.writer import CompressionType, Writer

from benchmarks.recorder_live import LiveResult, live_recorder
from benchmarks.scenario_rates import LogRate, bar, heaviest, log_rate, run_scenarios
from protocol import messages as m
from protocol import topics as t
from protocol.codec import encode, schema_bytes
from protocol.log import CHUNK_SIZE, TrafficWriter
from protocol.log.mcap_writer import McapWriter
from world.scenarios import shipped_scenarios

RUN = "bench"
ROBOTS = ("robot-1", "robot-2", "robot-3")
AGENTS = ("world", "vision", "learner", "recorder", *ROBOTS)
Traffic = list[tuple[str, bytes, type[m.Message]]]


def _header(sender: str, seq: int, tick: int) -> m.Header:
    return m.Header(sender=sender, seq=seq, sim_time=tick / 60.0, wall_time=time.time())


def _camera_frame(seq: int, tick: int, encoding: str) -> m.CameraFrame:
    side = 200
    pixels = bytearray(side * side * 3)
    for row in range(60, 100):  # a "box" in the red channel; the rest stays black, as in a run
        start = (row * side + 40 + tick % 50) * 3
        pixels[start:start + 90:3] = b"\xff" * 30
    # The recorder never decodes an image, so a PNG-sized stand-in will do: signature + deflate.
    data = b"\x89PNG\r\n\x1a\n" + zlib.compress(pixels, 6) if encoding == "png" else pixels
    return m.CameraFrame(header=_header("world", seq, tick), frame=tick, width=side, height=side,
                         scale=0.5, encoding="png" if encoding == "png" else "rgb8",
                         data=bytes(data))


def _tick(tick: int, seq: int, camera_every: int, encoding: str
          ) -> list[tuple[str, m.Message]]:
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
        out.append((t.CAMERA.key(RUN), _camera_frame(seq, tick, encoding)))
    return out


def traffic(n: int, camera_every: int, encoding: str = "png") -> Traffic:
    """``n`` encoded payloads of a three-robot run, in publication order."""
    out: Traffic = []
    tick = 0
    while len(out) < n:
        tick += 1
        out += [(key, encode(msg), type(msg))
                for key, msg in _tick(tick, tick, camera_every, encoding)]
    return out[:n]


#: Samples per burst: what reaches the recorder's loop together, in one call.
BURST = 256


def bursts(payloads: Traffic) -> Iterator[Traffic]:
    """``payloads`` in bursts of :data:`BURST`, as the bus delivers them to the recorder."""
    for start in range(0, len(payloads), BURST):
        yield payloads[start:start + BURST]


def raw_mcap(payloads: Traffic, path: Path) -> None:
    """(a) the baseline: the mcap library's Writer, same chunking and compression."""
    with path.open("wb") as f:
        writer = Writer(f, chunk_size=CHUNK_SIZE, compression=CompressionType.ZSTD)
        writer.start()
        channels: dict[str, int] = {}
        schemas: dict[str, int] = {}
        for burst in bursts(payloads):
            for key, payload, model in burst:
                channel = channels.get(key)
                if channel is None:
                    name = model.__name__
                    if name not in schemas:
                        schemas[name] = writer.register_schema(name, "jsonschema",
                                                               schema_bytes(model))
                    channel = channels[key] = writer.register_channel(key, "json",
                                                                      schemas[name])
                now = time.time_ns()
                writer.add_message(channel, now, payload, now, 0)
        writer.finish()  # type: ignore[no-untyped-call]


def recorder_ingest(payloads: Traffic, path: Path) -> None:
    """(b) what the recorder runs for every burst it receives."""
    writer = TrafficWriter(path, RUN)
    for burst in bursts(payloads):
        writer.write_many([(key, payload) for key, payload, _model in burst])
    writer.finish()


def model_validation_alone(payloads: Traffic, path: Path) -> None:
    """(m) ``model_validate_json`` of every payload (builds the frozen models), nothing
    written."""
    for _key, payload, model in payloads:
        model.model_validate_json(payload)


def writer_alone(payloads: Traffic, path: Path) -> None:
    """(w) the recorder's McapWriter without validation."""
    writer = McapWriter(path)
    channels: dict[str, int] = {}
    for burst in bursts(payloads):
        for key, payload, _model in burst:
            channel = channels.get(key)
            if channel is None:
                channel = channels[key] = writer.register_channel(key, "json", 0)
            now = time.time_ns()
            writer.add_message(channel, now, now, 0, payload)
    writer.finish()


CASES: dict[str, Callable[[Traffic, Path], None]] = {
    "(a) mcap Writer": raw_mcap,
    "(b) recorder ingest": recorder_ingest,
    "(m) model validation": model_validation_alone,
    "(w) McapWriter alone": writer_alone,
}


def timed(case: Callable[[Traffic, Path], None], payloads: Traffic, folder: Path
          ) -> tuple[float, float]:
    """(wall seconds, CPU seconds of the whole process, every thread) of one run of ``case``."""
    path = folder / "out.mcap"
    wall, cpu = time.perf_counter(), time.process_time()
    case(payloads, path)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    path.unlink(missing_ok=True)
    return wall, cpu


def measure(payloads: Traffic, reps: int) -> dict[str, list[tuple[float, float]]]:
    """(wall, CPU) seconds of every case, ``reps`` times, cases alternating."""
    times: dict[str, list[tuple[float, float]]] = {name: [] for name in CASES}
    with tempfile.TemporaryDirectory() as folder:
        for _ in range(reps):
            for name, case in CASES.items():
                times[name].append(timed(case, payloads, Path(folder)))
    return times


def summarise(times: dict[str, list[tuple[float, float]]], n: int, peak: float
              ) -> dict[str, object]:
    """Best-of (least disturbed) and median rates, the ratios (b)/(a), and the rates of the
    ingest and of the judge over ``peak`` (the bar, in messages per second)."""
    def rates(name: str, which: int) -> list[float]:
        return [n / t[which] for t in times[name]]

    a, b = "(a) mcap Writer", "(b) recorder ingest"
    judges = [k for k in times if k.startswith(("(b", "(m"))]
    return {
        "wall_msgs_per_s_best": {k: round(max(rates(k, 0))) for k in times},
        "wall_msgs_per_s_median": {k: round(statistics.median(rates(k, 0))) for k in times},
        "cpu_msgs_per_s_best": {k: round(max(rates(k, 1))) for k in times},
        "headroom_wall_best": {k: round(max(rates(k, 0)) / peak, 1) for k in judges},
        "headroom_wall_median": {k: round(statistics.median(rates(k, 0)) / peak, 1)
                                 for k in judges},
        "headroom_cpu_best": {k: round(max(rates(k, 1)) / peak, 1) for k in judges},
        "ratio_wall_best": round(max(rates(b, 0)) / max(rates(a, 0)), 3),
        "ratio_wall_median_of_pairs": round(statistics.median(
            [x / y for x, y in zip(rates(b, 0), rates(a, 0), strict=True)]), 3),
        "ratio_cpu_best": round(max(rates(b, 1)) / max(rates(a, 1)), 3),
    }


def render(result: dict[str, object]) -> str:
    """The table."""
    out = io.StringIO()
    out.write(f"{result['messages']} messages, {result['megabytes']} MB, "
              f"camera every {result['camera_every'] or '-'} ticks "
              f"({result['camera_encoding']}), {result['reps']} reps\n")
    out.write(f"  {'case':<28} {'best msgs/s':>12} {'median':>12} {'best CPU msgs/s':>16}\n")
    best, median, cpu = (result[k] for k in ("wall_msgs_per_s_best", "wall_msgs_per_s_median",
                                               "cpu_msgs_per_s_best"))
    assert isinstance(best, dict) and isinstance(median, dict) and isinstance(cpu, dict)
    for name in CASES:
        out.write(f"  {name:<28} {best[name]:>12,} {median[name]:>12,} {cpu[name]:>16,}\n")
    out.write(f"  ratio (b)/(a): wall best {result['ratio_wall_best']}, wall median of pairs "
              f"{result['ratio_wall_median_of_pairs']}, CPU {result['ratio_cpu_best']}\n")
    out.write(f"  headroom over the bar ({result['peak_per_s']} msgs/s: the heaviest peak or CPU "
              "bound):")
    for what, key in (("best wall rate", "headroom_wall_best"),
                      ("median wall rate", "headroom_wall_median"),
                      ("best CPU rate", "headroom_cpu_best")):
        headroom = result[key]
        assert isinstance(headroom, dict)
        out.write(f"\n    {what} / peak: "
                  + ", ".join(f"{k.split(')')[0]}) {v}x" for k, v in headroom.items()))
    return out.getvalue()


def render_rates(rates: list[LogRate]) -> str:
    """The shipped scenarios' rates, the heaviest marked."""
    top = heaviest(rates)
    return "\n".join(
        f"scenario {r.name:<12} {r.messages:>7} msgs in {r.span_s:>6.1f} s: mean "
        f"{r.mean_per_s:>7.1f}/s, peak {r.peak_per_s:>5}/s in one second, dropped {r.dropped}, "
        f"CPU {r.cpu_s} s: bound {r.cpu_bound_per_s}/s{'  <- heaviest' if r is top else ''}"
        for r in rates)


def render_live(live: LiveResult, factor: float) -> str:
    """Whether the live recorder kept up."""
    holds = (live.dropped == 0 and live.recorded == live.sent
             and live.sent_per_s >= 0.95 * live.target_per_s)
    return (f"live recorder at {factor:g}x the bar: target {live.target_per_s:,}/s, sent "
            f"{live.sent:,} at {live.sent_per_s:,}/s, recorded {live.recorded:,}, dropped "
            f"{live.dropped}, invalid {live.invalid}: {'HOLDS' if holds else 'DOES NOT HOLD'}")


def main(argv: list[str] | None = None) -> int:
    """Run the comparison and print the table (or ``--json``)."""
    p = argparse.ArgumentParser(description=(__doc__ or "").split("\n")[0])
    p.add_argument("--messages", type=int, default=200_000)
    p.add_argument("--reps", type=int, default=7)
    p.add_argument("--camera-every", type=int, action="append",
                   help="a CameraFrame every K ticks (0: none; 1: as in a run, where the camera "
                        "runs at the control rate); repeatable; default: both 0 and 1")
    p.add_argument("--camera-encoding", choices=["png", "rgb8"], default="png",
                   help="the world's camera encoding (png by default, as the world's)")
    p.add_argument("--scenarios", nargs="*", default=None,
                   help="the scenarios whose rates set the bar (default: every shipped one)")
    p.add_argument("--logs", nargs="*", type=Path, default=None,
                   help="read these logs' rates instead of running the scenarios")
    p.add_argument("--factor", type=float, default=20.0,
                   help="the headroom to hold over the heaviest scenario's peak")
    p.add_argument("--live-seconds", type=float, default=5.0,
                   help="how long the live recorder is fed (0: skip it)")
    p.add_argument("--bar", type=float, default=None,
                   help="the rate the bar is (msgs/s), instead of running the scenarios for it "
                        "(run_all's later rounds reuse the first round's)")
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    if args.bar is not None:
        if not args.bar > 0:
            p.error(f"--bar must be a positive rate, not {args.bar}")
        peak = round(args.bar)
    else:
        rates = ([log_rate(path) for path in args.logs] if args.logs
                 else run_scenarios(args.scenarios or list(shipped_scenarios())))
        peak = round(bar(rates))
        print(json.dumps([r.to_dict() for r in rates]) if args.json else render_rates(rates))
    for camera_every in args.camera_every or [0, 1]:
        payloads = traffic(args.messages, camera_every, args.camera_encoding)
        result: dict[str, object] = {
            "messages": len(payloads), "reps": args.reps, "camera_every": camera_every,
            "camera_encoding": args.camera_encoding, "peak_per_s": peak,
            "megabytes": round(sum(len(payload) for _, payload, _ in payloads) / 1e6, 1),
            **summarise(measure(payloads, args.reps), len(payloads), peak),
        }
        print(json.dumps(result) if args.json else render(result))
    if args.live_seconds > 0:
        rate = args.factor * peak
        fed = traffic(round(rate * args.live_seconds), 1, args.camera_encoding)
        live = live_recorder([(key, payload) for key, payload, _ in fed], rate, RUN)
        print(json.dumps(live.to_dict()) if args.json else render_live(live, args.factor))
    return 0


if __name__ == "__main__":
    sys.exit(main())
