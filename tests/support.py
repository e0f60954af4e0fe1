"""Helpers for tests that run real processes over a real zenoh router on loopback.

Plain functions (fixtures wrapping them live in ``tests/conftest.py``); import them as
``from tests.support import ...`` (the repository root is on ``sys.path``). Every
wait here waits for an event (a line on stdout, a liveliness token, a sample) with a deadline;
nothing sleeps. Every process is started in its own session (``start_new_session=True``) so it
can be signalled, and killed as a group, without touching the test runner.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import os
import signal
import subprocess
import sys
import threading
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import IO, Any

import zenoh

from agents.runtime.lifetime import PARENT_ENV
from protocol.bus.transport import Handle, TransportConfig

__all__ = [
    "EVENT_TIMEOUT_S",
    "ROOT",
    "Processes",
    "kill_group",
    "open_session",
    "spawn",
    "spawn_agent",
    "start_router",
    "stop",
    "wait_for_sample",
    "wait_for_token",
]

#: Generous: a loaded CI machine imports pydantic and zenoh slowly.
EVENT_TIMEOUT_S = 60.0
#: The repository root: the working directory of spawned processes.
ROOT = Path(__file__).resolve().parents[1]


#: Children in their own sessions die with the test process even if it is killed (the
#: agents' and the router's parent-death signal), so a killed test run leaves nothing behind.
CHILD_ENV = {**os.environ, PARENT_ENV: str(os.getpid())}


def spawn(args: Sequence[str], log: Path, *, stdout: int | IO[bytes] | None = None
          ) -> subprocess.Popen[bytes]:
    """Start ``python args…`` in its own session, stderr (and stdout unless given) to ``log``."""
    with log.open("ab") as sink:
        return subprocess.Popen(
            [sys.executable, *args], cwd=ROOT, start_new_session=True, env=CHILD_ENV,
            stdin=subprocess.DEVNULL, stdout=sink if stdout is None else stdout, stderr=sink)


def start_router(endpoint: str, log: Path, timeout: float = EVENT_TIMEOUT_S,
                 args: Sequence[str] = ()) -> subprocess.Popen[bytes]:
    """Start ``agents.runtime.router`` on ``endpoint`` (more arguments: ``args``, e.g. a
    ``--zenoh-config``) and return once it printed ``ready``."""
    proc = spawn(["-m", "agents.runtime.router", "--listen", endpoint, *args], log,
                 stdout=subprocess.PIPE)
    ready = threading.Event()

    def read() -> None:  # also keeps draining stdout, so the router never blocks on it
        assert proc.stdout is not None
        for line in proc.stdout:
            if line.startswith(b"ready"):
                ready.set()

    threading.Thread(target=read, daemon=True).start()
    if not ready.wait(timeout):
        kill_group(proc)
        raise TimeoutError(f"router on {endpoint} not ready in {timeout} s; see {log}")
    return proc


def spawn_agent(kind: str, *, run: str, endpoint: str, log: Path, agent_id: str | None = None,
                args: Sequence[str] = ()) -> subprocess.Popen[bytes]:
    """Start ``python -m agents.runtime.process KIND`` connected to ``endpoint``."""
    ident = ["--id", agent_id] if agent_id else []
    return spawn(["-m", "agents.runtime.process", kind, *ident, "--run", run, "--connect", endpoint,
                  *args], log)


def stop(proc: subprocess.Popen[bytes], sig: signal.Signals = signal.SIGTERM,
         timeout: float = EVENT_TIMEOUT_S) -> int:
    """Send ``sig`` and wait for the exit status (killing the group if it does not come)."""
    if proc.poll() is None:
        proc.send_signal(sig)
    try:
        return proc.wait(timeout)
    except subprocess.TimeoutExpired:
        kill_group(proc)
        raise


def kill_group(proc: subprocess.Popen[Any]) -> None:
    """SIGKILL the process's whole group (it leads its own session) and reap it."""
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(proc.pid, signal.SIGKILL)
    with contextlib.suppress(subprocess.TimeoutExpired):
        proc.wait(10)


@contextlib.contextmanager
def open_session(endpoint: str) -> Iterator[zenoh.Session]:
    """A raw zenoh client session to the router at ``endpoint`` (loopback, no scouting)."""
    session = zenoh.open(TransportConfig(connect=(endpoint,)).to_zenoh())
    try:
        yield session
    finally:
        session.close()  # type: ignore[no-untyped-call]


def wait_for_token(session: zenoh.Session, key: str, timeout: float = EVENT_TIMEOUT_S) -> None:
    """Return once a liveliness token ``key`` exists (already, or appearing later)."""
    seen = threading.Event()

    def on_sample(sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.PUT:
            seen.set()

    # ``Handle``: zenoh's stubs leave ``undeclare`` unannotated; the protocol types the call.
    sub: Handle = session.liveliness().declare_subscriber(key, on_sample, history=True)
    try:
        if not seen.wait(timeout):
            raise TimeoutError(f"no liveliness token {key} within {timeout} s")
    finally:
        sub.undeclare()


def wait_for_sample(session: zenoh.Session, keyexpr: str, accept: Callable[[bytes], bool],
                    timeout: float = EVENT_TIMEOUT_S) -> bytes:
    """The first payload on ``keyexpr`` that ``accept`` accepts (TimeoutError if none)."""
    found: list[bytes] = []
    done = threading.Event()

    def on_sample(sample: zenoh.Sample) -> None:
        payload = sample.payload.to_bytes()
        if not done.is_set() and accept(payload):
            found.append(payload)
            done.set()

    sub: Handle = session.declare_subscriber(keyexpr, on_sample)  # typed undeclare, as above
    try:
        if not done.wait(timeout):
            raise TimeoutError(f"no accepted sample on {keyexpr} within {timeout} s")
    finally:
        sub.undeclare()
    return found[0]


class Processes:
    """Agent processes of one test; :meth:`kill_all` runs at teardown."""

    def __init__(self, endpoint: str, folder: Path) -> None:
        self.endpoint = endpoint
        self.folder = folder
        self.started: list[subprocess.Popen[bytes]] = []

    def agent(self, kind: str, *, run: str, agent_id: str | None = None,
              args: tuple[str, ...] = ()) -> subprocess.Popen[bytes]:
        """Start an agent; its stderr goes to ``<tmp>/<id>.log``."""
        log = self.folder / f"{agent_id or kind}.log"
        proc = spawn_agent(kind, run=run, endpoint=self.endpoint, log=log, agent_id=agent_id,
                           args=args)
        self.started.append(proc)
        return proc

    def log(self, agent_id: str) -> str:
        """What an agent wrote to stderr (for assertion messages)."""
        path = self.folder / f"{agent_id}.log"
        return path.read_text(errors="replace") if path.exists() else ""

    def kill_all(self) -> None:
        """SIGKILL every group still around."""
        for proc in self.started:
            kill_group(proc)


class Collector:
    """A handler that keeps what it gets and lets a test wait for a count (no sleeps)."""

    def __init__(self) -> None:
        self.items: list[Any] = []
        self._changed = asyncio.Event()

    def __call__(self, item: Any) -> None:
        self.items.append(item)
        self._changed.set()

    async def until(self, count: int) -> list[Any]:
        """Wait until ``count`` items arrived; return them all."""
        while len(self.items) < count:
            self._changed.clear()
            await self._changed.wait()
        return self.items


def record_call_at(loop: asyncio.AbstractEventLoop) -> list[tuple[float, float]]:
    """Make ``loop.call_at`` also note ``(loop.time(), when)`` of every call, in the list
    returned (for tests of where timers are set; the loop's own method still schedules)."""
    asked: list[tuple[float, float]] = []
    call_at = loop.call_at

    def recording(when: float, callback: Any, *args: Any) -> asyncio.TimerHandle:
        asked.append((loop.time(), when))
        return call_at(when, callback, *args)

    setattr(loop, "call_at", recording)  # noqa: B010  (a method replaced, for the test)
    return asked


def assert_on_grid(asked: list[tuple[float, float]], period: float) -> None:
    """Every deadline in ``asked`` is a point of ``period``'s grid, at most one and a half
    periods after the time it was asked at (read a hair after the one it was set from)."""
    assert asked
    for now, when in asked:
        assert math.isclose(when / period, round(when / period), abs_tol=1e-6)
        assert now - period < when <= now + 1.5 * period
