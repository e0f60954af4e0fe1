"""Throughput and round trip of the typed bus against raw zenoh-python, side by side.

    .venv/bin/python benchmarks/bus.py [--window 1.0] [--reps 5] [--pings 2000]

One run starts an ``agents.router`` on a free loopback port, then, for every case, a subscriber
process and a publisher process (never the same process: the numbers include the real wire):

* throughput ``(a)`` raw zenoh, bytes counted in the callback; ``(b)`` raw zenoh with the same
  pydantic encode/decode the bus does, no framework (the floor of this stack); ``(c)`` the typed
  ``Bus``, an async handler on the subscriber's loop; ``(r)`` the bus's thread→asyncio bridge
  alone (``subscribe_raw`` with a counting handler, raw zenoh publisher);
* round trip: a ping-pong of ``Sense`` messages between two processes, ``(p)`` raw zenoh bridged
  into asyncio by hand (callback → ``call_soon_threadsafe`` → decode → publish the reply) and
  ``(q)`` the ``Bus`` on both sides.

Publishers use congestion control BLOCK, so nothing is dropped on the wire; the subscriber counts
what reached its handler in ``--reps`` windows of ``--window`` seconds after a warm-up, and the
table shows the median window. Waiting for a window uses sleep: this is a measurement, not a test.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import socket
import statistics
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import zenoh

from protocol.bus import Bus
from protocol.codec import encode
from protocol.messages import Header, Pose, Sense, SensedRobot
from protocol.topics import SENSE
from protocol.transport import TransportConfig, ZenohTransport

RUN = "bench"
DATA_KEY = SENSE.key(RUN, "data")
PING_KEY = SENSE.key(RUN, "ping")
PONG_KEY = SENSE.key(RUN, "pong")
ROOT = Path(__file__).resolve().parents[1]

#: role → (subscriber role, publisher role) of each throughput case, in table order.
CASES: dict[str, tuple[str, str]] = {
    "(a) raw zenoh, bytes": ("sub-bytes", "pub-bytes"),
    "(b) raw zenoh + pydantic": ("sub-pydantic", "pub-pydantic"),
    "(c) Bus typed, async handler": ("sub-bus", "pub-bus"),
    "(r) Bus raw bridge, bytes": ("sub-bridge", "pub-bytes"),
}
PINGS: dict[str, tuple[str, str]] = {
    "(p) raw zenoh → asyncio": ("echo-raw", "ping-raw"),
    "(q) Bus": ("echo-bus", "ping-bus"),
}


def sample_sense() -> Sense:
    """A realistic ``Sense`` (about 300 bytes of JSON), stamped like the world stamps it."""
    return Sense(
        header=Header(sender="world", seq=123456, sim_time=45.678, wall_time=1.7e9 + 0.123456),
        robot="robot-1", tick=12345, odometry=Pose(x=123.456, y=234.567, theta=1.2345),
        vx=1.25, vy=-0.75, box=Pose(x=200.5, y=180.25, theta=0.3),
        robots=[SensedRobot(id="robot-2", x=150.5, y=160.25)], walls={"west": 23.5},
    )


def config(endpoint: str) -> zenoh.Config:
    """A loopback client config, the one agents use."""
    return TransportConfig(connect=(endpoint,)).to_zenoh()


# --- subscriber side: count what reaches the handler ---------------------------------------


class Counter:
    """Messages and bytes seen; written by one thread, read by the measuring one."""

    def __init__(self) -> None:
        self.msgs = 0
        self.bytes = 0
        self.started = threading.Event()

    def add(self, size: int) -> None:
        self.msgs += 1
        self.bytes += size
        if self.msgs == 1:
            self.started.set()


@dataclass(frozen=True)
class Window:
    """What arrived in one measuring window."""

    seconds: float
    msgs: int
    bytes: int


def measure(counter: Counter, args: argparse.Namespace, pause: Callable[[float], Any]) -> list[Window]:
    """Warm up, then count ``args.reps`` windows; ``pause`` sleeps (blocking or not)."""
    pause(args.warmup)
    windows = []
    for _ in range(args.reps):
        t0, m0, b0 = time.perf_counter(), counter.msgs, counter.bytes
        pause(args.window)
        windows.append(Window(time.perf_counter() - t0, counter.msgs - m0, counter.bytes - b0))
    return windows


def report(windows: list[Window], **extra: Any) -> None:
    """The subscriber's result, one JSON line on stdout."""
    rates = [w.msgs / w.seconds for w in windows]
    mbs = [w.bytes / w.seconds / 1e6 for w in windows]
    print(json.dumps({"msgs": statistics.median(rates), "mb": statistics.median(mbs), **extra}),
          flush=True)


def sub_callback(args: argparse.Namespace, decode_payload: bool) -> None:
    """Cases (a) and (b): everything happens in zenoh's callback."""
    counter = Counter()

    def on_bytes(sample: zenoh.Sample) -> None:
        counter.add(len(sample.payload.to_bytes()))

    def on_model(sample: zenoh.Sample) -> None:
        payload = sample.payload.to_bytes()
        Sense.model_validate_json(payload)
        counter.add(len(payload))

    with zenoh.open(config(args.connect)) as session:
        sub = session.declare_subscriber(DATA_KEY, on_model if decode_payload else on_bytes)
        print("ready", flush=True)
        counter.started.wait()
        windows = measure(counter, args, time.sleep)
        sub.undeclare()
    report(windows)


async def sub_bus(args: argparse.Namespace, typed: bool) -> None:
    """Cases (c) and (r): the bus delivers on this process's event loop."""
    counter = Counter()
    started = asyncio.Event()

    async def on_message(msg: Sense) -> None:
        counter.add(0)
        started.set()

    def on_raw(key: str, payload: bytes) -> None:
        counter.add(len(payload))
        started.set()

    transport = await asyncio.to_thread(ZenohTransport, TransportConfig(connect=(args.connect,)))
    bus = Bus(transport, RUN, "sub")
    try:
        if typed:
            bus.subscribe(SENSE, on_message, id="data")
        else:
            bus.subscribe_raw(DATA_KEY, on_raw)
        print("ready", flush=True)
        await started.wait()
        windows = await measure_async(counter, args)
        dropped = bus.statistics().total().dropped
    finally:
        bus.close()
    size = len(encode(sample_sense()))
    if typed:  # the typed handler sees models; count their wire size for MB/s
        windows = [Window(w.seconds, w.msgs, w.msgs * size) for w in windows]
    report(windows, dropped=dropped)


async def measure_async(counter: Counter, args: argparse.Namespace) -> list[Window]:
    """:func:`measure` on the event loop (the loop must keep delivering while we wait)."""
    await asyncio.sleep(args.warmup)
    windows = []
    for _ in range(args.reps):
        t0, m0, b0 = time.perf_counter(), counter.msgs, counter.bytes
        await asyncio.sleep(args.window)
        windows.append(Window(time.perf_counter() - t0, counter.msgs - m0, counter.bytes - b0))
    return windows


# --- publisher side: as fast as BLOCK allows, until killed ---------------------------------


def pub_raw(args: argparse.Namespace, encode_each: bool) -> None:
    """Cases (a), (b), (r): a zenoh publisher, pre-encoded bytes or an encode per message."""
    msg = sample_sense()
    payload = encode(msg)
    with zenoh.open(config(args.connect)) as session:
        pub = session.declare_publisher(DATA_KEY, congestion_control=zenoh.CongestionControl.BLOCK)
        while True:
            pub.put(encode(msg) if encode_each else payload)


async def pub_bus(args: argparse.Namespace) -> None:
    """Case (c): ``bus.publish`` in a loop that still turns (yields every 256 messages)."""
    transport = await asyncio.to_thread(ZenohTransport, TransportConfig(connect=(args.connect,)))
    bus = Bus(transport, RUN, "world")
    msg = sample_sense()
    while True:
        for _ in range(256):
            bus.publish(SENSE, msg, id="data")
        await asyncio.sleep(0)


# --- round trip --------------------------------------------------------------------------


class RawBridge:
    """Raw zenoh bridged into asyncio by hand: the baseline of the round trip."""

    def __init__(self, session: zenoh.Session, loop: asyncio.AbstractEventLoop,
                 listen: str, reply: str, on_message: Callable[[Sense], None]) -> None:
        self.pub = session.declare_publisher(reply, congestion_control=zenoh.CongestionControl.BLOCK)

        def on_loop(payload: bytes) -> None:
            on_message(Sense.model_validate_json(payload))

        def on_sample(sample: zenoh.Sample) -> None:
            loop.call_soon_threadsafe(on_loop, sample.payload.to_bytes())

        self.sub = session.declare_subscriber(listen, on_sample)

    def send(self, msg: Sense) -> None:
        self.pub.put(encode(msg))


async def echo(args: argparse.Namespace, use_bus: bool) -> None:
    """The far side of the ping-pong: answer every ``Sense`` on the ping key on the pong key."""
    transport = await asyncio.to_thread(ZenohTransport, TransportConfig(connect=(args.connect,)))
    bus = Bus(transport, RUN, "echo")
    if use_bus:
        bus.subscribe(SENSE, lambda msg: bus.publish(SENSE, msg, id="pong") and None, id="ping")
    else:
        bridge: list[RawBridge] = []
        bridge.append(RawBridge(transport.session, asyncio.get_running_loop(), PING_KEY,
                                PONG_KEY, lambda msg: bridge[0].send(msg)))
    print("ready", flush=True)
    await asyncio.Event().wait()  # until killed


async def ping(args: argparse.Namespace, use_bus: bool) -> None:
    """Send a ping, wait for its pong, repeat; report the median round trip."""
    transport = await asyncio.to_thread(ZenohTransport, TransportConfig(connect=(args.connect,)))
    bus = Bus(transport, RUN, "pinger")
    arrived: asyncio.Queue[float] = asyncio.Queue()
    msg = sample_sense()
    if use_bus:
        bus.subscribe(SENSE, lambda _m: arrived.put_nowait(time.perf_counter()), id="pong")
        send: Callable[[], object] = lambda: bus.publish(SENSE, msg, id="ping")  # noqa: E731
    else:
        bridge = RawBridge(transport.session, asyncio.get_running_loop(), PONG_KEY, PING_KEY,
                           lambda _m: arrived.put_nowait(time.perf_counter()))
        send = lambda: bridge.send(msg)  # noqa: E731
    rtts = [await round_trip(send, arrived) for _ in range(args.pings // 5 + args.pings)]
    bus.close()
    samples = rtts[args.pings // 5:]  # the first fifth warms up
    lost = sum(1 for r in samples if r != r)
    good = sorted(r for r in samples if r == r)
    print(json.dumps({"median_us": statistics.median(good) * 1e6,
                      "p90_us": good[int(0.9 * len(good))] * 1e6, "lost": lost}), flush=True)


async def round_trip(send: Callable[[], object], arrived: asyncio.Queue[float]) -> float:
    """One ping-pong in seconds, NaN if the pong did not come within a second (resent)."""
    t0 = time.perf_counter()
    send()
    try:
        return await asyncio.wait_for(arrived.get(), 1.0) - t0
    except TimeoutError:
        return float("nan")


# --- the orchestra -----------------------------------------------------------------------


ROLES: dict[str, Callable[[argparse.Namespace], object]] = {
    "sub-bytes": lambda a: sub_callback(a, decode_payload=False),
    "sub-pydantic": lambda a: sub_callback(a, decode_payload=True),
    "sub-bus": lambda a: asyncio.run(sub_bus(a, typed=True)),
    "sub-bridge": lambda a: asyncio.run(sub_bus(a, typed=False)),
    "pub-bytes": lambda a: pub_raw(a, encode_each=False),
    "pub-pydantic": lambda a: pub_raw(a, encode_each=True),
    "pub-bus": lambda a: asyncio.run(pub_bus(a)),
    "echo-raw": lambda a: asyncio.run(echo(a, use_bus=False)),
    "echo-bus": lambda a: asyncio.run(echo(a, use_bus=True)),
    "ping-raw": lambda a: asyncio.run(ping(a, use_bus=False)),
    "ping-bus": lambda a: asyncio.run(ping(a, use_bus=True)),
}


def spawn(role: str, args: argparse.Namespace, *extra: str) -> subprocess.Popen[str]:
    """This script in another process, in ``role``."""
    cmd = [sys.executable, __file__, "--role", role, "--connect", args.connect,
           "--window", str(args.window), "--reps", str(args.reps), "--warmup", str(args.warmup),
           "--pings", str(args.pings), *extra]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True, cwd=ROOT,
                            start_new_session=True)


def stop(proc: subprocess.Popen[str]) -> None:
    """Kill a helper process and reap it."""
    if proc.poll() is None:
        proc.kill()
    proc.wait()


def pair(first: str, second: str, args: argparse.Namespace) -> dict[str, Any]:
    """Start ``first`` (it prints ``ready``), then ``second``; the JSON result of the one that
    reports (the subscriber or the pinger)."""
    a = spawn(first, args)
    b: subprocess.Popen[str] | None = None
    try:
        assert a.stdout is not None
        if a.stdout.readline().strip() != "ready":
            raise RuntimeError(f"{first} did not start")
        b = spawn(second, args)
        reporter = b if first.startswith("echo") else a
        assert reporter.stdout is not None
        line = reporter.stdout.readline()
        if not line:
            raise RuntimeError(f"{first}/{second} gave no result")
        result: dict[str, Any] = json.loads(line)
        return result
    finally:
        for proc in (b, a):
            if proc is not None:
                stop(proc)


def free_port() -> int:
    """A TCP port free on loopback right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def start_router() -> tuple[subprocess.Popen[str], str]:
    """``agents.router`` on a free loopback port, once it says ``ready``."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    proc = subprocess.Popen([sys.executable, "-m", "agents.router", "--listen", endpoint],
                            stdout=subprocess.PIPE, text=True, cwd=ROOT, start_new_session=True)
    assert proc.stdout is not None
    if not proc.stdout.readline().startswith("ready"):
        stop(proc)
        raise RuntimeError("the router did not start")
    return proc, endpoint


def print_table(tp: dict[str, dict[str, Any]], rt: dict[str, dict[str, Any]]) -> None:
    """Absolute numbers, then the ratios the targets are stated in (of the cases that ran)."""
    if tp:
        print(f"\n{'throughput (median window)':34} {'msgs/s':>10} {'MB/s':>8} {'dropped':>8}")
        for name, r in tp.items():
            print(f"{name:34} {r['msgs']:>10.0f} {r['mb']:>8.2f} {r.get('dropped', 0):>8.0f}")
    if rt:
        print(f"\n{'round trip':34} {'median µs':>10} {'p90 µs':>8} {'lost':>8}")
        for name, r in rt.items():
            print(f"{name:34} {r['median_us']:>10.1f} {r['p90_us']:>8.1f} {r['lost']:>8.0f}")
    print(f"\n{'ratio':40} {'value':>6}   target")
    for label, value, target in ratios(tp, rt):
        print(f"{label:40} {value:>6.2f}   {target}")


def ratios(tp: dict[str, dict[str, Any]],
           rt: dict[str, dict[str, Any]]) -> list[tuple[str, float, str]]:
    """The ratios the targets are stated in."""
    out = []
    if tp:
        a, b, c, r = (tp[k] for k in CASES)
        out += [("(b)/(a) msgs/s, the pydantic floor", b["msgs"] / a["msgs"], "≈0.1"),
                ("(c)/(b) msgs/s, typed Bus vs the floor", c["msgs"] / b["msgs"], "≥0.8"),
                ("(r)/(a) MB/s, bridge vs raw", r["mb"] / a["mb"], "≥0.35")]
    if rt:
        p, q = (rt[k] for k in PINGS)
        out.append(("(q)/(p) median round trip", q["median_us"] / p["median_us"], "≤1.5"))
    return out


def parse(argv: list[str] | None) -> argparse.Namespace:
    """Command-line options (``--role`` and ``--connect`` are for the helper processes)."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--window", type=float, default=1.0, help="seconds per measuring window")
    p.add_argument("--reps", type=int, default=5, help="measuring windows per case")
    p.add_argument("--warmup", type=float, default=0.5, help="seconds before the first window")
    p.add_argument("--pings", type=int, default=2000, help="measured round trips per case")
    p.add_argument("--rounds", type=int, default=1, help="repeat every case, report the median")
    p.add_argument("--only", choices=["throughput", "roundtrip"], help="run one half")
    p.add_argument("--json", action="store_true", help="also print the results as JSON")
    p.add_argument("--role", choices=sorted(ROLES), help=argparse.SUPPRESS)
    p.add_argument("--connect", help=argparse.SUPPRESS)
    return p.parse_args(argv)


def median_of(results: list[dict[str, Any]]) -> dict[str, Any]:
    """Field-wise median of several rounds' results."""
    return {k: statistics.median(r[k] for r in results) for k in results[0]}


def main(argv: list[str] | None = None) -> int:
    """Run every case against one router and print the table."""
    args = parse(argv)
    if args.role:
        ROLES[args.role](args)
        return 0
    router, args.connect = start_router()
    try:
        tp: dict[str, list[dict[str, Any]]] = {k: [] for k in CASES}
        rt: dict[str, list[dict[str, Any]]] = {k: [] for k in PINGS}
        for _ in range(args.rounds):
            if args.only != "roundtrip":
                for name, (sub, pub) in CASES.items():
                    tp[name].append(pair(sub, pub, args))
            if args.only != "throughput":
                for name, (far, near) in PINGS.items():
                    rt[name].append(pair(far, near, args))
    finally:
        stop(router)
    tp_m = {k: median_of(v) for k, v in tp.items() if v}
    rt_m = {k: median_of(v) for k, v in rt.items() if v}
    print_table(tp_m, rt_m)
    if args.json:
        print(json.dumps({"throughput": tp_m, "round_trip": rt_m}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
