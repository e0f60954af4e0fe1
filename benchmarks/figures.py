"""How ``run_all`` reads each benchmark: run it as a program, pick its figures, judge them.

One function per benchmark program takes a :class:`Runner` and returns its :class:`Figure` s
(and optionally a markdown block for ``RESULTS.md``). A benchmark's own output format (its
``--json`` where it has one, else its printed lines) is read here and nowhere else, so a change
to a benchmark's output shows up as a failed figure with a reason, not as a wrong number.
"""

from __future__ import annotations

import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

__all__ = ["BENCHMARKS", "Figure", "Runner"]


@dataclass
class Figure:
    """One measured figure: the median of its rounds, their spread, its target."""

    benchmark: str
    name: str
    values: list[float] | None
    unit: str = ""
    target: str = ""
    #: ``value >= goal`` (``at_least``) or ``value <= goal``; no goal: informational.
    goal: float | None = None
    at_least: bool = True
    loads: list[float] = field(default_factory=list)
    note: str = ""

    @property
    def value(self) -> float | None:
        """The median of the rounds."""
        return statistics.median(self.values) if self.values else None

    @property
    def met(self) -> bool | None:
        """Whether the median meets the goal (None: no goal, or no value)."""
        if self.goal is None or self.value is None:
            return None
        return self.value >= self.goal if self.at_least else self.value <= self.goal

    def shown(self) -> str:
        """The value with its unit."""
        return "—" if self.value is None else f"{_num(self.value)}{self.unit}"

    def spread(self) -> str:
        """Lowest-highest of the rounds (and how many)."""
        if not self.values or len(self.values) < 2:
            return "—"
        return f"{_num(min(self.values))}-{_num(max(self.values))} (n={len(self.values)})"

    def met_text(self) -> str:
        """yes / NO / —."""
        return {True: "yes", False: "**NO**", None: "—"}[self.met]

    def load_text(self) -> str:
        """The load average seen around the rounds."""
        if not self.loads:
            return "—"
        return f"{min(self.loads):.1f}-{max(self.loads):.1f}"

    def to_dict(self) -> dict[str, Any]:
        """JSON-able, with the derived median and verdict."""
        return asdict(self) | {"value": self.value, "met": self.met}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Figure:
        """The figure :meth:`to_dict` wrote."""
        return cls(**{k: v for k, v in data.items() if k not in ("value", "met")})


def _num(x: float) -> str:
    return f"{x:,.0f}" if abs(x) >= 1000 else f"{x:.3g}" if abs(x) < 10 else f"{x:.1f}"


class Runner:
    """Runs benchmark programs from the repository root and records the load around them."""

    def __init__(self, root: Path, *, rounds: int, quick: bool,
                 scale_seeds: int | None = None) -> None:
        self.root = root
        self.rounds = rounds
        self.quick = quick
        #: Seeds of the scale table (default: ``rounds``): its growth exponents move by about
        #: 0.3 from seed to seed, more than any other figure from round to round.
        self.scale_seeds = scale_seeds or rounds
        self.loads: list[float] = []

    def program(self, module: str, *args: str, timeout: float = 3600) -> str:
        """``python -m module args`` to completion; its stdout (RuntimeError if it failed)."""
        self.loads.append(os.getloadavg()[0])
        proc = subprocess.run([sys.executable, "-m", module, *args], cwd=self.root,
                              capture_output=True, text=True, timeout=timeout)
        self.loads.append(os.getloadavg()[0])
        if proc.returncode != 0:
            raise RuntimeError(f"{module} exited {proc.returncode}: {proc.stderr[-500:]}")
        return proc.stdout

    def take_loads(self) -> list[float]:
        """The loads recorded since the last call."""
        loads, self.loads = [round(x, 2) for x in self.loads], []
        return loads


def _grep(text: str, pattern: str, what: str) -> float:
    found = re.search(pattern, text)
    if found is None:
        raise ValueError(f"no {what} in the output (pattern {pattern!r})")
    return float(found.group(1).replace(",", ""))


Result = tuple[list[Figure], str]


def bus(r: Runner) -> Result:
    """benchmarks.bus: its own rounds, ratios taken within each round; and issue #12's layout
    figures (routed and two-router against peer-to-peer, raw zenoh), also per round."""
    from benchmarks.bus import CASES, PINGS, paired, ratios

    size = ["--window", "0.5", "--reps", "2", "--pings", "300"] if r.quick else []
    out = r.program("benchmarks.bus", "--rounds", str(r.rounds), "--json", *size)
    record = json.loads(out.strip().splitlines()[-1])
    rounds = record["rounds"]
    per = [ratios({k: v for k, v in x.items() if k in CASES},
                  {k: v for k, v in x.items() if k in PINGS}) for x in rounds]
    loads = r.take_loads()
    targets = {"(c)/(b) msgs/s": (0.8, True, "≥ 0.8"), "(r)/(a) MB/s": (0.35, True, "≥ 0.35"),
               "(q)/(p) median round trip": (1.5, False, "≤ 1.5"),
               "(b)/(a) msgs/s": (None, True, "≈ 0.1 (the floor)")}
    figs = [Figure("bus", name, [x[name] for x in per], "", text, goal, up, loads)
            for name, (goal, up, text) in targets.items()]
    for case in CASES:
        figs.append(Figure("bus", case, [x[case]["msgs"] for x in rounds], " msg/s",
                           loads=loads))
    typed, floor = "(c) Bus, typed, async handler", "(b) raw zenoh + pydantic"
    figs.append(Figure("bus", "(c)/(b) subscriber CPU per message",
                       [paired(x[typed], x[floor], "cpu_us") for x in rounds], "",
                       "(reported)", loads=loads))
    return figs + layout_figures(record.get("layouts", []), loads), ""


#: Issue #12's layout figures: name → (goal, at least?, target text); no goal: reported only.
LAYOUT_GOALS: dict[str, tuple[float | None, bool, str]] = {
    "routed/peer msgs/s": (0.8, True, "≥ 0.8"),
    "routed/peer round trip": (2.0, False, "≤ 2"),
    "two-router/peer msgs/s": (None, True, "(reported)"),
    "two-router/peer round trip": (None, False, "(reported)"),
}


def layout_figures(layouts: list[dict[str, Any]], loads: list[float]) -> list[Figure]:
    """The layout ratios of ``benchmarks.bus --json``'s ``layouts`` (one entry per round),
    each the median of the per-round ratios; a run without layouts says so."""
    from benchmarks.bus import layout_ratios

    if not layouts:
        return [Figure("bus", "layouts", None, note="benchmarks.bus ran without layouts")]
    per = [layout_ratios(x) for x in layouts]
    return [Figure("bus", f"layout {name}", [x[name] for x in per], "x", text, goal, up, loads)
            for name, (goal, up, text) in LAYOUT_GOALS.items()]


@dataclass(frozen=True)
class RecorderRound:
    """What one ``benchmarks.recorder --json`` run printed, read."""

    ratios: dict[int, float]  #: camera_every → recorder / raw writer (median of pairs)
    bar: float | None  #: the scenarios' rate the recorder must hold (msgs/s)
    lost: float | None  #: the live recorder's dropped + invalid messages, if it ran


def read_recorder(out: str) -> RecorderRound:
    """One run's lines: the scenarios' rates (a list; what the bar is made of), a row per
    camera case, and the live recorder's line."""
    ratios: dict[int, float] = {}
    bar: float | None = None
    lost: float | None = None
    for line in out.strip().splitlines():
        row = json.loads(line)
        if not isinstance(row, dict):
            continue
        if "camera_every" in row:
            ratios[int(row["camera_every"])] = float(row["ratio_wall_median_of_pairs"])
            bar = float(row["peak_per_s"])
        elif "dropped" in row:
            lost = float(row["dropped"]) + float(row["invalid"])
    return RecorderRound(ratios, bar, lost)


def recorder(r: Runner) -> Result:
    """benchmarks.recorder: the recorder against a raw mcap writer, with and without camera, and
    a live recorder process fed at 20x the heaviest shipped scenario's rate (first round only:
    it runs every shipped scenario for that bar, which later rounds reuse)."""
    size = ["--messages", "30000", "--reps", "3"] if r.quick else ["--messages", "100000",
                                                                    "--reps", "3"]
    ratios: dict[int, list[float]] = {0: [], 1: []}
    bar: float | None = None
    lost: list[float] = []
    for _ in range(r.rounds):
        again = [] if bar is None else ["--bar", str(bar), "--live-seconds", "0"]
        got = read_recorder(r.program("benchmarks.recorder", "--json", *size, *again))
        for camera_every, ratio in got.ratios.items():
            ratios.setdefault(camera_every, []).append(ratio)
        bar = got.bar if got.bar is not None else bar
        lost += [] if got.lost is None else [got.lost]
    loads = r.take_loads()
    figures = [Figure("recorder", f"recorder / raw writer, {what}", ratios[k], "x", "≥ 0.8", 0.8,
                      True, loads) for k, what in ((0, "control traffic"), (1, "with camera"))]
    if lost:
        figures.append(Figure("recorder", f"live recorder fed 20x the heaviest scenario's "
                              f"{bar or 0:,.0f} msgs/s: dropped or invalid", lost, "", "0",
                              0.0, False, loads))
    return figures, ""


def physics(r: Runner) -> Result:
    """benchmarks.physics: World.step against bare pymunk."""
    size = ["--duration", "10", "--repeat", "2"] if r.quick else ["--duration", "60",
                                                                   "--repeat", "5"]
    values = [_grep(r.program("benchmarks.physics", *size), r"ratio b/a\s+([\d.]+)", "ratio b/a")
              for _ in range(r.rounds)]
    return [Figure("physics", "World.step / bare pymunk", values, "x", "≥ 0.2", 0.2, True,
                   r.take_loads())], ""


def world(r: Runner) -> Result:
    """benchmarks.world: sim s per wall s in each placement, and with 24 robots."""
    from world.scenarios import shipped_scenarios

    sim = "10" if r.quick else "30"
    cases: list[tuple[str, str, str, float | None, tuple[str, ...]]] = [
        ("3 robots, a process each", "process", "paper", 50.0, ()),
        # What an episode's observers (vision, the recorder) cost the world: it draws frames
        # and sends the truth only for a subscriber.
        ("3 robots, a process each, camera and truth watched", "process", "paper", None,
         ("--watched",)),
        ("3 robots sharing one process", "shared", "paper", None, ()),
        ("world and 3 robots in one process", "one", "paper", 100.0, ()),
        ("24 robots sharing one process", "shared", "swarm-24", 10.0, ()),
        ("24 robots, a process each", "process", "swarm-24", None, ()),
        # The container's agents hear each other through its LocalHub, not zenoh's thread:
        # what that is worth with 24 robots (the world's Senses never leave the process).
        ("world and 24 robots in one process", "one", "swarm-24", None, ())]
    figs, phases = [], []
    for name, placement, scenario, goal, flags in cases:
        path = str(shipped_scenarios()[scenario])
        runs = [json.loads(r.program("benchmarks.world", "--json", "--sim-seconds", sim,
                                     "--placement", placement, "--scenario", path, *flags))
                for _ in range(r.rounds)]
        figs.append(Figure("world", name, [x["rate"] for x in runs], "x real time",
                           f"≥ {goal:g}x" if goal else "", goal, True, r.take_loads()))
        last = runs[-1]["phases_ms"]
        phases.append(f"| {name} | " + " | ".join(str(last[k]) for k in last) + " |")
    from agents.simulator.timing import PHASES

    head = "| case | " + " | ".join(PHASES) + " |"
    table = "\n".join(["World's time per tick, ms (last round):", "", head,
                       "|---|" + "---|" * len(PHASES), *phases])
    return figs, table


def tick(r: Runner) -> Result:
    """benchmarks.tick: the null tick, the physical limit of the world's loop."""
    ticks = "500" if r.quick else "3000"
    figs = []
    for placement in ("process", "shared"):
        out = json.loads(r.program("benchmarks.tick", "--json", "--rounds", str(r.rounds),
                                   "--ticks", ticks, "--placement", placement))
        loads = r.take_loads()
        for kind, what in (("raw", "raw zenoh"), ("bus", "Bus")):
            x = out[kind]
            figs.append(Figure("tick", f"null tick, 3 echoes ({placement}), {what}",
                               [x["min"], x["median"], x["max"]], "x real time", loads=loads,
                               note="" if kind == "bus" or placement == "shared" else
                               "the physical limit: a tick's round trip through the router"))
    return figs, ""


def vision(r: Runner) -> Result:
    """benchmarks.vision: pose error and time per frame."""
    size = ["--scenes", "60"] if r.quick else []
    outs = [r.program("benchmarks.vision", *size) for _ in range(r.rounds)]
    loads = r.take_loads()
    err = [_grep(o, r"box position error\s+mean ([\d.]+)", "box error") for o in outs]
    est = [_grep(o, r"estimate median ([\d.]+) ms", "estimate time") for o in outs]
    return [Figure("vision", "box position error, mean", err, " units", "≤ 1", 1.0, False,
                   loads),
            Figure("vision", "estimate per frame, median", est, " ms", loads=loads)], ""


def learner(r: Runner) -> Result:
    """benchmarks.learner: one full decision."""
    size = ["--states", "300"] if r.quick else ["--states", "600"]
    values = [_grep(r.program("benchmarks.learner", *size), r"decision \(full\)\s+median\s+"
                    r"([\d.]+) ms", "decision time") for _ in range(r.rounds)]
    return [Figure("learner", "decision (GA + Q + arbitration), median", values, " ms",
                   "≤ 2 ms", 2.0, False, r.take_loads())], ""


def episodes(r: Runner) -> Result:
    """benchmarks.episodes: the paper's scenario over several seeds."""
    seeds = "2" if r.quick else "5"
    out = r.program("benchmarks.episodes", "--scenario", "paper", "--seeds", seeds)
    row = next(line for line in out.splitlines() if line.startswith("| paper"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    ok, runs = (int(x) for x in cells[1].split("/"))
    loads = r.take_loads()
    return [Figure("episodes", f"paper: episodes reaching the goal (of {runs})", [float(ok)],
                   "", f"{runs}", float(runs), True, loads),
            Figure("episodes", "paper: median wall time", [float(cells[4])], " s",
                   loads=loads)], ""


def scale(r: Runner) -> Result:
    """benchmarks.scale: the scale table, one round per seed (1, 2, … ``r.scale_seeds``; quick: 3
    and 6 robots).

    The growth exponents are taken within each seed's episodes (the same seed for every N and
    placement) and reported as the median over the seeds with their spread: one episode per N
    moves with its seed's rounds and the load of its minutes."""
    from benchmarks.scale import table

    robots = ["3", "6"] if r.quick else ["3", "6", "12", "24"]
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in range(1, r.scale_seeds + 1):
            path = Path(tmp) / f"scale-{seed}.json"
            r.program("benchmarks.scale", "--robots", *robots, "--seed", str(seed), "--json",
                      str(path))
            rows += json.loads(path.read_text())
    loads = r.take_loads()
    seeds = list(dict.fromkeys(x["seed"] for x in rows))
    figs = []
    for placement in ("process", "shared"):
        mine = [x for x in rows if x["placement"] == placement]
        good = [x for x in mine if x["success"]]
        figs.append(Figure("scale", f"episodes reaching the goal, {placement}",
                           [float(len(good))], "", str(len(mine)), float(len(mine)), True,
                           loads))

        for key, what in (("msgs_per_sim_s", "messages per sim s"),
                          ("wall_per_round_s", "wall time per round")):
            figs.append(Figure("scale", f"growth of {what} with N, {placement} (k of N^k)",
                               _per_seed(good, seeds, key), "", "≤ 1 (linear)", 1.0, False,
                               loads))
        # Not a goal of its own: what the machine spends per sim second, all processes, which
        # is what the wall time per round follows once the cores are full.
        figs.append(Figure("scale", f"growth of CPU per sim s with N, {placement} (k of N^k)",
                           _per_seed(good, seeds, "cpu_per_sim_s"), "", loads=loads))
    return figs, table(rows)


def _per_seed(rows: list[dict[str, Any]], seeds: list[int], key: str) -> list[float] | None:
    """The growth exponent of ``key`` within each seed's rows (None when no seed has one)."""
    from benchmarks.scale import growth

    ks = [k for seed in seeds
          if (k := growth([x for x in rows if x["seed"] == seed], key)) is not None]
    return ks or None


BENCHMARKS: dict[str, Callable[[Runner], Result]] = {
    "bus": bus, "recorder": recorder, "physics": physics, "world": world, "tick": tick,
    "vision": vision, "learner": learner, "episodes": episodes, "scale": scale,
}
