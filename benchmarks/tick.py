"""The physical limit of a world tick: one round trip through the router with no work at all.

A ticker (this process) sends each of N echo agents a ``Sense``-sized payload and waits until
every one has answered, then starts the next tick: the world's loop at ``--speed max`` with
nothing computed on either side. Each tick is 0.1 sim s (the paper's 10 Hz control rate), so
ticks per wall second / 10 is the fastest any world could run here, whatever its physics.

* ``raw``: zenoh alone, the reply sent from zenoh's callback (the floor of this machine);
* ``bus``: the typed :class:`~protocol.bus.bus.Bus` on both sides, on their event loops (the
  floor of the framework: decode the ``Sense``, publish a ``Drive``).

The echo agents run one per process (``--placement process``) or all in one process
(``shared``). Topics are ``express``, as the control loop's are.

    python -m benchmarks.tick [--robots 3] [--ticks 3000] [--placement process|shared]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

import zenoh

from agents.runtime.agent import loop_factory
from agents.runtime.lifetime import PARENT_ENV
from protocol import messages as m
from protocol import topics as t
from protocol.bus.bus import Bus
from protocol.bus.transport import TransportConfig, ZenohTransport, free_loopback_endpoint
from protocol.codec import encode

ROOT = Path(__file__).resolve().parent.parent
RUN = "bench-tick"
#: Sim seconds per tick at the default control rate.
TICK_S = 0.1


def sense(robot: str, tick: int) -> m.Sense:
    """A small realistic ``Sense`` (what the world sends a robot each tick)."""
    return m.Sense(robot=robot, tick=tick, odometry=m.Pose(x=100.0, y=200.0, theta=0.5),
                   vx=1.0, vy=-1.0, box=None, robots=[], walls={"left": 20.0}, obstacles=[],
                   touching_box=False, bumped=False)


def config(endpoint: str) -> TransportConfig:
    """A loopback client of the benchmark's router."""
    return TransportConfig(connect=(endpoint,))


# --- echo side ---------------------------------------------------------------------------


def echo_raw(endpoint: str, robots: list[str]) -> None:
    """Answer each robot's sense key with its drive key, from zenoh's callback."""
    with zenoh.open(config(endpoint).to_zenoh()) as session:
        subs, pubs = [], []
        for robot in robots:
            pub = session.declare_publisher(t.DRIVE.key(RUN, robot), express=True,
                                            congestion_control=zenoh.CongestionControl.BLOCK)
            pubs.append(pub)

            def reply(sample: zenoh.Sample, pub: zenoh.Publisher = pub) -> None:
                pub.put(sample.payload.to_bytes())

            subs.append(session.declare_subscriber(t.SENSE.key(RUN, robot), reply))
        matched(pubs)  # the ticker subscribed before it started us: wait until we see it
        print("ready", flush=True)
        sys.stdin.read()  # until the ticker closes our stdin


async def echo_bus(endpoint: str, robots: list[str]) -> None:
    """Each robot a Bus of its own on one loop: decode the Sense, publish a Drive."""
    transport = await asyncio.to_thread(ZenohTransport, config(endpoint))
    buses = []
    for robot in robots:
        bus = Bus(transport, RUN, robot)

        def answer(msg: m.Sense, bus: Bus = bus, robot: str = robot) -> None:
            bus.publish(t.DRIVE, m.Drive(robot=robot, tick=msg.tick, vx=0.0, vy=0.0), id=robot)

        bus.subscribe(t.SENSE, answer, id=robot)
        buses.append(bus)
    print("ready", flush=True)
    await asyncio.to_thread(sys.stdin.read)
    transport.close()


# --- ticker side -------------------------------------------------------------------------


def matched(pubs: list[zenoh.Publisher]) -> None:
    """Return once every publisher has a subscriber (the router has heard of them)."""
    deadline = time.monotonic() + 30.0
    while not all(_matching(pub) for pub in pubs):
        if time.monotonic() > deadline:
            raise RuntimeError("the echoes' subscriptions never reached the ticker")
        time.sleep(0.01)  # a start-up poll in a measurement, not synchronisation in a test


def _matching(pub: zenoh.Publisher) -> bool:
    status = pub.matching_status
    return bool(getattr(status, "matching", status))


class NoReplies(RuntimeError):
    """A tick went unanswered through every resend: an echo died or cannot be reached."""


#: Resends of an unanswered tick (a second apart) before the measurement gives up.
MAX_RESENDS = 10


def tick_raw(session: zenoh.Session, robots: list[str], ticks: int) -> float:
    """Ticks per wall second, raw zenoh: the tick loop runs in zenoh's callback itself (the
    last reply of a tick sends the next one), so nothing but the wire and the router is timed."""
    pubs = [session.declare_publisher(t.SENSE.key(RUN, r), express=True,
                                      congestion_control=zenoh.CongestionControl.BLOCK)
            for r in robots]
    payloads = [encode(sense(r, 0)) for r in robots]
    matched(pubs)
    warm, total = ticks // 5, ticks + ticks // 5
    state = {"got": 0, "tick": 0}
    stamps: dict[int, float] = {}
    done = threading.Event()
    lock = threading.Lock()  # the watchdog below and zenoh's callback share ``state``

    def send() -> None:
        for pub, payload in zip(pubs, payloads, strict=True):
            pub.put(payload)

    def on_drive(_sample: zenoh.Sample) -> None:
        with lock:
            state["got"] += 1
            if state["got"] < len(robots):
                return
            state["got"] = 0
            state["tick"] += 1
            if state["tick"] in (warm, total):
                stamps[state["tick"]] = time.perf_counter()
            if state["tick"] >= total:
                done.set()
                return
        send()

    sub = session.declare_subscriber(t.DRIVE.pattern(RUN), on_drive)
    send()
    seen, stuck = -1, 0
    while not done.wait(1.0):  # a watchdog: a tick with no progress for a second is resent
        with lock:
            if state["tick"] == seen:
                state["got"] = 0
                resend, stuck = True, stuck + 1
            else:
                seen, resend, stuck = state["tick"], False, 0
        if stuck >= MAX_RESENDS:
            raise NoReplies(f"tick {seen} got no full set of replies in {MAX_RESENDS} resends "
                            f"a second apart: is every echo of {robots} alive?")
        if resend:
            send()
    sub.undeclare()  # type: ignore[no-untyped-call]
    return (total - warm) / (stamps[total] - stamps[warm])


async def tick_bus(endpoint: str, robots: list[str], ticks: int) -> float:
    """Ticks per wall second through the Bus, as the world waits: a future per tick."""
    bus = Bus(await asyncio.to_thread(ZenohTransport, config(endpoint)), RUN, "world")
    waiting: set[str] = set()
    replies: asyncio.Future[None] | None = None

    def on_drive(msg: m.Drive) -> None:
        waiting.discard(msg.robot)
        if not waiting and replies is not None and not replies.done():
            replies.set_result(None)

    bus.subscribe(t.DRIVE, on_drive)
    begin, resends = 0.0, 0
    try:
        for k in range(ticks + ticks // 5):
            if k == ticks // 5:
                begin = time.perf_counter()
            while True:  # resent after a second without every reply (see tick_raw)
                waiting.update(robots)
                replies = asyncio.get_running_loop().create_future()
                for robot in robots:
                    bus.publish(t.SENSE, sense(robot, k), id=robot)
                try:
                    await asyncio.wait_for(asyncio.shield(replies), 1.0)
                    break
                except TimeoutError:
                    resends += 1
                    if resends >= MAX_RESENDS:
                        raise NoReplies(f"tick {k}: no reply from {sorted(waiting)} in "
                                        f"{MAX_RESENDS} resends a second apart: is its echo "
                                        "alive?") from None
            resends = 0
        return ticks / (time.perf_counter() - begin)
    finally:
        bus.close()


# --- conductor ---------------------------------------------------------------------------


def spawn(role: str, endpoint: str, robots: list[str]) -> subprocess.Popen[str]:
    """This program in another process, echoing for ``robots``."""
    env = {**os.environ, PARENT_ENV: str(os.getpid())}
    cmd = [sys.executable, "-m", "benchmarks.tick", "--role", role, "--connect", endpoint,
           "--ids", ",".join(robots)]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            text=True, start_new_session=True, env=env)
    assert proc.stdout is not None
    if proc.stdout.readline().strip() != "ready":
        raise RuntimeError(f"echo {role} for {robots} did not start")
    return proc


def measure(kind: str, n: int, ticks: int, placement: str) -> float:
    """Sim seconds per wall second of a null tick of ``kind`` (raw | bus) with ``n`` echoes."""
    router = subprocess.Popen([sys.executable, "-m", "agents.runtime.router", "--listen",
                               endpoint := free_loopback_endpoint()], cwd=ROOT, text=True,
                              stdout=subprocess.PIPE, start_new_session=True,
                              env={**os.environ, PARENT_ENV: str(os.getpid())})
    assert router.stdout is not None
    router.stdout.readline()
    robots = [f"robot-{i}" for i in range(1, n + 1)]
    groups = [robots] if placement == "shared" else [[r] for r in robots]
    echoes = []
    try:
        if kind == "raw":
            with zenoh.open(config(endpoint).to_zenoh()) as session:
                # Subscribed before the echoes start: each echo waits until it sees this.
                probe = session.declare_subscriber(t.DRIVE.pattern(RUN), lambda _s: None)
                echoes = [spawn(f"echo-{kind}", endpoint, g) for g in groups]
                probe.undeclare()  # type: ignore[no-untyped-call]
                rate = tick_raw(session, robots, ticks)
        else:
            echoes = [spawn(f"echo-{kind}", endpoint, g) for g in groups]
            with asyncio.Runner(loop_factory=loop_factory()) as runner:
                rate = runner.run(tick_bus(endpoint, robots, ticks))
    finally:
        for proc in [*echoes, router]:
            if proc.stdin is not None:
                proc.stdin.close()
            proc.terminate()
            proc.wait(10)
    return rate * TICK_S


def main(argv: list[str] | None = None) -> None:
    """Measure raw and bus null ticks (median of ``--rounds``), print or ``--json``."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robots", type=int, default=3)
    p.add_argument("--ticks", type=int, default=3000)
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--placement", choices=["process", "shared"], default="process")
    p.add_argument("--json", action="store_true")
    p.add_argument("--role", choices=["echo-raw", "echo-bus"], help=argparse.SUPPRESS)
    p.add_argument("--connect", help=argparse.SUPPRESS)
    p.add_argument("--ids", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.role == "echo-raw":
        return echo_raw(args.connect, args.ids.split(","))
    if args.role == "echo-bus":
        with asyncio.Runner(loop_factory=loop_factory()) as runner:
            return runner.run(echo_bus(args.connect, args.ids.split(",")))
    load = os.getloadavg()[0]
    out: dict[str, object] = {"robots": args.robots, "placement": args.placement}
    for kind in ("raw", "bus"):
        rounds = [measure(kind, args.robots, args.ticks, args.placement)
                  for _ in range(args.rounds)]
        out[kind] = {"median": statistics.median(rounds), "min": min(rounds),
                     "max": max(rounds)}
    out["load"] = round((load + os.getloadavg()[0]) / 2, 2)
    if args.json:
        print(json.dumps(out))
        return None
    for kind in ("raw", "bus"):
        r = out[kind]
        assert isinstance(r, dict)
        print(f"null tick, {kind:3}, {args.robots} echoes ({args.placement}): "
              f"{r['median']:7.1f} sim s / wall s (range {r['min']:.1f}-{r['max']:.1f})")
    print(f"load {out['load']} on {os.cpu_count()} CPUs")
    return None


if __name__ == "__main__":
    main()
