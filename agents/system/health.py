"""Failure detection from the supervisor's side, on two levels, timed.

* **Liveliness**: a killed process's zenoh session closes with its socket, the router withdraws
  its token and every watcher hears it within milliseconds.
* **Heartbeats**: a frozen process (SIGSTOP, a stuck loop) keeps its socket, so its token stays
  until the zenoh lease runs out (10 s by default), but its 5 Hz heartbeats stop at once. An
  agent silent for :data:`HEARTBEAT_TIMEOUT_S` counts as hung, or for four of its own periods
  if it announces a longer one (a large team beats more slowly: :mod:`protocol.liveness`).

:class:`HealthWatch` records each detection (wall time, agent, how) so that a fault's detection
time is the first detection of its target after the fault was injected. It only watches: what
the team does about a failure is the agents' business (the robots run the same two checks).
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable
from dataclasses import dataclass

from protocol import messages as m
from protocol import topics as t
from protocol.bus.bus import Bus
from protocol.liveness import silence_timeout

__all__ = ["HEARTBEAT_TIMEOUT_S", "Detection", "HealthWatch"]

#: Wall seconds of heartbeat silence after which an agent counts as hung: four missed beats at
#: 5 Hz, so a freeze is seen within 1 s. Shorter would mistake a loop that a loaded machine
#: starves for a few hundred milliseconds for a hung one (a false alarm costs a re-plan).
HEARTBEAT_TIMEOUT_S = 0.8
#: Wall seconds between silence checks (the detection's resolution).
CHECK_PERIOD_S = 0.05


@dataclass(frozen=True)
class Detection:
    """The supervisor saw ``agent`` fail (``how``: ``token-lost`` or ``silent``)."""

    wall_time: float
    agent: str
    how: str


class HealthWatch:
    """Tokens and heartbeats of every agent of the run; see the module docstring."""

    def __init__(self, bus: Bus, timeout: float = HEARTBEAT_TIMEOUT_S,
                 clock: Callable[[], float] = time.time) -> None:
        """``clock``: the wall clock that stamps heartbeats and detections."""
        self.detections: list[Detection] = []
        self._bus = bus
        self._timeout = timeout
        self._clock = clock
        self._heard: dict[str, float] = {}
        self._timeouts: dict[str, float] = {}
        self._silent: set[str] = set()
        self._task: asyncio.Task[None] | None = None

    def start(self) -> None:
        """Subscribe and start the silence check."""
        self._bus.subscribe(t.HEARTBEAT, self._on_heartbeat)
        self._bus.watch_alive(self._on_alive)
        self._task = asyncio.create_task(self._check(), name="health-watch")

    def stop(self) -> None:
        """Stop the silence check (idempotent)."""
        if self._task is not None:
            self._task.cancel()

    def first_after(self, agent: str, since: float) -> Detection | None:
        """The first detection of ``agent`` at or after wall time ``since``; for ``router``,
        of anyone (a router that fails silences every agent at once)."""
        return next((d for d in self.detections if d.wall_time >= since
                     and agent in (d.agent, "router")), None)

    def _on_heartbeat(self, msg: m.Heartbeat) -> None:
        self._heard[msg.agent] = self._clock()
        self._timeouts[msg.agent] = silence_timeout(msg.period, self._timeout)
        self._silent.discard(msg.agent)

    def _on_alive(self, agent: str, alive: bool) -> None:
        if not alive:
            self._detect(agent, "token-lost")
            self._heard.pop(agent, None)  # a dead agent is not also "silent"

    async def _check(self) -> None:
        while True:
            self.check_silence(self._clock())
            await asyncio.sleep(CHECK_PERIOD_S)  # a periodic check is the detector itself

    def check_silence(self, now: float) -> None:
        """Detect every agent silent at wall time ``now`` for longer than its timeout: the
        watch's floor, or four of the periods its heartbeats announce if that is longer."""
        for agent, heard in list(self._heard.items()):
            if now - heard > self._timeouts[agent] and agent not in self._silent:
                self._silent.add(agent)
                self._detect(agent, "silent", now)

    def _detect(self, agent: str, how: str, now: float | None = None) -> None:
        self.detections.append(Detection(self._clock() if now is None else now, agent, how))
