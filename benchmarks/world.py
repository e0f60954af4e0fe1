"""How fast the world runs at ``--speed max`` with N scripted robots, in each placement.

Starts a real router, the ``world`` agent and N ``agents.standins:ScriptedRobot`` agents on
loopback, follows the world's heartbeat (its sim time and where its time went, 5 Hz wall) and
reports sim seconds per wall second. Placements (``--placement``):

* ``process``: the world and every robot its own process (the default of ``boxpush run``);
* ``shared``: the world's process, and one container with all the robots;
* ``one``: one container with the world and the robots (no router hop between them).

The physics alone is measured in the same run, side by side, by stepping ``World`` in this
process with the same kind of commands. ``--trace`` then follows one stretch of ticks across the
processes: when the world sent each robot its ``Sense``, when each robot sent its ``Drive``, and
when the next tick began (each header's wall time; one machine, one clock).

The world draws camera frames and sends ground truth only while someone subscribes to them (in an
episode the vision agent and the recorder always do); here nobody does, unless ``--watched``: then
this process subscribes to both and drops what it gets, so the world pays for making and sending
them, as in an episode, but nobody pays for reading them.

    python -m benchmarks.world [--sim-seconds 60] [--scenario F] [--placement P] [--watched]
                               [--trace TICKS]

(Run it as a module: as a script, its own name would shadow the ``world`` package.)
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import math
import os
import shlex
import statistics
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from agents.runtime.lifetime import PARENT_ENV
from agents.simulator.timing import PHASES
from protocol import messages as m
from protocol import topics as t
from protocol.bus.bus import Bus
from protocol.bus.transport import TransportConfig, ZenohTransport, free_loopback_endpoint
from world.scenario import load_scenario
from world.scenarios import shipped_scenarios

ROOT = Path(__file__).resolve().parent.parent
PLACEMENTS = ("process", "shared", "one")
RUN = "bench-world"
#: Sim seconds skipped at the start (imports, caches, the first frames).
WARMUP_S = 2.0
#: The shortest measured stretch in wall seconds, whatever ``--sim-seconds`` says: the rate is
#: read from the world's 5 Hz heartbeats, and a fast placement on an idle machine runs 30 sim s
#: in a tenth of a second, between two of them.
MIN_WALL_S = 2.0


def spawn(args: list[str]) -> subprocess.Popen[bytes]:
    """``python -m args`` in its own session; it dies with this process (parent-death signal)."""
    env = {**os.environ, PARENT_ENV: str(os.getpid())}
    return subprocess.Popen([sys.executable, "-m", *args], cwd=ROOT, start_new_session=True,
                            stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, env=env)


def agent_args(scenario: Path, endpoint: str, robots: list[str]) -> list[list[str]]:
    """The argument lists of the world and of every robot."""
    common = ["--run", RUN, "--connect", endpoint, "--scenario", str(scenario), "--seed", "1"]
    world = ["world", "--id", "world", "--speed", "max", *common,
             "--param", f"expect={','.join(robots)}"]
    return [world, *(["agents.standins:ScriptedRobot", "--id", r, *common] for r in robots)]


def start_agents(placement: str, members: list[list[str]]
                 ) -> dict[str, subprocess.Popen[bytes]]:
    """The processes of ``placement`` (see the module docstring), each by what it runs: an
    agent's id, or ``container of A..B`` (for error messages)."""
    def container(group: list[list[str]]) -> tuple[str, subprocess.Popen[bytes]]:
        flags = [a for member in group for a in ("--member", shlex.join(member))]
        ids = [_id(member) for member in group]
        return (f"container of {ids[0]}..{ids[-1]}",
                spawn(["agents.runtime.container", *flags]))

    def alone(member: list[str]) -> tuple[str, subprocess.Popen[bytes]]:
        return _id(member), spawn(["agents.runtime.process", *member])

    if placement == "process":
        return dict(alone(a) for a in members)
    if placement == "shared":
        return dict([alone(members[0]), container(members[1:])])
    return dict([container(members)])


def _id(member: list[str]) -> str:
    return member[member.index("--id") + 1]


@dataclass
class Marks:
    """The world's heartbeats: (wall time, sim time, info) each."""

    beats: list[tuple[float, float, dict[str, Any]]]

    def add(self, wall_time: float, sim_time: float, info: dict[str, Any], running: bool,
            sim_seconds: float) -> bool:
        """Take one heartbeat; True once the measured stretch is long enough: ``sim_seconds``
        past the warm-up and at least :data:`MIN_WALL_S` of wall time, or the world stopped
        running (its time limit) after the warm-up."""
        if not running:
            return bool(self.measured())
        self.beats.append((wall_time, sim_time, info))
        measured = self.measured()
        return (sim_time >= WARMUP_S + sim_seconds
                and measured[-1][0] - measured[0][0] >= MIN_WALL_S)

    def measured(self) -> list[tuple[float, float, dict[str, Any]]]:
        """The beats after the warm-up."""
        return [b for b in self.beats if b[1] >= WARMUP_S]

    def rate(self) -> float:
        """Sim seconds per wall second after the warm-up."""
        beats = self.measured()
        if len(beats) < 2 or beats[-1][0] <= beats[0][0]:
            raise RuntimeError(f"{len(beats)} heartbeat(s) of the world after its warm-up: "
                               "too few to give a rate (its time limit came too soon?)")
        return (beats[-1][1] - beats[0][1]) / (beats[-1][0] - beats[0][0])

    def phases_ms(self) -> dict[str, float]:
        """Mean milliseconds per tick of each of the world's phases, after the warm-up."""
        beats = self.measured()
        start, end = beats[0][2], beats[-1][2]
        ticks = max(1, int(end["tick"]) - int(start["tick"]))
        return {p: round((float(end[f"ms_{p}"]) - float(start[f"ms_{p}"])) / ticks, 3)
                for p in PHASES}


class AgentDied(RuntimeError):
    """A process of the measured run exited while the benchmark waited for it."""


#: Wall seconds between looks at the run's processes while waiting (a watchdog, not a sync).
WATCH_S = 0.5


async def wait_while_alive(done: asyncio.Event, procs: dict[str, subprocess.Popen[bytes]],
                  within: float, waiting_for: str) -> None:
    """Wait for ``done``; raise :class:`AgentDied` naming the first of ``procs`` to exit
    meanwhile (the world would otherwise wait for it, and this for the world, until
    ``within``), or ``TimeoutError`` after ``within`` wall seconds."""
    deadline = time.monotonic() + within
    while not done.is_set():
        dead = {name: p.returncode for name, p in procs.items() if p.poll() is not None}
        if dead:
            names = ", ".join(f"{n} (exit {code})" for n, code in dead.items())
            raise AgentDied(f"{names} exited while waiting for {waiting_for}")
        left = deadline - time.monotonic()
        if left <= 0:
            raise TimeoutError(f"no {waiting_for} within {within:g} s")
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(done.wait(), min(WATCH_S, left))


async def follow(bus: Bus, sim_seconds: float,
                 procs: dict[str, subprocess.Popen[bytes]] | None = None) -> Marks:
    """Collect the world's heartbeats until ``sim_seconds`` past the warm-up (failing at once
    if one of ``procs`` dies)."""
    marks = Marks([])
    done = asyncio.Event()

    # The world's own heartbeat (5 Hz wall) carries its sim time: following it, rather than
    # decoding every GroundTruth, keeps the measuring process from competing for the cores.
    def on_heartbeat(msg: m.Heartbeat) -> None:
        sim_time = msg.info.get("sim_time")
        if not isinstance(sim_time, float | int):
            return
        if marks.add(msg.header.wall_time, float(sim_time), dict(msg.info),
                     msg.state == "running", sim_seconds):
            done.set()

    sub = bus.subscribe(t.HEARTBEAT, on_heartbeat, id="world")
    await wait_while_alive(done, procs or {}, 900, f"{sim_seconds:g} sim s of the world")
    sub.close()
    return marks


async def trace(bus: Bus, robots: list[str], ticks: int,
                procs: dict[str, subprocess.Popen[bytes]] | None = None) -> dict[str, float]:
    """Medians over ``ticks`` ticks, in ms from the tick's first ``Sense``: the last Sense out,
    each robot's Drive out (first and last robot), and the next tick's first Sense."""
    senses: dict[int, list[float]] = {}
    drives: dict[int, list[float]] = {}
    done = asyncio.Event()

    def on_sense(msg: m.Sense) -> None:
        senses.setdefault(msg.tick, []).append(msg.header.wall_time)
        if len(senses) > ticks + 1:
            done.set()

    def on_drive(msg: m.Drive) -> None:
        drives.setdefault(msg.tick, []).append(msg.header.wall_time)

    subs = [bus.subscribe(t.SENSE, on_sense), bus.subscribe(t.DRIVE, on_drive)]
    await wait_while_alive(done, procs or {}, 300, f"{ticks} traced ticks")
    for sub in subs:
        sub.close()
    rows = []
    for tick in sorted(senses)[1:-1]:  # whole ticks only
        s, d, nxt = senses[tick], drives.get(tick, []), senses.get(tick + 1)
        if len(s) == len(robots) and len(d) == len(robots) and nxt:
            t0 = min(s)
            rows.append((max(s) - t0, min(d) - t0, max(d) - t0, min(nxt) - t0))
    names = ("senses out", "first drive out", "last drive out", "next tick")
    return {n: round(1000 * statistics.median(r[i] for r in rows), 3)
            for i, n in enumerate(names)} | {"ticks traced": len(rows)}


async def measure_processes(scenario: Path, sim_seconds: float, placement: str,
                            trace_ticks: int = 0, watched: bool = False) -> dict[str, Any]:
    """Run the world and its robots in ``placement``; the rate, the phases, maybe a trace."""
    endpoint = free_loopback_endpoint()
    router = spawn(["agents.runtime.router", "--listen", endpoint])
    assert router.stdout is not None
    router.stdout.readline()  # "ready …": the router listens
    count = load_scenario(scenario).robots.count
    robots = [f"robot-{i}" for i in range(1, count + 1)]
    procs = start_agents(placement, agent_args(scenario, endpoint, robots))
    transport = await asyncio.to_thread(ZenohTransport, TransportConfig(connect=(endpoint,)))
    bus = Bus(transport, RUN, "bench")
    if watched:
        for topic in (t.CAMERA, t.GROUND_TRUTH):
            bus.subscribe_raw(topic.pattern(RUN), lambda key, payload: None)
    load = os.getloadavg()[0]
    try:
        running = {"router": router} | procs
        marks = await follow(bus, sim_seconds, running)
        result: dict[str, Any] = {"rate": marks.rate(), "phases_ms": marks.phases_ms()}
        result["load"] = round((load + os.getloadavg()[0]) / 2, 2)
        if trace_ticks:
            result["trace_ms"] = await trace(bus, robots, trace_ticks, running)
    finally:
        bus.close()
        for p in [*procs.values(), router]:
            p.terminate()
        for p in [*procs.values(), router]:
            p.wait(10)
    return result


def measure_physics(scenario: Path, sim_seconds: float) -> float:
    """Sim seconds per wall second of ``World.step`` and every robot's sensing, in process."""
    from world.physics import DriveCommand, World
    from world.scenario import resolve

    world = World(resolve(load_scenario(scenario)))
    ticks = int(sim_seconds * 10)
    begin = time.perf_counter()
    for k in range(ticks):
        heading = 0.1 * k
        world.step({r: DriveCommand(30 * math.cos(heading + i), 30 * math.sin(heading + i))
                    for i, r in enumerate(world.robot_ids)})
        for r in world.robot_ids:
            world.sense(r)
    return world.sim_time / (time.perf_counter() - begin)


def main(argv: list[str] | None = None) -> None:
    """Measure and print (``--json``: one JSON object)."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sim-seconds", type=float, default=120.0)
    p.add_argument("--scenario", type=Path, default=shipped_scenarios()["paper"])
    p.add_argument("--placement", choices=PLACEMENTS, default="process")
    p.add_argument("--watched", action="store_true",
                   help="subscribe to the camera and ground truth, as an episode's observers do")
    p.add_argument("--trace", type=int, default=0, metavar="TICKS",
                   help="afterwards, trace this many ticks across the processes")
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    physics = measure_physics(args.scenario, min(args.sim_seconds, 60.0))
    full = asyncio.run(measure_processes(args.scenario, args.sim_seconds, args.placement,
                                         args.trace, args.watched))
    full["physics"] = physics
    if args.json:
        print(json.dumps(full))
        return
    print(f"physics + sensing alone, in process : {physics:8.1f} sim s / wall s")
    watched = " (watched)" if args.watched else ""
    print(f"world + robots, placement {args.placement:8}{watched}: {full['rate']:8.1f} "
          f"sim s / wall s ({full['rate'] / physics:.2f}x of physics alone; load {full['load']})")
    print("world's time per tick (ms): " + ", ".join(f"{k} {v}"
                                                      for k, v in full["phases_ms"].items()))
    if "trace_ms" in full:
        print("one tick across processes (ms from its first Sense, medians): "
              + ", ".join(f"{k} {v}" for k, v in full["trace_ms"].items()))


if __name__ == "__main__":
    main()
