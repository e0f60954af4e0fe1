"""Throughput and round trip of the typed bus against raw zenoh-python, side by side.

    .venv/bin/python benchmarks/bus.py [--rounds 3] [--reps 6] [--window 0.5] [--pings 1000]

One run starts an ``agents.runtime.router`` on a free loopback port and then, per round, one
subscriber process and one publisher process for the throughput cases (never one process: the
numbers include the wire):

* ``(a)`` raw zenoh, bytes counted in the callback; ``(b)`` raw zenoh with the pydantic encode
  and ``model_validate_json`` the bus does, no framework: the floor of this stack; ``(c)`` the
  typed ``Bus``, ``bus.publish`` → an async handler on the subscriber's loop; ``(r)`` the bus's
  thread→asyncio bridge alone (``subscribe_raw``, a counting handler, the raw publisher of (a)).

The two processes hold every case at once, each on a key of its own, and the subscriber runs
them in turns: it names a case, the publisher sends only that case's messages as fast as it can,
and after ``--warmup`` s (what the last case left in the pipes is gone) the subscriber counts one
window of ``--window`` s. A cycle visits every case once, forwards and then backwards in turn
(a r b c, c b r a, …), ``--reps`` cycles a round after one that warms up. So the two cases of
each ratio, (r)/(a) and (c)/(b), are measured about a second apart, many times, and each ratio
is the median of its cycles' ratios. (With a process pair per case, 5 to 10 s apart, (c)/(b) was
about 0.65 or about 1.0 from round to round as the machine changed speed; the turns take that
source of error out, not the machine's noise within a second.) The subscriber also reports its
CPU per message, all its threads together.

* round trip: a ping-pong of ``Sense`` between two processes, ``(p)`` raw zenoh bridged into
  asyncio by hand (callback → ``call_soon_threadsafe`` → decode → publish the reply), ``(q)``
  the ``Bus`` on both sides, in alternating blocks.

Throughput runs on benchmark keys that batch like raw zenoh (``SENSE`` is ``express``,
unbatched, for the control loop's latency); the round trip runs on ``SENSE``, and the raw
baseline publishes with the same ``express``. Publishers use congestion control BLOCK, so nothing
is lost on the wire; subscribers count what reached their handler (the bus's inboxes drop the
oldest when full, and the table says how many). A case's result is the median of its windows;
ratios are taken within a round and the table shows medians over ``--rounds``. The windows are
timed with sleep: this is a measurement, not a test.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import os
import statistics
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Coroutine
from pathlib import Path
from typing import Any

import zenoh

from agents.runtime.agent import loop_factory
from agents.runtime.lifetime import PARENT_ENV
from protocol.bus.bus import Bus, TopicStatistics
from protocol.bus.transport import TransportConfig, ZenohTransport, free_loopback_endpoint
from protocol.codec import encode
from protocol.messages import Header, Pose, Sense, SensedRobot
from protocol.topics import SENSE, Topic

RUN = "bench"
#: Throughput runs on a topic of its own that batches (as raw zenoh does by default): SENSE is
#: ``express``, a latency choice that would cap every case at one network frame per message.
#: Each case has its own key, ``{id}`` being the case's letter.
DATA = Topic("bench/data/{id}", Sense)
#: The round trip uses SENSE itself; the raw baseline publishes with the same ``express``.
RAW_PING_KEY, RAW_PONG_KEY = (SENSE.key(RUN, i) for i in ("rawping", "rawpong"))
#: Round trips per block; the two kinds of ping-pong alternate block by block.
BLOCK = 50
ROOT = Path(__file__).resolve().parents[1]
#: A case's or a layout's figures by name: numbers (and a throughput case's windows, lists).
Result = dict[str, Any]

#: Throughput cases: name → the letter of its key, in table order.
CASES: dict[str, str] = {
    "(a) raw zenoh, bytes": "a",
    "(b) raw zenoh + pydantic": "b",
    "(c) Bus, typed, async handler": "c",
    "(r) Bus bridge, subscribe_raw": "r",
}
#: The order a cycle visits the cases in (backwards every other cycle): the two of each ratio
#: the targets are stated in, (r)/(a) and (c)/(b), next to each other.
CYCLE = ("a", "r", "b", "c")
#: Messages a publisher sends between two looks at which case it is to send.
BURST = 256
#: Seconds a subscriber waits for the first message of a case before it gives up.
FIRST_MESSAGE_S = 30.0
#: Round-trip cases, measured together by one pinger against one echo process.
PINGS = ("(p) raw zenoh → asyncio", "(q) Bus")


def sample_sense() -> Sense:
    """A realistic ``Sense`` (about 330 bytes of JSON), stamped like the world stamps it."""
    return Sense(
        header=Header(sender="world", seq=123456, sim_time=45.678, wall_time=1.7e9 + 0.123456),
        robot="robot-1", tick=12345, odometry=Pose(x=123.456, y=234.567, theta=1.2345),
        vx=1.25, vy=-0.75, box=Pose(x=200.5, y=180.25, theta=0.3),
        robots=[SensedRobot(id="robot-2", x=150.5, y=160.25)], walls={"west": 23.5},
    )


def transport_config(args: argparse.Namespace) -> TransportConfig:
    """A loopback client of the benchmark's router (what agents use), or in the peer layout a
    peer that listens (the subscriber, the echo) or dials that peer (the publisher, the pinger)."""
    return TransportConfig(mode=args.mode, connect=(args.connect,) if args.connect else (),
                           listen=(args.listen,) if args.listen else ())


# --- subscriber side: count what reaches the handler ---------------------------------------


class Counter:
    """Messages and bytes seen; written by one thread, read by the measuring one."""

    def __init__(self) -> None:
        self.msgs = 0
        self.bytes = 0
        self.started = threading.Event()

    def add(self, size: int) -> None:
        """Count one message of ``size`` bytes."""
        self.msgs += 1
        self.bytes += size
        if self.msgs == 1:  # (setting an Event costs as much as a small decode)
            self.started.set()


def report(result: dict[str, Any]) -> None:
    """The subscriber's (or pinger's) result: one JSON line on stdout."""
    print(json.dumps(result), flush=True)


def counting(counter: Counter, decode_payload: bool) -> Callable[[zenoh.Sample], None]:
    """Cases (a) and (b): everything happens in zenoh's callback."""

    def on_sample(sample: zenoh.Sample) -> None:
        payload = sample.payload.to_bytes()
        if decode_payload:
            Sense.model_validate_json(payload)
        counter.add(len(payload))

    return on_sample


def sub_bytes(args: argparse.Namespace) -> None:
    """Case (a) alone, for the layout comparison (a process pair per layout)."""
    counter = Counter()
    with zenoh.open(transport_config(args).to_zenoh()) as session:
        sub = session.declare_subscriber(DATA.key(RUN, CASES[LAYOUT_TP]),
                                         counting(counter, decode_payload=False))
        print("ready", flush=True)
        counter.started.wait()
        result = asyncio.run(windows_of(counter, args))  # an idle loop: a sleep
        sub.undeclare()  # type: ignore[no-untyped-call]
    report(result)


async def windows_of(counter: Counter, args: argparse.Namespace) -> Result:
    """Warm up, then count ``args.reps`` windows of one case alone (no inbox: no drops)."""
    await asyncio.sleep(args.warmup)
    windows = Windows(counter, lambda: 0)
    for _ in range(args.reps):
        await windows.count(args.window)
    return windows.result()


class Windows:
    """One throughput case's measuring windows: messages and MB a second, the subscriber
    process's CPU per message, and what the bus's inbox dropped meanwhile."""

    def __init__(self, counter: Counter, dropped: Callable[[], int]) -> None:
        self.counter, self._dropped = counter, dropped
        self.msgs: list[float] = []
        self.mb: list[float] = []
        self.cpu_us: list[float] = []
        self.dropped = 0

    async def count(self, seconds: float) -> None:
        """Count one window of ``seconds``."""
        c = self.counter
        dropped0, m0, b0 = self._dropped(), c.msgs, c.bytes
        t0, cpu0 = time.perf_counter(), time.process_time()
        await asyncio.sleep(seconds)
        wall, cpu = time.perf_counter() - t0, time.process_time() - cpu0
        if c.msgs == m0:
            raise RuntimeError("a case's messages stopped in the middle of its window")
        self.msgs.append((c.msgs - m0) / wall)
        self.mb.append((c.bytes - b0) / wall / 1e6)
        self.cpu_us.append(cpu / (c.msgs - m0) * 1e6)
        self.dropped += self._dropped() - dropped0

    def result(self) -> Result:
        """Medians of the windows, the drops, and every window (for ratios cycle by cycle)."""
        return {"msgs": statistics.median(self.msgs), "mb": statistics.median(self.mb),
                "cpu_us": statistics.median(self.cpu_us), "dropped": float(self.dropped),
                "windows_msgs": self.msgs, "windows_mb": self.mb,
                "windows_cpu_us": self.cpu_us}


async def sub_all(args: argparse.Namespace) -> None:
    """Every throughput case in turns (see the module's docstring): print ``phase <letter>``
    for the publisher, count a window once that case's messages flow, and report every case's
    windows."""
    transport = await asyncio.to_thread(ZenohTransport, transport_config(args))
    bus = Bus(transport, RUN, "sub")
    counters = {letter: Counter() for letter in CASES.values()}
    size = len(encode(sample_sense()))  # the typed handler sees models: count wire bytes
    typed, bridged = counters["c"], counters["r"]

    async def on_message(msg: Sense) -> None:
        typed.add(size)

    def on_raw(key: str, payload: bytes) -> None:
        bridged.add(len(payload))

    def dropped(letter: str) -> Callable[[], int]:
        key = DATA.key(RUN, letter)  # (a) and (b) have no inbox: nothing is ever dropped
        return lambda: bus.statistics().topics.get(key, TopicStatistics()).dropped

    raw = [transport.session.declare_subscriber(DATA.key(RUN, letter),
                                                counting(counters[letter], letter == "b"))
           for letter in ("a", "b")]
    bus.subscribe(DATA, on_message, id="c")
    bus.subscribe_raw(DATA.key(RUN, "r"), on_raw)
    windows = {letter: Windows(counter, dropped(letter)) for letter, counter in counters.items()}
    try:
        print("ready", flush=True)
        for cycle in range(args.reps + 1):  # cycle 0 warms up
            for letter in CYCLE if cycle % 2 == 0 else CYCLE[::-1]:
                await flowing(letter, counters[letter])
                await asyncio.sleep(args.warmup)
                if cycle > 0:
                    await windows[letter].count(args.window)
        print("phase -", flush=True)
    finally:
        for sub in raw:
            sub.undeclare()  # type: ignore[no-untyped-call]
        bus.close()
    report({name: windows[letter].result() for name, letter in CASES.items()})


async def flowing(letter: str, counter: Counter) -> None:
    """Ask for case ``letter`` and return once its first message has arrived."""
    print(f"phase {letter}", flush=True)
    before, deadline = counter.msgs, time.monotonic() + FIRST_MESSAGE_S
    while counter.msgs == before:
        if time.monotonic() > deadline:
            raise RuntimeError(f"no message of case ({letter}) in {FIRST_MESSAGE_S:.0f} s")
        await asyncio.sleep(0.005)


# --- publisher side: as fast as BLOCK allows, until killed ---------------------------------


def pub_bytes(args: argparse.Namespace) -> None:
    """Case (a)'s publisher alone, for the layout comparison: pre-encoded bytes."""
    payload = encode(sample_sense())
    with zenoh.open(transport_config(args).to_zenoh()) as session:
        pub = session.declare_publisher(DATA.key(RUN, CASES[LAYOUT_TP]),
                                        congestion_control=zenoh.CongestionControl.BLOCK)
        while True:
            pub.put(payload)


async def pub_all(args: argparse.Namespace) -> None:
    """Every throughput case's publisher; sends, as fast as BLOCK allows, the case of the
    latest ``phase <letter>`` line on stdin (``-``: none), until stdin ends."""
    transport = await asyncio.to_thread(ZenohTransport, transport_config(args))
    bus = Bus(transport, RUN, "world")
    msg = sample_sense()
    payload = encode(msg)

    publishers: list[zenoh.Publisher] = []

    def raw(letter: str, encode_each: bool) -> Callable[[], None]:
        pub = transport.session.declare_publisher(
            DATA.key(RUN, letter), congestion_control=zenoh.CongestionControl.BLOCK)
        publishers.append(pub)

        def burst() -> None:
            for _ in range(BURST):
                pub.put(encode(msg) if encode_each else payload)

        return burst

    def typed() -> None:
        for _ in range(BURST):
            bus.publish(DATA, msg, id="c")

    bursts = {"a": raw("a", False), "b": raw("b", True), "c": typed, "r": raw("r", False)}
    loop = asyncio.get_running_loop()
    wanted: Callable[[], None] | None = None
    changed = asyncio.Event()
    ended = False

    def switch(letter: str | None) -> None:
        nonlocal wanted, ended
        if letter is None:
            ended = True
        else:
            wanted = bursts.get(letter)
        changed.set()

    def read_phases() -> None:  # on a thread of its own: stdin blocks
        for line in sys.stdin:
            if words := line.split():
                loop.call_soon_threadsafe(switch, words[-1])
        loop.call_soon_threadsafe(switch, None)  # stdin ended: so does this publisher

    threading.Thread(target=read_phases, daemon=True).start()
    try:
        while not ended:
            burst = wanted
            if burst is None:
                changed.clear()
                await changed.wait()
                continue
            burst()
            await asyncio.sleep(0)  # the phase switch arrives through the loop
    finally:
        for pub in publishers:
            pub.undeclare()  # type: ignore[no-untyped-call]  # (zenoh-python #434)
        bus.close()


# --- round trip --------------------------------------------------------------------------


class RawBridge:
    """Raw zenoh bridged into asyncio by hand, one message per wake-up: the baseline."""

    def __init__(self, session: zenoh.Session, listen: str, reply: str,
                 on_message: Callable[[Sense], None]) -> None:
        loop = asyncio.get_running_loop()
        self._pub = session.declare_publisher(
            reply, congestion_control=zenoh.CongestionControl.BLOCK, express=SENSE.express)

        def on_loop(payload: bytes) -> None:
            on_message(Sense.model_validate_json(payload))

        def on_sample(sample: zenoh.Sample) -> None:
            loop.call_soon_threadsafe(on_loop, sample.payload.to_bytes())

        self._sub = session.declare_subscriber(listen, on_sample)

    def send(self, msg: Sense) -> None:
        """Encode and publish ``msg`` on the reply key."""
        self._pub.put(encode(msg))


async def echo(args: argparse.Namespace) -> None:
    """The far side of both ping-pongs: answer every ``Sense`` ping with it as the pong."""
    transport = await asyncio.to_thread(ZenohTransport, transport_config(args))
    bus = Bus(transport, RUN, "echo")

    def answer(msg: Sense) -> None:
        bus.publish(SENSE, msg, id="pong")

    bus.subscribe(SENSE, answer, id="ping")
    bridges: list[RawBridge] = []
    bridges.append(RawBridge(transport.session, RAW_PING_KEY, RAW_PONG_KEY,
                             lambda msg: bridges[0].send(msg)))
    print("ready", flush=True)
    await asyncio.Event().wait()  # until killed


async def ping(args: argparse.Namespace) -> None:
    """Ping-pong through the raw bridge and through the Bus in alternating blocks of
    ``BLOCK`` (the two see the same moments of the machine's load); report each's median
    and 90th percentile round trip."""
    transport = await asyncio.to_thread(ZenohTransport, transport_config(args))
    bus = Bus(transport, RUN, "pinger")
    arrived: asyncio.Queue[float] = asyncio.Queue()
    msg = sample_sense()

    def on_pong(_msg: Sense) -> None:
        arrived.put_nowait(time.perf_counter())

    bus.subscribe(SENSE, on_pong, id="pong")
    bridge = RawBridge(transport.session, RAW_PONG_KEY, RAW_PING_KEY, on_pong)
    sends: dict[str, Callable[[], object]] = {
        "(p) raw zenoh → asyncio": lambda: bridge.send(msg),
        "(q) Bus": lambda: bus.publish(SENSE, msg, id="ping"),
    }
    rtts: dict[str, list[float]] = {name: [] for name in sends}
    for block in range((args.pings // 5 + args.pings) // BLOCK):
        for name, send in sends.items():
            times = [await round_trip(send, arrived) for _ in range(BLOCK)]
            if block >= args.pings // 5 // BLOCK:  # the first fifth warms up
                rtts[name] += times
    bus.close()
    report({f"{name} {stat}": value for name, times in rtts.items()
            for stat, value in summary(times).items()})


def summary(rtts: list[float]) -> Result:
    """Median and 90th percentile in µs of round trips in s (NaN = lost), and the losses."""
    good = sorted(r for r in rtts if r == r)
    return {"median_us": statistics.median(good) * 1e6,
            "p90_us": good[int(0.9 * len(good))] * 1e6, "lost": len(rtts) - len(good)}


async def round_trip(send: Callable[[], object], arrived: asyncio.Queue[float]) -> float:
    """One ping-pong in seconds; NaN if the pong did not come within a second."""
    while not arrived.empty():  # a late pong of a lost ping
        arrived.get_nowait()
    t0 = time.perf_counter()
    send()
    try:
        async with asyncio.timeout(1.0):
            return await arrived.get() - t0
    except TimeoutError:
        return float("nan")


def as_agent(main: Coroutine[Any, Any, None]) -> None:
    """Run ``main`` on the event loop agents run on (uvloop unless ``BOXPUSH_LOOP=asyncio``):
    the bus's cases measure what an agent gets (they ran on asyncio's own loop before)."""
    with asyncio.Runner(loop_factory=loop_factory()) as runner:
        runner.run(main)


ROLES: dict[str, Callable[[argparse.Namespace], object]] = {
    "sub-bytes": sub_bytes,
    "pub-bytes": pub_bytes,
    "sub-all": lambda a: as_agent(sub_all(a)),
    "pub-all": lambda a: as_agent(pub_all(a)),
    "echo": lambda a: as_agent(echo(a)),
    "ping": lambda a: as_agent(ping(a)),
}


# --- the conductor -----------------------------------------------------------------------


LAYOUTS = ("peer", "routed", "two-router")
#: How the two processes of a case meet: (mode, connect, listen) of the first and the second.
Place = tuple[str, str, str]


def layouts(router: str, second_router: str) -> dict[str, tuple[Place, Place]]:
    """peer-to-peer; client → router → client; client → router → router → client."""
    peer = free_loopback_endpoint()
    return {
        "peer": (("peer", "", peer), ("peer", peer, "")),
        "routed": (("client", router, ""), ("client", router, "")),
        "two-router": (("client", router, ""), ("client", second_router, "")),
    }


def spawn(role: str, args: argparse.Namespace, place: Place,
          stdin: int | None = None) -> subprocess.Popen[str]:
    """This program in another process, playing ``role`` at ``place`` (``stdin``: ``PIPE``
    for one the conductor talks to)."""
    mode, connect, listen = place
    cmd = [sys.executable, __file__, "--role", role, "--mode", mode, "--connect", connect,
           "--listen", listen,
           "--window", str(args.window), "--reps", str(args.reps), "--warmup", str(args.warmup),
           "--pings", str(args.pings)]
    return subprocess.Popen(cmd, stdin=stdin, stdout=subprocess.PIPE, text=True, cwd=ROOT,
                            start_new_session=True)


def stop(proc: subprocess.Popen[str]) -> None:
    """Kill a helper process and reap it."""
    if proc.poll() is None:
        proc.kill()
    proc.wait()


def duel(first: str, second: str, args: argparse.Namespace, layout: str = "routed") -> Result:
    """Start ``first``, wait for its ``ready``, start ``second`` (placed as ``layout`` says);
    the JSON line of the one that reports (the subscriber, or the pinger)."""
    where = layouts(*args.routers)[layout]  # a fresh port for every peer-to-peer duel
    procs = [spawn(first, args, where[0])]
    try:
        if readline(procs[0]) != "ready":
            raise RuntimeError(f"{first} did not start")
        procs.append(spawn(second, args, where[1]))
        line = readline(procs[1] if first == "echo" else procs[0])
        if not line:
            raise RuntimeError(f"{first} + {second} gave no result")
        result: Result = json.loads(line)
        return result
    finally:
        for proc in reversed(procs):
            stop(proc)


def interleaved(args: argparse.Namespace) -> dict[str, Result]:
    """Every throughput case in turns between one subscriber and one publisher (client →
    router → client), relaying the subscriber's ``phase`` lines to the publisher: case name →
    result."""
    where = layouts(*args.routers)["routed"]
    procs = [spawn("sub-all", args, where[0])]
    try:
        if readline(procs[0]) != "ready":
            raise RuntimeError("sub-all did not start")
        procs.append(publisher := spawn("pub-all", args, where[1], stdin=subprocess.PIPE))
        assert publisher.stdin is not None
        while (line := readline(procs[0])).startswith("phase "):
            try:
                publisher.stdin.write(line + "\n")
                publisher.stdin.flush()
            except BrokenPipeError:
                raise RuntimeError(f"pub-all ended (exit {publisher.wait()}) before "
                                   f"{line!r}") from None
        if not line.startswith("{"):
            raise RuntimeError(f"sub-all gave no result (it said {line!r})")
        result: dict[str, Result] = json.loads(line)
        return result
    finally:
        for proc in reversed(procs):
            stop(proc)  # first: closing a pipe to a dead process can raise
            if proc.stdin is not None:
                with contextlib.suppress(OSError):
                    proc.stdin.close()


def readline(proc: subprocess.Popen[str]) -> str:
    """The next line ``proc`` prints, stripped ('' at its end)."""
    assert proc.stdout is not None
    return proc.stdout.readline().strip()


def start_router(connect: str | None = None) -> tuple[subprocess.Popen[str], str]:
    """``agents.runtime.router`` on a free loopback port (linked to the router at ``connect``,
    if given), once it says ``ready``."""
    endpoint = free_loopback_endpoint()
    link = ["--connect", connect] if connect else []
    # The parent-death signal: a killed benchmark leaves no router behind.
    proc = subprocess.Popen([sys.executable, "-m", "agents.runtime.router", "--listen", endpoint,
                             *link],
                            stdout=subprocess.PIPE, text=True, cwd=ROOT, start_new_session=True,
                            env={**os.environ, PARENT_ENV: str(os.getpid())})
    if not readline(proc).startswith("ready"):
        stop(proc)
        raise RuntimeError("the router did not start")
    return proc, endpoint


def ratios(tp: dict[str, Result], rt: dict[str, Result]) -> dict[str, float]:
    """The ratios the targets are stated in, of the cases present: for throughput the median
    of the ratios of windows of one cycle (measured about a second apart)."""
    out: dict[str, float] = {}
    if tp:
        a, b, c, r = (tp[k] for k in CASES)
        out |= {"(b)/(a) msgs/s": paired(b, a, "msgs"), "(c)/(b) msgs/s": paired(c, b, "msgs"),
                "(r)/(a) MB/s": paired(r, a, "mb")}
    if rt:
        p, q = (rt[k] for k in PINGS)
        out["(q)/(p) median round trip"] = q["median_us"] / p["median_us"]
    return out


def paired(top: Result, bottom: Result, unit: str) -> float:
    """``top``/``bottom`` in ``unit``: the median of their windows' ratios cycle by cycle."""
    tops: list[float] = top[f"windows_{unit}"]
    bottoms: list[float] = bottom[f"windows_{unit}"]
    return statistics.median(t / b for t, b in zip(tops, bottoms, strict=True))


TARGETS = {"(b)/(a) msgs/s": "≈0.1 (the floor)", "(c)/(b) msgs/s": "≥ 0.8",
           "(r)/(a) MB/s": "≥ 0.35", "(q)/(p) median round trip": "≤ 1.5"}


def median_of(results: list[Result]) -> Result:
    """Field-wise median of several rounds' results (of their numbers: not the windows)."""
    return {k: statistics.median(r[k] for r in results) for k, v in results[0].items()
            if isinstance(v, int | float)}


def print_table(tp: dict[str, Result], rt: dict[str, Result], rs: dict[str, float]) -> None:
    """Absolute numbers, then the ratios (medians of the per-round ratios) and targets."""
    if tp:
        print(f"\n{'throughput, median':34} {'msgs/s':>10} {'MB/s':>8} {'dropped':>8} "
              f"{'CPU µs/msg':>10}")
        for name, r in tp.items():
            print(f"{name:34} {r['msgs']:>10.0f} {r['mb']:>8.2f} {r.get('dropped', 0):>8.0f} "
                  f"{r.get('cpu_us', float('nan')):>10.1f}")
        print("(CPU: the subscriber process's, all its threads, per message it counted)")
    if rt:
        print(f"\n{'round trip, median':34} {'median µs':>10} {'p90 µs':>8} {'lost':>8}")
        for name, r in rt.items():
            print(f"{name:34} {r['median_us']:>10.1f} {r['p90_us']:>8.1f} {r['lost']:>8.0f}")
    print(f"\n{'ratio, median of rounds':34} {'value':>10}   target")
    for name, value in rs.items():
        print(f"{name:34} {value:>10.2f}   {TARGETS[name]}")


def parse(argv: list[str] | None) -> argparse.Namespace:
    """Command-line options (``--role`` and ``--connect`` are for the helper processes)."""
    p = argparse.ArgumentParser(description="Typed bus vs raw zenoh: throughput, round trip.")
    p.add_argument("--rounds", type=int, default=3, help="times every case runs")
    p.add_argument("--reps", type=int, default=6,
                   help="measuring windows per case and round (cycles through the cases)")
    p.add_argument("--window", type=float, default=0.5, help="seconds per measuring window")
    p.add_argument("--warmup", type=float, default=0.25,
                   help="seconds between a case's first message and its window")
    p.add_argument("--pings", type=int, default=1000, help="measured round trips per round")
    p.add_argument("--only", choices=["throughput", "roundtrip"], help="run one half")
    p.add_argument("--json", action="store_true", help="also print every result as JSON")
    p.add_argument("--role", choices=sorted(ROLES), help=argparse.SUPPRESS)
    p.add_argument("--no-layouts", action="store_true",
                   help="skip the peer / routed / two-router comparison")
    p.add_argument("--connect", default="", help=argparse.SUPPRESS)
    p.add_argument("--listen", default="", help=argparse.SUPPRESS)
    p.add_argument("--mode", default="client", help=argparse.SUPPRESS)
    return p.parse_args(argv)


#: The layout comparison: raw zenoh (case (a)'s roles, and the round trip's (p)) in each.
LAYOUT_TP, LAYOUT_RT = "(a) raw zenoh, bytes", "(p) raw zenoh → asyncio"


def layout_round(args: argparse.Namespace) -> dict[str, Result]:
    """Raw throughput and round trip in every layout once: ``layout`` → result."""
    out: dict[str, Result] = {}
    for layout in LAYOUTS:
        tp = duel("sub-bytes", "pub-bytes", args, layout)
        rt = duel("echo", "ping", args, layout)
        out[layout] = {"msgs": tp["msgs"], "mb": tp["mb"],
                       "rtt_us": rt[f"{LAYOUT_RT} median_us"],
                       "bus_rtt_us": rt["(q) Bus median_us"]}
    return out


def layout_ratios(r: dict[str, Result]) -> dict[str, float]:
    """Each layout against peer-to-peer, within one round."""
    peer = r["peer"]
    out = {}
    for layout in ("routed", "two-router"):
        out[f"{layout}/peer msgs/s"] = r[layout]["msgs"] / peer["msgs"]
        out[f"{layout}/peer round trip"] = r[layout]["rtt_us"] / peer["rtt_us"]
    return out


LAYOUT_TARGETS = {"routed/peer msgs/s": "≥ 0.8", "routed/peer round trip": "≤ 2",
                  "two-router/peer msgs/s": "(reported)",
                  "two-router/peer round trip": "(reported)"}


def print_layouts(rounds: list[dict[str, Result]]) -> None:
    """The layout table (medians over rounds) and its ratios (medians of per-round ratios)."""
    print(f"\n{'layout, median':34} {'msgs/s':>10} {'MB/s':>8} {'rtt µs':>8} {'Bus rtt':>8}")
    for layout in rounds[0]:
        r = median_of([x[layout] for x in rounds])
        print(f"{layout:34} {r['msgs']:>10.0f} {r['mb']:>8.2f} {r['rtt_us']:>8.1f} "
              f"{r['bus_rtt_us']:>8.1f}")
    print(f"\n{'layout ratio, median of rounds':34} {'value':>10}   target")
    for name, value in median_of([layout_ratios(x) for x in rounds]).items():
        print(f"{name:34} {value:>10.2f}   {LAYOUT_TARGETS[name]}")


def one_round(args: argparse.Namespace) -> dict[str, Result]:
    """Every case once (client → router → client): name → result."""
    results: dict[str, Result] = {}
    if args.only != "roundtrip":
        results |= interleaved(args)
    if args.only != "throughput":
        both = duel("echo", "ping", args)
        results |= {name: {stat: both[f"{name} {stat}"] for stat in ("median_us", "p90_us", "lost")}
                    for name in PINGS}
    return results


def main(argv: list[str] | None = None) -> int:
    """Run every case against one router, ``--rounds`` times, and print the table."""
    args = parse(argv)
    if args.role:
        ROLES[args.role](args)
        return 0
    load_before = os.getloadavg()[0]
    router, endpoint = start_router()
    second, second_endpoint = start_router(connect=endpoint)
    args.routers = (endpoint, second_endpoint)
    try:
        rounds, placed = [], []
        for _ in range(args.rounds):
            rounds.append(one_round(args))
            if not args.no_layouts:
                placed.append(layout_round(args))
    finally:
        stop(second)
        stop(router)
    print(f"{args.rounds} rounds; load average {load_before:.2f} before, "
          f"{os.getloadavg()[0]:.2f} after, on {os.cpu_count()} CPUs")
    tp = [{k: v for k, v in r.items() if k in CASES} for r in rounds]
    rt = [{k: v for k, v in r.items() if k in PINGS} for r in rounds]
    print_table({k: median_of([r[k] for r in tp]) for k in tp[0]},
                {k: median_of([r[k] for r in rt]) for k in rt[0]},
                median_of([ratios(a, b) for a, b in zip(tp, rt, strict=True)]))
    if placed:
        print_layouts(placed)
    if args.json:
        print(json.dumps({"rounds": rounds, "layouts": placed}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
