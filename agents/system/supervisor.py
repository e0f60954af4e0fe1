"""The supervisor: starts the router and every agent as its own process, keeps them alive.

Agents that a launch places in one container share one process (:mod:`agents.runtime.container`):
the supervisor starts, watches, restarts and signals that process as one, and reports what
happens to it for each agent in it (a killed container is an ``exited`` event per agent, and
its agents' tokens go, each a ``token-lost``).

Readiness is the agent's liveliness token (declared by the runtime after ``setup``), never a sleep.
An agent that exits is restarted per its :class:`~agents.system.launch.RestartPolicy`; the exit and
the restart are kept in :attr:`Supervisor.events` for the summary. Shutdown sends SIGTERM (and
SIGCONT, in case a fault left the process stopped), waits a grace period, then SIGKILLs; the
learner goes after the team (it must take in the last round's experience and publish its final
knowledge), the recorder after it so it hears everyone's last words, the router last.

Nothing fails unseen (structured concurrency): the agents' watchers run in one
:class:`asyncio.TaskGroup` inside one keeper task, so the first watcher that raises (a restart
whose spawn fails, say) cancels the others, and its error becomes :attr:`Supervisor.failure` and
sets :attr:`Supervisor.failed`, which ends the run with that message. A handler of the
supervisor's own bus that raises (the episode monitor's) fails the run the same way.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import os
import shlex
import signal
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from agents.runtime.lifetime import PARENT_ENV, RESTARTS_ENV
from agents.system.launch import AgentSpec, LaunchSpec
from protocol.bus.bus import Bus
from protocol.bus.guard import Guard
from protocol.bus.transport import TransportConfig, ZenohTransport

__all__ = ["AgentFailedToStart", "ProcessEvent", "Supervisor", "SupervisorError"]

log = logging.getLogger(__name__)

#: How long an agent may take from spawn to liveliness token (a slow CI machine imports slowly).
READY_TIMEOUT_S = 60.0
#: Grace period between SIGTERM and SIGKILL at shutdown.
GRACE_S = 5.0
#: Kinds stopped last, one after the other in this order (everything else goes first).
LAST_TO_STOP = ("learner", "recorder")


def _describe(exc: BaseException) -> str:
    """An error as a summary line: its own message, or its type when it has none."""
    return str(exc) if isinstance(exc, SupervisorError) else f"{type(exc).__name__}: {exc}"


class SupervisorError(RuntimeError):
    """The supervisor cannot do what it was asked (router or agent failed to start)."""


class AgentFailedToStart(SupervisorError):
    """An agent exited, or never became ready, before its liveliness token appeared."""


@dataclass(frozen=True)
class ProcessEvent:
    """Something that happened to an agent process (for the log and the summary)."""

    wall_time: float
    agent: str
    what: str  # "started", "ready", "exited", "restarting", "gave-up", "signalled"
    detail: str = ""


@dataclass
class _Child:
    """One process of the launch: one agent, or a container of several."""

    name: str
    specs: tuple[AgentSpec, ...]
    process: asyncio.subprocess.Process | None = None
    restarts: int = 0
    ready: asyncio.Event = field(default_factory=asyncio.Event)
    gone_for_good: bool = False
    log_path: Path | None = None

    @property
    def spec(self) -> AgentSpec:
        """The first agent's spec: restart policy and host are the same for all (LaunchSpec)."""
        return self.specs[0]

    @property
    def ids(self) -> tuple[str, ...]:
        """The agents in this process."""
        return tuple(s.id for s in self.specs)

    @property
    def critical(self) -> bool:
        """A process is critical when any agent in it is."""
        return any(s.critical for s in self.specs)


class Supervisor:
    """Runs one :class:`LaunchSpec` on this host."""

    def __init__(self, spec: LaunchSpec, log_dir: Path,
                 on_event: Callable[[ProcessEvent], None] | None = None,
                 host: str = "local") -> None:
        self.spec = spec
        self.host = host
        self.log_dir = log_dir
        self.events: list[ProcessEvent] = []
        self.failed = asyncio.Event()
        self.failure: str | None = None
        self.bus: Bus | None = None
        self._on_event = on_event
        self._processes = [_Child(name, members) for name, members in spec.processes().items()
                           if members[0].host in (host, "")]
        #: Every local agent's process (the agents of a container share one entry).
        self._children = {i: child for child in self._processes for i in child.ids}
        self._router: asyncio.subprocess.Process | None = None
        self.router_restarts = 0
        self._keeper: asyncio.Task[None] | None = None
        self._stopping = False
        self._alive: set[str] = set()
        self._changed = asyncio.Event()
        #: Agents this supervisor froze (SIGSTOP) and has not resumed yet.
        self._frozen: set[str] = set()

    # --- start ---------------------------------------------------------------------------

    async def start(self) -> None:
        """Router, own session, every agent; returns once every agent's token is up."""
        self.log_dir.mkdir(parents=True, exist_ok=True)
        if self.spec.start_router:
            await self._start_router()
        transport = await asyncio.to_thread(
            ZenohTransport, TransportConfig(connect=(self.spec.endpoint,),
                                            config_file=self.spec.zenoh_config))
        # The monitor's view is guarded like the agents' (a lie must not end the episode);
        # a spec without robots has no team to judge by.
        team = self.team()
        self.bus = Bus(transport, self.spec.run, "supervisor", on_error=self._on_bus_error,
                       guard=Guard(team) if team else None)
        self.bus.watch_alive(self._on_liveliness)
        for child in self._processes:
            try:
                await self._spawn(child)
            except OSError as exc:
                raise AgentFailedToStart(f"{self._what(child)} could not be started: "
                                         f"{exc}") from exc
        self._keeper = asyncio.create_task(self._keep_alive(), name="supervisor keeper")
        await self._wait_ready(self._processes)

    async def _start_router(self) -> None:
        cmd = [sys.executable, "-m", "agents.runtime.router", "--listen", self.spec.endpoint,
               *(a for ep in self.spec.router_connect for a in ("--connect", ep))]
        if self.spec.router_config is not None:
            cmd += ["--zenoh-config", self.spec.router_config]
        # Its stderr goes to a file, never to a pipe: nobody reads a pipe once the router is
        # up, and a router that logs (zenoh's warnings, RUST_LOG) would block on a full one.
        log_path = self.log_dir / "router.log"
        start = log_path.stat().st_size if log_path.exists() else 0
        with open(log_path, "ab") as log_file:  # noqa: ASYNC230 (local, quick)
            self._router = await asyncio.create_subprocess_exec(
                *cmd, stdin=asyncio.subprocess.DEVNULL, stdout=asyncio.subprocess.PIPE,
                stderr=log_file, start_new_session=True, env=self._env())
        assert self._router.stdout is not None
        try:
            line = await asyncio.wait_for(self._router.stdout.readline(), READY_TIMEOUT_S)
        except TimeoutError:
            line = b""
        if not line.startswith(b"ready"):
            await self._terminate(self._router)
            with open(log_path, "rb") as log_file:  # noqa: ASYNC230
                log_file.seek(start)
                err = log_file.read().decode(errors="replace").strip()
            raise SupervisorError(f"the zenoh router could not start on {self.spec.endpoint}: "
                                  f"{err or 'no reason given'}")

    async def _watch_router(self) -> None:
        """A router that dies is started again on the same endpoint; the agents' sessions
        reconnect by themselves (zenoh clients retry their endpoints)."""
        while True:
            assert self._router is not None
            code = await self._router.wait()
            if self._stopping:
                return
            self._event("router", "exited", f"code {code}")
            self.router_restarts += 1
            try:
                await self._start_router()
            except SupervisorError as exc:
                self._fail(str(exc))
                return
            self._event("router", "restarted", f"#{self.router_restarts}")

    def _env(self) -> dict[str, str]:
        return {**os.environ, PARENT_ENV: str(os.getpid()), "PYTHONUNBUFFERED": "1"}

    def _agent_args(self, spec: AgentSpec) -> list[str]:
        return [spec.kind, "--id", spec.id, "--run", self.spec.run,
                "--connect", self.spec.endpoint, *spec.args]

    def _command(self, child: _Child) -> list[str]:
        if not child.spec.process:
            return [sys.executable, "-m", "agents.runtime.process",
                    *self._agent_args(child.spec)]
        members = [a for s in child.specs for a in ("--member", shlex.join(self._agent_args(s)))]
        return [sys.executable, "-m", "agents.runtime.container", *members]

    async def _spawn(self, child: _Child) -> None:
        child.ready.clear()
        child.log_path = self.log_dir / f"{child.name}.log"
        # Opening a local log file is quick; the child inherits the descriptor.
        with open(child.log_path, "ab") as log_file:  # noqa: ASYNC230
            child.process = await asyncio.create_subprocess_exec(
                *self._command(child), stdin=asyncio.subprocess.DEVNULL,
                stdout=asyncio.subprocess.DEVNULL, stderr=log_file,
                start_new_session=True, env={**self._env(), RESTARTS_ENV: str(child.restarts)})
        self._events(child, "started", f"pid {child.process.pid}")

    async def _wait_ready(self, children: list[_Child]) -> None:
        async def one(child: _Child) -> None:
            assert child.process is not None
            exited = asyncio.ensure_future(child.process.wait())
            ready = asyncio.ensure_future(child.ready.wait())
            done, _ = await asyncio.wait({exited, ready}, timeout=READY_TIMEOUT_S,
                                         return_when=asyncio.FIRST_COMPLETED)
            exited.cancel()
            ready.cancel()
            if ready in done:
                return
            why = (f"exited with code {child.process.returncode}" if exited in done
                   else f"was not ready after {READY_TIMEOUT_S:.0f} s")
            raise AgentFailedToStart(f"{self._what(child)} {why}{self._tail(child)}")

        try:
            async with asyncio.TaskGroup() as group:  # the first agent that fails stops the wait
                for child in children:
                    group.create_task(one(child))
        except* AgentFailedToStart as failed:
            raise failed.exceptions[0] from None

    def _tail(self, child: _Child, lines: int = 12) -> str:
        if child.log_path is None or not child.log_path.exists():
            return ""
        text = child.log_path.read_text(errors="replace").strip().splitlines()[-lines:]
        return ("; its log " + str(child.log_path) + " ends:\n  " + "\n  ".join(text)
                if text else "")

    def _on_liveliness(self, agent_id: str, alive: bool) -> None:
        child = self._children.get(agent_id)
        if alive:
            self._alive.add(agent_id)
        else:
            self._alive.discard(agent_id)
        if child is None:
            self._changed.set()  # another host's agent: wake whoever waits in ``until``
            return
        if alive:
            if all(i in self._alive for i in child.ids):
                child.ready.set()
            self._event(agent_id, "ready")
        else:
            self._event(agent_id, "token-lost")

    # --- keep alive ----------------------------------------------------------------------

    async def _keep_alive(self) -> None:
        """Every agent's watcher in one task group; the first that raises fails the run."""
        try:
            async with asyncio.TaskGroup() as group:
                for child in self._processes:
                    group.create_task(self._watch(child), name=f"watch {child.name}")
                if self._router is not None:
                    group.create_task(self._watch_router(), name="watch router")
        except* Exception as failed:
            # Reported, not swallowed: the run ends with this message (and the log has the
            # traceback); stop() cancels the keeper, which is not a failure.
            for exc in failed.exceptions:
                log.error("supervisor: %s", exc, exc_info=exc)
            self._fail("the supervisor stopped watching the agents: "
                       + "; ".join(_describe(exc) for exc in failed.exceptions))

    def _on_bus_error(self, exc: BaseException) -> None:
        self._fail(f"the supervisor's subscription failed: {_describe(exc)}")

    async def _watch(self, child: _Child) -> None:
        while True:
            assert child.process is not None
            code = await child.process.wait()
            if self._stopping:
                return
            self._events(child, "exited", f"code {code}")
            if not child.spec.restart.should_restart(code, child.restarts):
                child.gone_for_good = True
                self._events(child, "gave-up", f"after {child.restarts} restarts")
                if child.critical or (code != 0 and child.spec.restart.mode != "never"):
                    self._fail(f"{self._what(child)} exited with code {code} and will not be "
                               f"restarted{self._tail(child)}")
                return
            delay = child.spec.restart.delay(child.restarts)
            child.restarts += 1
            self._events(child, "restarting", f"#{child.restarts} in {delay:.1f} s")
            await asyncio.sleep(delay)  # backoff is policy, not synchronisation
            if self._stopping:
                return
            try:
                await self._spawn(child)
            except OSError as exc:
                raise SupervisorError(f"{self._what(child)} could not be restarted: "
                                      f"{exc}") from exc

    def _fail(self, why: str) -> None:
        if self.failure is None:
            self.failure = why
        self.failed.set()

    def team(self) -> frozenset[str]:
        """The robot ids of the run (its robot agents)."""
        return frozenset(a.id for a in self.spec.agents if a.kind == "robot")

    # --- faults --------------------------------------------------------------------------

    def alive(self, agent_id: str) -> bool:
        """Whether ``agent_id``'s liveliness token is present."""
        return agent_id in self._alive

    def pid(self, agent_id: str) -> int | None:
        """The current pid of a local agent (or of ``router``), if it runs."""
        if agent_id == "router":
            router = self._router
            return router.pid if router is not None and router.returncode is None else None
        child = self._children.get(agent_id)
        if child is None or child.process is None or child.process.returncode is not None:
            return None
        return child.process.pid

    def restarts(self, agent_id: str) -> int:
        """How often ``agent_id`` was restarted so far."""
        return self._children[agent_id].restarts

    def signal(self, agent_id: str, sig: signal.Signals) -> bool:
        """Send ``sig`` to a local agent (fault injection); False if it is not running."""
        if agent_id not in self._children and agent_id != "router":
            raise KeyError(f"no local agent {agent_id!r}; agents: {', '.join(self._children)}")
        pid = self.pid(agent_id)
        if pid is None:
            return False
        os.kill(pid, sig)
        if sig == signal.SIGSTOP:
            self._frozen.add(agent_id)
        elif sig in (signal.SIGCONT, signal.SIGKILL):
            self._frozen.discard(agent_id)
        if agent_id == "router":
            self._event(agent_id, "signalled", sig.name)
        else:  # a container's agents all get the signal: say so for each of them
            self._events(self._children[agent_id], "signalled", sig.name)
        return True

    # --- stop ----------------------------------------------------------------------------

    async def stop(self) -> None:
        """Stop every agent (recorder last), then the router. Idempotent."""
        self._stopping = True
        if self._keeper is not None:
            self._keeper.cancel()
            await asyncio.wait({self._keeper})  # its end, without re-raising its cancellation
            self._keeper = None
        last = [c for c in self._processes if any(s.kind in LAST_TO_STOP for s in c.specs)]
        first = [c for c in self._processes if c not in last]
        await asyncio.gather(*(self._terminate(c.process) for c in first if c.process))
        for kind in LAST_TO_STOP:
            group = [c for c in last if any(s.kind == kind for s in c.specs)]
            await asyncio.gather(*(self._terminate(c.process) for c in group if c.process))
        if self.bus is not None:
            self.bus.close()
            self.bus = None
        if self._router is not None:
            await self._terminate(self._router)

    async def _terminate(self, proc: asyncio.subprocess.Process) -> None:
        if proc.returncode is not None:
            return
        with contextlib.suppress(ProcessLookupError):
            proc.send_signal(signal.SIGTERM)
            proc.send_signal(signal.SIGCONT)  # a SIGSTOPped process only hears TERM once resumed
        try:
            await asyncio.wait_for(proc.wait(), GRACE_S)
        except TimeoutError:
            with contextlib.suppress(ProcessLookupError):
                proc.kill()
            await proc.wait()

    def frozen(self) -> list[str]:
        """Agents frozen by :meth:`signal` (SIGSTOP) and not resumed yet, still running."""
        return sorted(i for i in self._frozen if self.pid(i) is not None)

    def restarting(self) -> list[str]:
        """Agents on their way back: exited or started again, and not ready yet."""
        return [i for i, c in self._children.items()
                if not c.gone_for_good and not (c.ready.is_set() and self.alive(i))]

    def exit_codes(self) -> dict[str, int | None]:
        """The last exit code of every local agent (None while running)."""
        return {i: (c.process.returncode if c.process else None)
                for i, c in self._children.items()}

    async def until(self, predicate: Callable[[], bool]) -> None:
        """Wait until ``predicate()`` holds, re-checking after every process event (the caller
        bounds the wait with ``asyncio.timeout``)."""
        while not predicate():
            self._changed.clear()
            await self._changed.wait()

    def _what(self, child: _Child) -> str:
        """How messages name a process: the agent, or the container and its agents."""
        if not child.spec.process:
            return f"agent {child.spec.id}"
        return f"process {child.name} (agents {', '.join(child.ids)})"

    def _events(self, child: _Child, what: str, detail: str = "") -> None:
        """The same event for every agent of ``child``'s process."""
        where = f"(process {child.name})" if child.spec.process else ""
        for agent_id in child.ids:
            self._event(agent_id, what, " ".join(x for x in (detail, where) if x))

    def _event(self, agent: str, what: str, detail: str = "") -> None:
        event = ProcessEvent(time.time(), agent, what, detail)
        self.events.append(event)
        self._changed.set()
        log.info("%s %s %s", agent, what, detail)
        if self._on_event is not None:
            self._on_event(event)

