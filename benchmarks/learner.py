"""How long one learner decision takes, next to a bare numpy evaluation of the same GA budget.

    python benchmarks/learner.py [--states 2000] [--seed 0] [--obstacles]
    python -m benchmarks.learner ...          (the same)

A *decision* is ``agents.learner.decide.decide``: planner, GA to its generation cap (population
10, 50 generations: 510 fitness evaluations), Q lookup, model predictions and arbitration.
The *baseline* evaluates eq. 4 straight from ``world.geometry`` (``net_wrench``, ``spread_area``)
for the same 10 x 51 individuals, one call per generation as a plain numpy GA would, and does
nothing else: no selection, crossover or mutation. Target: decision median <= 2 ms.
The lookup tables are built once per geometry; that cold start is reported on its own.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path

if not __package__:
    # Run as a file, Python puts benchmarks/ first on sys.path, and benchmarks/world.py would
    # shadow the ``world`` package: search from the repository root instead.
    sys.path[0] = str(Path(__file__).resolve().parent.parent)

import numpy as np

from agents.learner import ga
from agents.learner.decide import TaskState, decide
from agents.learner.knowledge import KnowledgeBase
from agents.learner.params import LearnerParams
from world.paths import Rect

SIZE, RADIUS, FORCE, ARENA = (60.0, 40.0), 10.0, 50.0, (400.0, 400.0)
ROBOTS = ("robot-1", "robot-2", "robot-3")


def random_states(n: int, seed: int, obstacles: bool) -> list[TaskState]:
    """Random box poses and goals in the paper's arena (optionally with two obstacles)."""
    rng = np.random.default_rng(seed)
    blocks = (Rect(200.0, 200.0, 20.0, 60.0), Rect(100.0, 300.0, 30.0, 15.0))
    states = []
    for i in range(n):
        bx, by, gx, gy = rng.uniform(40, 360, 4).tolist()
        states.append(TaskState(box=(bx, by, float(rng.uniform(-3, 3))), box_size=SIZE,
                                goal=(gx, gy), robots=ROBOTS, robot_radius=RADIUS,
                                max_force=FORCE, arena=ARENA,
                                obstacles=blocks if obstacles else (), term=1, round=i))
    return states


def experienced_kb(params: LearnerParams, seed: int) -> KnowledgeBase:
    """A knowledge base with Q values and visits everywhere, like one after a long run, and the
    robots standing at contacts of the last round (so every proposal's walk is counted)."""
    rng = np.random.default_rng(seed)
    fresh = KnowledgeBase.fresh(params)
    return KnowledgeBase(rng.normal(0, 5, fresh.shape), rng.integers(0, 20, fresh.shape),
                         fresh.dynamics, fresh.arbiter,
                         formation=tuple(rng.random(len(ROBOTS)).tolist()))


def timed(fn: Callable[[], object]) -> float:
    start = time.perf_counter_ns()
    fn()
    return (time.perf_counter_ns() - start) / 1e6


def baseline(state: TaskState, params: LearnerParams, rng: np.random.Generator) -> None:
    """Eq. 4 via world.geometry for 10 individuals x (generations + 1), nothing else."""
    dx, dy = state.goal[0] - state.box[0], state.goal[1] - state.box[1]
    c, s = math.cos(state.box[2]), math.sin(state.box[2])
    toward = np.array([c * dx + s * dy, -s * dx + c * dy])
    toward /= max(float(np.linalg.norm(toward)), 1e-12)
    shape = (params.ga.population, len(state.robots))
    for _ in range(params.ga.generations + 1):
        ga.reference_fitness(rng.random(shape), rng.uniform(-math.pi, math.pi, shape), SIZE,
                             RADIUS, FORCE, toward, params.ga, params.push_cone)


def summary(name: str, times: list[float]) -> tuple[float, float]:
    med, p90 = statistics.median(times), float(np.percentile(times, 90))
    print(f"{name:<28} median {med:7.3f} ms   p90 {p90:7.3f} ms   (n={len(times)})")
    return med, p90


def main() -> None:
    """Run the benchmark and print the medians, p90s and their ratio."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--states", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--obstacles", action="store_true", help="two obstacles in the arena")
    args = ap.parse_args()
    params = LearnerParams()
    kb = experienced_kb(params, args.seed)
    states = random_states(args.states, args.seed, args.obstacles)
    cold = timed(lambda: decide(states[0], kb, params, args.seed))
    print(f"cold start (tables + strategy catalogue, once per geometry): {cold:.1f} ms")
    decisions = [timed(partial(decide, s, kb, params, args.seed)) for s in states]
    rng = np.random.default_rng(args.seed)
    fewer = states[:max(200, len(states) // 5)]  # the baseline is ~10x slower
    bare = [timed(partial(baseline, s, params, rng)) for s in fewer]
    med_d, _ = summary("decision (full)", decisions)
    med_b, _ = summary("baseline (eq. 4 only, 510x)", bare)
    print(f"ratio decision/baseline: {med_d / med_b:.2f}   target: decision median <= 2 ms "
          f"({'met' if med_d <= 2.0 else 'NOT met'})")


if __name__ == "__main__":
    main()
