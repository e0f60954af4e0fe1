"""One episode of the paper's system, start to summary: ``boxpush run`` (one machine) and one
host's share of ``boxpush launch`` (many) — the same code, planned by
:mod:`agents.system.launch_plan`.

Structured: each wait ("started, or interrupted?", then "finished, failed or interrupted?", with
the status line beside it) runs its parts in one :class:`asyncio.TaskGroup` through
:func:`first_of`, so the first to finish cancels the others and an error in any of them (the
status line's too) propagates instead of dying in a forgotten task. Whatever ends the wait, the
supervisor stops everything in ``finally``.
"""

from __future__ import annotations

import asyncio
import contextlib
import sys
import uuid
from collections.abc import Awaitable, Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

from agents.runtime.periodic import every
from agents.system.faults import FaultPlan
from agents.system.launch import Placement, Strategy, episode_spec
from agents.system.launch_plan import HostPlan
from agents.system.launch_run import wait_for_hosts
from agents.system.monitor import EpisodeMonitor, Progress, Summary
from agents.system.supervisor import Supervisor, SupervisorError
from protocol.log.mcap_reader import LogReadError
from protocol.log.sets import part_paths
from world.scenario import FaultEvent, ResolvedScenario

__all__ = ["EpisodeOptions", "episode_options", "first_of", "format_progress", "format_summary",
           "run_episode"]

#: Wall-clock period of the live status line.
STATUS_PERIOD_S = 0.5
#: Wall seconds the end of an episode waits for agents being restarted and a learner catching
#: up with the experiences it missed (so the log and the knowledge base miss nothing).
SETTLE_S = 20.0
#: Wall seconds the world's token may be gone (after it was up) before a host gives the episode
#: up: well past a cut link plus the routers' lease, so a host cut off for a while stays.
WORLD_GONE_S = 30.0


@dataclass(frozen=True)
class EpisodeOptions:
    """What ``boxpush run`` was asked to do."""

    scenario_path: Path
    #: The scenario with ``seed`` applied and every pose drawn (faults and notes come from it).
    resolved: ResolvedScenario
    seed: int
    speed: str
    run: str
    endpoint: str
    out: Path
    knowledge: Path | None = None
    json_output: bool = False
    #: Round-triggered faults (``boxpush chaos``).
    plans: tuple[FaultPlan, ...] = ()
    strategy: Strategy = "hybrid"
    #: ``process`` (one per agent) or ``shared`` (the robots in one container).
    placement: Placement = "process"
    #: This host's share of a launch file; None plans the old way (tests that build options).
    plan: HostPlan | None = None
    #: The live status line on stderr; None: unless the summary is JSON.
    status: bool | None = None

    @property
    def show_status(self) -> bool:
        """Whether the live status line is shown."""
        return self.status if self.status is not None else not self.json_output


def episode_options(plan: HostPlan, json_output: bool = False, status: bool | None = None,
                    strategy: Strategy = "hybrid") -> EpisodeOptions:
    """The options of running ``plan`` (one host's share of a launch file)."""
    return EpisodeOptions(
        scenario_path=plan.scenario_path, resolved=plan.resolved, seed=plan.seed,
        speed=plan.launch.speed, run=plan.launch.run, endpoint=plan.spec.endpoint, out=plan.out,
        knowledge=Path(plan.launch.knowledge) if plan.launch.knowledge else None,
        json_output=json_output, plan=plan, status=status, strategy=strategy,
        placement=plan.placement)


def format_progress(p: Progress) -> str:
    """The live status line."""
    dist = "—" if p.distance is None else f"{p.distance:6.1f}"
    return (f"t={p.sim_time:7.1f}s  phase={p.phase:<10} leader={p.leader or '—':<8} "
            f"term={p.term} round={p.round:<3} distance={dist}")


def format_summary(s: Summary) -> str:
    """The human-readable summary printed at the end."""
    def sec(v: float | None) -> str:
        return "—" if v is None else f"{v:.1f} s"

    lines = [
        f"{'SUCCESS' if s.success else 'FAILED'}: {s.reason}",
        f"  run {s.run} on {s.endpoint}, seed {s.seed}, scenario {s.scenario}, "
        f"strategy {s.strategy}",
        f"  box found at {sec(s.time_to_find)}, goal reached at {sec(s.time_to_goal)} "
        f"(sim), {s.rounds} rounds, wall {s.wall_time:.1f} s",
        f"  leaders {', '.join(s.leaders) or '—'} over {s.terms} term(s); choices "
        + (", ".join(f"{k}={v}" for k, v in sorted(s.choices.items())) or "—"),
        f"  log {s.mcap}",
    ]
    lines += [f"  fault: {f}" for f in s.faults]
    lines += [f"  note: {n}" for n in s.notes]
    return "\n".join(lines)


async def _status(monitor: EpisodeMonitor, stream: TextIO) -> None:
    tty = stream.isatty()
    last = ""

    def show() -> None:
        nonlocal last
        line = format_progress(monitor.progress)
        if tty:
            stream.write("\r" + line)
            stream.flush()
        else:
            key = f"{monitor.progress.phase}/{monitor.progress.leader}/{monitor.progress.round}"
            if key != last:
                stream.write(line + "\n")
                stream.flush()
                last = key

    await every(STATUS_PERIOD_S, show)


def _clear_old_parts(out: Path) -> None:
    """A new episode writing to ``out`` replaces an old log there, all of its parts: otherwise
    its recorder would write the old set's next part, and an old run would read as this one's
    beginning."""
    with contextlib.suppress(LogReadError):
        for part in part_paths(out):
            part.unlink()


async def _settle(supervisor: Supervisor, monitor: EpisodeMonitor) -> None:
    """Before stopping: every agent that is being restarted is back, none is still frozen by a
    fault that will resume it (a frozen recorder would miss everyone's last words), and the
    learner has taken in every experience (bounded by :data:`SETTLE_S`; a run that cannot
    settle still stops)."""
    with contextlib.suppress(TimeoutError):
        async with asyncio.timeout(SETTLE_S):
            await supervisor.until(lambda: not supervisor.restarting() and not supervisor.frozen())
            await monitor.learned_everything()


class _Finished(Exception):
    """Raised by the first of :func:`first_of`'s waits to end: it cancels the task group."""

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.name = name


async def world_gone(supervisor: Supervisor, grace: float = WORLD_GONE_S) -> None:
    """Return once the run's world, having been alive, has had no liveliness token for
    ``grace`` wall seconds; never if the run has no world.

    The world owns time and says when the episode ends; without it no ``Done`` and no time
    limit can reach this host. A learner's host that stopped hearing the team through a
    router after a cut link waited for one for ever (issue 12): now it ends, as failed.
    """
    worlds = [a.id for a in supervisor.spec.agents if a.kind == "world"]
    if not worlds:
        await asyncio.Event().wait()  # nothing to watch: never
    world = worlds[0]
    await supervisor.until(lambda: supervisor.alive(world))
    while True:
        await supervisor.until(lambda: not supervisor.alive(world))
        try:
            async with asyncio.timeout(grace):
                await supervisor.until(lambda: supervisor.alive(world))
        except TimeoutError:
            return


async def first_of(waits: Mapping[str, Callable[[], Awaitable[object]]]) -> str:
    """Run every wait in one task group; the name of the first to return (the rest are
    cancelled). An exception raised by any of them propagates (in an ``ExceptionGroup``)."""
    async def one(name: str, wait: Callable[[], Awaitable[object]]) -> None:
        await wait()
        raise _Finished(name)

    first = ""
    try:
        async with asyncio.TaskGroup() as group:
            for name, wait in waits.items():
                group.create_task(one(name, wait), name=name)
    except* _Finished as finished:
        first = str(finished.exceptions[0])  # two may end together: either is the first
    if not first:
        raise ValueError("first_of needs at least one wait")
    return first


async def run_episode(options: EpisodeOptions,
                      interrupted: asyncio.Event) -> tuple[int, dict[str, Any]]:
    """Start everything, follow the episode, stop everything; (exit code, summary)."""
    scenario = options.resolved.scenario
    options.out.parent.mkdir(parents=True, exist_ok=True)
    _clear_old_parts(options.out)
    plan = options.plan
    spec = plan.spec if plan is not None else episode_spec(
        options.run, options.endpoint, robots=scenario.robots.count,
        scenario=options.scenario_path, seed=options.seed, speed=options.speed,
        out=options.out, knowledge=options.knowledge, strategy=options.strategy,
        placement=options.placement, episode=uuid.uuid4().hex)
    summary = Summary(run=options.run, endpoint=options.endpoint, mcap=str(options.out),
                      seed=options.seed, scenario=str(options.scenario_path),
                      strategy=options.strategy)
    summary.notes += list(options.resolved.notes)
    log_dir = plan.log_dir if plan is not None else options.out.with_suffix(".logs")
    supervisor = (Supervisor(spec, log_dir) if plan is None
                  else Supervisor(spec, log_dir, host=plan.host))
    code = 1
    try:
        code = await _follow(options, supervisor, summary, interrupted)
    except* SupervisorError as failed:
        summary.reason = "; ".join(str(exc) for exc in failed.exceptions)
        code = 3
    finally:
        await supervisor.stop()
        summary.restarts = {a.id: supervisor.restarts(a.id) for a in spec.agents
                            if a.host in (supervisor.host, "")}
        summary.restarts["router"] = supervisor.router_restarts
    if not options.json_output:
        print(format_summary(summary))
    return code, summary.to_dict()


async def _start(supervisor: Supervisor, plan: HostPlan | None) -> None:
    """This host's router and agents, then (on a launch of many hosts) everyone else's."""
    await supervisor.start()
    if plan is not None and plan.remote:
        await wait_for_hosts(supervisor, plan, lambda line: print(line, file=sys.stderr))


async def _follow(options: EpisodeOptions, supervisor: Supervisor, summary: Summary,
                  interrupted: asyncio.Event) -> int:
    """Start the supervisor and follow the episode to its end; the exit code."""
    started = {"started": lambda: _start(supervisor, options.plan),
               "interrupted": interrupted.wait}
    if await first_of(started) != "started":
        summary.reason = "interrupted while starting"
        return 0
    assert supervisor.bus is not None
    faults = [e for e in options.resolved.events if isinstance(e, FaultEvent)]
    monitor = EpisodeMonitor(supervisor.bus, supervisor, summary, faults,
                             options.resolved.scenario.time_limit, options.plans)
    monitor.start()
    waits: dict[str, Callable[[], Awaitable[object]]] = {
        "finished": monitor.finished.wait, "failed": supervisor.failed.wait,
        "interrupted": interrupted.wait, "world gone": lambda: world_gone(supervisor)}
    if options.show_status:
        waits["status"] = lambda: _status(monitor, sys.stderr)
    try:
        first = await first_of(waits)
    finally:
        if options.show_status:
            sys.stderr.write("\n")
    if first == "world gone" and not monitor.finished.is_set():
        monitor.fail(f"the world has been gone for {WORLD_GONE_S:g} s")
    if interrupted.is_set():
        monitor.fail("interrupted")
        return 0
    code = 0 if summary.success else 1
    if supervisor.failed.is_set() and not monitor.finished.is_set():
        monitor.fail(supervisor.failure or "an agent failed")
        code = 1
    await _settle(supervisor, monitor)
    monitor.record_strikes()
    return code
