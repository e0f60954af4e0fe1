"""The scale table: whole episodes with N = 3, 6, 12, 24 robots, in both placements.

For each N and placement it runs ``boxpush run SCENARIO --speed max --placement P --json``
(``paper`` for 3 robots, ``swarm-N`` otherwise) and reads:

* from the summary: success, wall time, sim time, rounds to the goal;
* from ``/proc``, sampled four times a second while the run lasts: CPU seconds and resident
  memory of every process of the run (found by its ``--run NAME`` / the router's endpoint). CPU
  is counted *while the world steps*, from its first to its last logged ``Sense`` (start-up,
  ~1 s of imports per process, would otherwise be most of a 3-robot run's CPU and flatten the
  growth): the cores each agent used (a container's CPU is shared out over its agents), the
  CPU seconds of all of them per sim second, and memory of all processes at peak;
* from the run's MCAP: messages per second through the router (every message crosses it once on
  its way to the recorder), and the learner's answer time, from each ``StrategyRequest`` sent to
  its ``Advice`` sent (header wall times of the same term and round).

Growth with N is given as the exponent k of ``value ~ N^k`` between the smallest and largest N
(k <= 1: no worse than linear).

    python -m benchmarks.scale [--robots 3 6 12 24] [--placements process shared] [--json F]
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

from protocol.bus.transport import free_loopback_endpoint

ROOT = Path(__file__).resolve().parent.parent
_TICK = os.sysconf("SC_CLK_TCK")
_PAGE = os.sysconf("SC_PAGE_SIZE")


def scenario_for(n: int) -> str:
    """The shipped scenario of an N-robot team."""
    return "paper" if n == 3 else f"swarm-{n}"


class ProcSampler:
    """CPU seconds and peak memory of every process whose command line names the run."""

    def __init__(self, needles: tuple[str, ...]) -> None:
        self._needles = needles
        self.cpu: dict[int, tuple[str, float]] = {}  # pid → (name, CPU s at last sample)
        #: (time.time(), CPU s of each process seen so far) at each sample: CPU over a window
        self.history: list[tuple[float, dict[int, float]]] = []
        self.peak_rss = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True)

    def __enter__(self) -> ProcSampler:
        self._thread.start()
        return self

    def __exit__(self, *_: object) -> None:
        self._stop.set()
        self._thread.join()

    def _loop(self) -> None:
        while not self._stop.wait(0.25):  # a sampling period, not synchronisation
            rss = 0
            for pid, name, cpu, mem in self._scan():
                self.cpu[pid] = (name, cpu)
                rss += mem
            self.history.append((time.time(), {p: c for p, (_, c) in self.cpu.items()}))
            self.peak_rss = max(self.peak_rss, rss)

    def cpu_between(self, start: float, end: float) -> dict[int, tuple[str, float]] | None:
        """Per process (name, CPU seconds) between two ``time.time()`` instants (linear between
        samples), or None when the samples do not cover the window."""
        h = self.history
        if len(h) < 2 or start < h[0][0] or end > h[-1][0] or end <= start:
            return None
        return {pid: (name, _at(h, pid, end) - _at(h, pid, start))
                for pid, (name, _) in self.cpu.items()}

    def _scan(self) -> list[tuple[int, str, float, int]]:
        found = []
        for entry in os.scandir("/proc"):
            if not entry.name.isdigit():
                continue
            try:
                args = Path(entry.path, "cmdline").read_bytes().split(b"\0")
                text = " ".join(a.decode(errors="replace") for a in args)
                if not any(n in text for n in self._needles):
                    continue
                stat = Path(entry.path, "stat").read_text().rsplit(")", 1)[1].split()
                cpu = (int(stat[11]) + int(stat[12])) / _TICK
                found.append((int(entry.name), process_name(text), cpu, int(stat[21]) * _PAGE))
            except (OSError, IndexError, ValueError):
                continue  # the process ended meanwhile
        return found


def _at(history: list[tuple[float, dict[int, float]]], pid: int, t: float) -> float:
    """Process ``pid``'s CPU seconds at ``t``, interpolated between the samples around it (0
    before it was first seen; its last figure after it ended)."""
    for (t0, c0), (t1, c1) in itertools.pairwise(history):
        if t0 <= t <= t1:
            a, b = c0.get(pid, 0.0), c1.get(pid, c0.get(pid, 0.0))
            return a + (b - a) * ((t - t0) / (t1 - t0) if t1 > t0 else 0.0)
    raise ValueError("t outside the samples")


def process_name(cmdline: str) -> str:
    """``robot-2``, ``world``, ``router``, ``supervisor`` or ``container:robot-1,…``."""
    if "agents.runtime.router" in cmdline:
        return "router"
    if "agents.runtime.container" in cmdline:
        ids = [part.split()[0] for part in cmdline.split("--id ")[1:]]
        return "container:" + ",".join(ids)
    if "agents.runtime.process" in cmdline and "--id " in cmdline:
        return cmdline.split("--id ", 1)[1].split()[0]
    return "supervisor"


def cpu_per_agent(cpu: dict[int, tuple[str, float]], wall: float) -> dict[str, float]:
    """Mean cores used by each agent (robots averaged: ``robot``), the router, the supervisor."""
    totals: dict[str, list[float]] = defaultdict(list)
    for name, seconds in cpu.values():
        members = name.split(":", 1)[1].split(",") if name.startswith("container:") else [name]
        for member in members:
            kind = "robot" if member.startswith("robot-") else member
            totals[kind].append(seconds / len(members) / wall)
    return {k: round(statistics.fmean(v), 3) for k, v in sorted(totals.items())}


def from_log(path: Path, span: float) -> dict[str, Any]:
    """Messages per wall second of the episode and the learner's answer times, from the MCAP."""
    from mcap.reader import make_reader

    requests: dict[tuple[int, int], float] = {}
    answers: list[float] = []
    count = 0
    first: tuple[int, float] | None = None  # (log time ns, sim time) of the first Sense
    last: tuple[int, float] | None = None  # and of the last
    with path.open("rb") as f:
        for schema, _channel, message in make_reader(f).iter_messages(log_time_order=False):
            count += 1
            name = schema.name if schema is not None else ""
            if name == "Sense":
                sense = (message.log_time, float(json.loads(message.data)["header"]["sim_time"]))
                first = sense if first is None or sense < first else first
                last = sense if last is None or sense > last else last
            if name not in ("StrategyRequest", "Advice"):
                continue
            msg = json.loads(message.data)
            key, sent = (msg["term"], msg["round"]), msg["header"]["wall_time"]
            if name == "StrategyRequest":
                requests.setdefault(key, sent)
            elif key in requests:
                answers.append(1000.0 * (sent - requests.pop(key)))
    return {"messages": count, "msgs_per_s": round(count / span) if span else None,
            "decision_ms": round(statistics.median(answers), 2) if answers else None,
            "stepping": None if first is None or last is None or last[1] <= first[1] else
            (first[0] / 1e9, last[0] / 1e9, last[1] - first[1])}


def run_one(n: int, placement: str, seed: int, folder: Path) -> dict[str, Any]:
    """One episode of N robots in ``placement``: its row of the table."""
    name = f"scale-{n}-{placement}-{os.getpid()}"
    endpoint = free_loopback_endpoint()
    out = folder / f"{name}.mcap"
    cmd = [sys.executable, "-m", "agents.cli", "run", scenario_for(n), "--seed", str(seed),
           "--json", "--speed", "max", "--placement", placement, "--listen", endpoint,
           "--run", name, "--out", str(out)]
    load = os.getloadavg()[0]
    began = time.monotonic()
    with ProcSampler((f"--run {name}", f"--listen {endpoint}")) as sampler:
        proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=3600)
    elapsed = time.monotonic() - began
    try:
        summary: dict[str, Any] = json.loads(proc.stdout)
    except json.JSONDecodeError:
        summary = {"success": False, "reason": proc.stderr.strip()[-300:]}
    wall = float(summary.get("wall_time") or elapsed)
    sim = float(summary.get("time_to_goal") or summary.get("sim_time") or 0.0)
    row: dict[str, Any] = {
        "robots": n, "placement": placement, "scenario": scenario_for(n), "seed": seed,
        "success": bool(summary.get("success")), "reason": summary.get("reason", ""),
        "wall_s": round(wall, 1), "sim_s": round(sim, 1),
        "sim_per_wall": round(sim / wall, 2) if wall else None,
        "rounds": summary.get("rounds"),
        "wall_per_round_s": round(wall / summary["rounds"], 2) if summary.get("rounds") else None,
        "processes": len(sampler.cpu), "memory_mb": round(sampler.peak_rss / 1e6),
        "load": round((load + os.getloadavg()[0]) / 2, 2),
    }
    stepping = None
    if out.exists():
        row |= from_log(out, wall)
        row["msgs_per_sim_s"] = round(row["messages"] / sim) if sim else None
        stepping = row.pop("stepping")
    cpu = None if stepping is None else sampler.cpu_between(stepping[0], stepping[1])
    if stepping is not None and cpu is not None:
        began_at, ended_at, sim_span = stepping
        row["cores"] = cpu_per_agent(cpu, ended_at - began_at)
        row["cpu_per_sim_s"] = round(sum(c for _, c in cpu.values()) / sim_span, 3)
    else:  # no log, or the world never stepped: the whole run, start-up included
        row["cores"] = cpu_per_agent(sampler.cpu, elapsed)
    return row


def growth(rows: list[dict[str, Any]], key: str) -> float | None:
    """The exponent k of ``key ~ N^k`` between the smallest and largest N of ``rows``."""
    good = sorted((int(r["robots"]), float(r[key])) for r in rows if r.get(key))
    if len(good) < 2 or good[0][0] == good[-1][0]:
        return None
    (n0, v0), (n1, v1) = good[0], good[-1]
    return round(math.log(v1 / v0) / math.log(n1 / n0), 2)


GROWTH_KEYS = ("wall_s", "sim_per_wall", "msgs_per_s", "msgs_per_sim_s", "cpu_per_sim_s",
               "memory_mb", "decision_ms", "rounds", "wall_per_round_s")


def table(rows: list[dict[str, Any]]) -> str:
    """The markdown table, then how each figure grows with N per placement."""
    head = ("| N | placement | seed | success | wall s | sim s | sim s / wall s | msgs/s (router) "
            "| msgs / sim s | CPU s / sim s "
            "| cores: world, vision, learner, recorder, router, per robot | memory MB "
            "| learner answer ms | rounds | wall s / round | load |")
    lines = [head, "|" + "---|" * head.count(" | ") + "---|"]
    for r in rows:
        c = r["cores"]
        cores = ", ".join(f"{c.get(k, 0):.2f}" for k in
                          ("world", "vision", "learner", "recorder", "router", "robot"))
        lines.append(
            f"| {r['robots']} | {r['placement']} | {r.get('seed', '')} "
            f"| {'yes' if r['success'] else 'NO'} "
            f"| {r['wall_s']} | {r['sim_s']} | {r['sim_per_wall']} | {r.get('msgs_per_s')} "
            f"| {r.get('msgs_per_sim_s')} | {r.get('cpu_per_sim_s')} | {cores} "
            f"| {r['memory_mb']} "
            f"| {r.get('decision_ms')} | {r['rounds']} | {r['wall_per_round_s']} "
            f"| {r['load']} |")
    lines += ["", "Growth with N (exponent k of value ~ N^k, smallest to largest N of one seed's "
              "episodes; k <= 1 is no worse than linear):", ""]
    lines.append("| placement | seed | " + " | ".join(GROWTH_KEYS) + " |")
    lines.append("|---|---|" + "---|" * len(GROWTH_KEYS))
    for placement in dict.fromkeys(r["placement"] for r in rows):
        for seed in dict.fromkeys(r.get("seed") for r in rows):
            mine = [r for r in rows if r["placement"] == placement and r.get("seed") == seed
                    and r["success"]]
            lines.append(f"| {placement} | {seed} | "
                         + " | ".join(str(growth(mine, k)) for k in GROWTH_KEYS) + " |")
    return "\n".join(lines)


def run(robots: list[int], placements: list[str], seed: int) -> list[dict[str, Any]]:
    """Every row, one episode at a time (each is many processes on a small machine)."""
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in robots:
            for placement in placements:
                row = run_one(n, placement, seed, Path(tmp))
                print(f"N={n} {placement}: {'ok' if row['success'] else 'FAILED'} "
                      f"wall {row['wall_s']} s, {row['sim_per_wall']}x, load {row['load']}",
                      file=sys.stderr, flush=True)
                rows.append(row)
    return rows


def main(argv: list[str] | None = None) -> None:
    """Run the table and print it (``--json F``: also write the rows)."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robots", type=int, nargs="+", default=[3, 6, 12, 24])
    p.add_argument("--placements", nargs="+", choices=["process", "shared"],
                   default=["process", "shared"])
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--json", type=Path, help="write the rows to this file")
    args = p.parse_args(argv)
    rows = run(args.robots, args.placements, args.seed)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))
    print(table(rows))


if __name__ == "__main__":
    main()
