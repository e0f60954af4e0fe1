"""The actor runtime: an agent fills three hooks; the runtime owns everything else.

One agent is one OS process running one asyncio loop (unless a launch places several agents in
one process: :mod:`agents.runtime.container` runs each through :func:`live` over a view of one
shared session). The runtime opens the zenoh session (off the loop, so a signal during a slow
connect is still heard), builds the :class:`~protocol.bus.bus.Bus`,
calls ``setup``, and only then declares the agent's liveliness token: a token means "subscribed and
ready for traffic", which is the readiness barrier the supervisor waits on. Right after
``setup`` it publishes the agent's ``AgentParams`` (seed, scenario, effective parameters), so
that a log holds what a replay needs. A heartbeat task
publishes ``Heartbeat`` at ~5 Hz (more slowly in a large team: :mod:`protocol.liveness`) from
inside the loop, so a stuck loop goes quiet even while its token (held by zenoh's threads) stays
alive. Every typed subscription of an agent that knows
its run's team (from the scenario) is judged by a :class:`~protocol.bus.guard.Guard`: a message that
lies is refused and counted, and each heartbeat carries the bus's ``invalid``, ``refused`` and
``dropped`` totals (``bus_*``) beside the agent's own fields.

Exit codes: 0 when ``run`` returned or the process was asked to stop (SIGINT/SIGTERM); 1 when
``run``, ``setup`` or a subscription handler raised. ``teardown`` runs in every case.
"""

from __future__ import annotations

import asyncio
import functools
import logging
import os
import signal
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path
from typing import ClassVar

from agents.runtime.periodic import every
from protocol.bus.bus import Bus
from protocol.bus.guard import Guard
from protocol.bus.transport import Handle, Transport, TransportConfig, ZenohTransport
from protocol.liveness import BASE_PERIOD_S, heartbeat_period
from protocol.messages import AgentParams, Heartbeat
from protocol.topics import AGENT_PARAMS, HEARTBEAT

__all__ = ["OTHER_AGENTS", "RUNS_DIR", "Agent", "AgentOptions", "Lifecycle", "bus_info",
           "default_log", "live", "loop_factory", "open_transport", "period_of_team", "run_agent",
           "stop_on_signals", "team_of"]

log = logging.getLogger(__name__)

#: The agents of a run besides its robots: world, vision, learner and recorder.
OTHER_AGENTS = 4
#: Where a run's files go unless ``--out`` says otherwise (relative to the working directory).
RUNS_DIR = Path("runs")


def default_log(run: str) -> Path:
    """A run's log unless ``--out`` says otherwise; its other files (the knowledge base) sit
    beside it under the same stem."""
    return RUNS_DIR / f"{run}.mcap"


class Lifecycle(StrEnum):
    """The states the runtime gives every agent (``Heartbeat.state``; the values are the wire's)."""

    STARTING = "starting"  #: before ``setup`` finished
    RUNNING = "running"  #: ``run`` runs (unless the agent set a state of its own in ``setup``)


@dataclass(frozen=True)
class AgentOptions:
    """Everything an agent process is started with."""

    kind: str
    id: str
    run: str = "default"
    transport: TransportConfig = field(default_factory=TransportConfig)
    seed: int = 0
    scenario: Path | None = None
    speed: str = "max"
    out: Path | None = None
    params: dict[str, str] = field(default_factory=dict)


class Agent:
    """Base class of every agent: override ``setup``, ``run`` and ``teardown``.

    ``setup`` declares subscriptions and loads state; ``run`` is the agent's life (return =
    finished, raise = failed; the default waits until the process is told to stop);
    ``teardown`` must be idempotent and runs on success, failure and cancellation.
    """

    kind: ClassVar[str] = "agent"

    def __init__(self, options: AgentOptions) -> None:
        self.options = options
        self.id = options.id
        #: What the heartbeat says the agent is doing: a :class:`Lifecycle` value until the
        #: agent names states of its own (each kind's are an enum of its own, all plain str).
        self.state: str = Lifecycle.STARTING
        self._bus: Bus | None = None
        self._stop = asyncio.Event()

    @property
    def bus(self) -> Bus:
        """The agent's bus (available from ``setup`` on)."""
        if self._bus is None:
            raise RuntimeError("the bus exists only once the agent has started")
        return self._bus

    def attach(self, bus: Bus) -> None:
        """Use ``bus`` (e.g. over a MemoryTransport, for unit tests) instead of the runtime's."""
        self._bus = bus

    async def setup(self) -> None:
        """Declare subscriptions, load state. Runs before the liveliness token exists."""

    async def run(self) -> None:
        """The agent's behaviour. The default waits until the process is asked to stop."""
        await self._stop.wait()

    async def teardown(self) -> None:
        """Release what ``setup`` acquired; idempotent."""

    def heartbeat_info(self) -> dict[str, str | int | float | bool | None]:
        """Extra fields for the heartbeat (shown in the log and the status line)."""
        return {}

    def effective_params(self) -> dict[str, str]:
        """The parameters this agent runs with, as text: its ``--param``s by default; an agent
        with resolved defaults adds them (published once at start as ``AgentParams``)."""
        return dict(self.options.params)

    def params_message(self) -> AgentParams:
        """The ``AgentParams`` this agent publishes once, right after ``setup``."""
        o = self.options
        return AgentParams(agent=self.id, kind=self.kind, seed=o.seed,
                           scenario=str(o.scenario) if o.scenario else "",
                           params=self.effective_params())

    def request_stop(self) -> None:
        """Ask the agent to finish (``run`` sees :attr:`stopping`)."""
        self._stop.set()

    @property
    def stopping(self) -> asyncio.Event:
        """Set when the process has been asked to stop."""
        return self._stop

    @functools.cached_property
    def team(self) -> frozenset[str] | None:
        """The run's robot ids (:func:`team_of`), read from the scenario once per agent."""
        return team_of(self.options)

    @functools.cached_property
    def heartbeat_period(self) -> float:
        """This agent's heartbeat period (:func:`period_of_team`)."""
        return period_of_team(self.team)


def team_of(options: AgentOptions) -> frozenset[str] | None:
    """The run's robot ids, from the scenario's robot count (None without a scenario)."""
    if options.scenario is None:
        return None
    from world.scenario import load_scenario  # only agents with a scenario pay for the import

    count = load_scenario(options.scenario).robots.count
    return frozenset(f"robot-{i}" for i in range(1, count + 1))


def period_of_team(team: frozenset[str] | None) -> float:
    """The heartbeat period of an agent of a run with ``team``: the base one without a team (a
    probe, a tool), else the one of a run of the team and the other agents."""
    return BASE_PERIOD_S if team is None else heartbeat_period(len(team) + OTHER_AGENTS)


def _guard(team: frozenset[str] | None) -> Guard | None:
    """The refusal rules of an agent of a run with a team (it has the run's scenario); an agent
    started without one (a probe, a tool) does not know who owns what, so it has none."""
    return Guard(team) if team is not None else None


def bus_info(bus: Bus) -> dict[str, str | int | float | bool | None]:
    """The bus's totals for a heartbeat, and each topic with refusals by name."""
    stats = bus.statistics()
    total = stats.total()
    info: dict[str, str | int | float | bool | None] = {
        "bus_invalid": total.invalid, "bus_refused": total.refused, "bus_dropped": total.dropped}
    prefix = len(bus.prefix) + 1
    for key, counts in stats.topics.items():
        if counts.refused:
            info[f"refused:{key[prefix:]}"] = counts.refused
    return info


async def _heartbeat(agent: Agent, bus: Bus) -> None:
    period = agent.heartbeat_period

    def beat() -> None:
        bus.publish(HEARTBEAT, Heartbeat(agent=agent.id, kind=agent.kind, state=agent.state,
                                         period=period,
                                         info={**agent.heartbeat_info(), **bus_info(bus)}),
                    id=agent.id)

    await every(period, beat)  # until cancelled: it beats while the agent stops


def _params_to_recorder(agent: Agent, who: str, alive: bool) -> None:
    if alive and who == "recorder" and who != agent.id:
        agent.bus.publish(AGENT_PARAMS, agent.params_message(), id=agent.id)


def _fail(failure: asyncio.Future[BaseException], exc: BaseException) -> None:
    """Report the first failure of a background part of the agent (a handler, the heartbeat)."""
    if not failure.done():
        failure.set_result(exc)


def _start_heartbeat(agent: Agent, failure: asyncio.Future[BaseException]) -> asyncio.Task[None]:
    task = asyncio.create_task(_heartbeat(agent, agent.bus), name="heartbeat")

    def done(task: asyncio.Task[None]) -> None:
        # A heartbeat that died silently would make a healthy agent look hung: fail instead.
        if not task.cancelled() and (exc := task.exception()) is not None:
            _fail(failure, exc)

    task.add_done_callback(done)
    return task


async def open_transport(config: TransportConfig) -> ZenohTransport:
    """Open the zenoh session off the loop; if cancelled meanwhile, close it once it opens."""
    opening = asyncio.ensure_future(asyncio.to_thread(ZenohTransport, config))
    try:
        return await asyncio.shield(opening)
    except asyncio.CancelledError:
        # The thread cannot be stopped, and a session left open can hang the process at exit
        # (zenoh-python #434): wait for it (a connect fails or succeeds quickly) and close it.
        try:
            (await opening).close()
        except Exception as exc:  # stopping anyway; once per process, so say it and go on
            log.warning("stopped while connecting; the connection failed too: %r", exc)
        raise


def stop_on_signals(stop: Callable[[], None]) -> Callable[[], bool]:
    """Call ``stop`` on the first SIGINT/SIGTERM; the result tells whether one came.

    A second signal is only logged: it would otherwise cancel the shutdown itself, mid-teardown.
    """
    loop = asyncio.get_running_loop()
    signalled = False

    def on_signal() -> None:
        nonlocal signalled
        if signalled:
            log.info("already stopping")
            return
        signalled = True
        stop()

    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, on_signal)
    return lambda: signalled


async def _live(agent: Agent, failure: asyncio.Future[BaseException]) -> int:
    """Run one agent in its own process to completion; the return value is the exit code."""
    main = asyncio.current_task()
    assert main is not None

    def stop() -> None:
        agent.request_stop()
        main.cancel()

    signalled = stop_on_signals(stop)
    try:
        return await live(agent, failure)
    except asyncio.CancelledError:
        if signalled():
            return 0
        raise


async def live(agent: Agent, failure: asyncio.Future[BaseException],
               transport: Transport | None = None) -> int:
    """Run ``agent`` to completion: 0 when ``run`` returned, 1 when it or a handler failed.

    The agent's bus goes over ``transport`` when given (a container's view of its shared
    session), else over a zenoh session of its own, opened here. Cancellation (the process was
    asked to stop) stops the agent cleanly and propagates.
    """
    token: Handle | None = None
    tasks: list[asyncio.Future[None]] = []
    try:
        if transport is None:
            transport = await open_transport(agent.options.transport)
        agent._bus = Bus(transport, agent.options.run, agent.id,
                         on_error=lambda exc: _fail(failure, exc),
                         guard=_guard(agent.team))
        await agent.setup()
        # Before the token: whoever waits for the token (a recorder started first) has it;
        # and again when a recorder appears, as one started (or restarted) after this agent
        # would never hear it otherwise, and its log would lack what a replay needs.
        agent.bus.publish(AGENT_PARAMS, agent.params_message(), id=agent.id)
        agent.bus.watch_alive(lambda who, alive: _params_to_recorder(agent, who, alive))
        token = agent.bus.declare_alive()
        tasks.append(_start_heartbeat(agent, failure))
        agent.state = Lifecycle.RUNNING if agent.state == Lifecycle.STARTING else agent.state
        runner: asyncio.Future[None] = asyncio.ensure_future(agent.run())
        tasks.append(runner)
        waits: set[asyncio.Future[object]] = {runner, failure}  # type: ignore[arg-type]
        done, _ = await asyncio.wait(waits, return_when=asyncio.FIRST_COMPLETED)
        if failure in done:
            raise failure.result()
        runner.result()
        return 0
    except Exception:
        log.exception("agent %s failed", agent.id)
        return 1
    finally:
        await _shutdown(agent, tasks, token, transport)


async def _shutdown(agent: Agent, tasks: list[asyncio.Future[None]], token: Handle | None,
                    transport: Transport | None) -> None:
    # ``run`` and the heartbeat end before ``teardown`` starts: teardown releases what they use.
    # (Those already done have had their outcome reported.)
    pending = [task for task in tasks if not task.done()]
    for task in pending:
        task.cancel()
    for outcome in await asyncio.gather(*pending, return_exceptions=True):
        if isinstance(outcome, Exception):
            log.error("agent %s: %r while stopping", agent.id, outcome)
    try:
        try:
            await asyncio.shield(agent.teardown())
        except Exception:
            log.exception("teardown of %s failed", agent.id)
        if token is not None:
            try:
                token.undeclare()
            except Exception as exc:  # closing the session below drops the token anyway
                log.warning("agent %s: liveliness token not undeclared: %r", agent.id, exc)
        if transport is not None:
            # Teardown's last words (the learner's final knowledge) must reach the router
            # before the session closes: closing discards what is still queued (2 runs in 12
            # of a recovery test lost the learner's snapshot so). Best effort, at most a
            # second per router.
            try:
                await asyncio.to_thread(transport.flush)
            except Exception as exc:
                log.warning("agent %s: could not flush before closing: %r", agent.id, exc)
    finally:
        # Even when cancelled meanwhile (a container whose member failed): an open session
        # can keep the process from exiting (zenoh-python #434).
        if agent._bus is not None:
            agent._bus.close()
        elif transport is not None:
            transport.close()


def run_agent(agent: Agent) -> int:
    """Run ``agent`` in a fresh event loop until it finishes or is signalled; the exit code."""

    async def main() -> int:
        failure: asyncio.Future[BaseException] = asyncio.get_running_loop().create_future()
        return await _live(agent, failure)

    try:
        with asyncio.Runner(loop_factory=loop_factory()) as runner:
            return runner.run(main())
    except KeyboardInterrupt:  # a second Ctrl-C while shutting down
        return 0


def loop_factory() -> Callable[[], asyncio.AbstractEventLoop] | None:
    """uvloop's event loop when it is installed and not switched off (``BOXPUSH_LOOP=asyncio``).

    Agents spend most of their time waking up for small messages from zenoh's threads; uvloop's
    cross-thread wake-up and I/O polling are several times cheaper than the default loop's.
    """
    if os.environ.get("BOXPUSH_LOOP", "uvloop") != "uvloop":
        return None
    try:
        import uvloop
    except ImportError:
        return None
    return uvloop.new_event_loop
