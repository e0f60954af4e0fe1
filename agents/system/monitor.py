"""Watching one episode from the supervisor's side: progress, faults on schedule, the summary.

The monitor only listens (it is not an agent of the paper): ground truth for sim time and the
distance to the goal, the team's messages for phase, leader and round, ``Done`` for the end. It
carries out the scenario's fault events at their sim time, resolving ``agent = "leader"`` to
whoever leads at that moment, and round-triggered fault plans
(the chaos matrix's) when their round is commanded. Its
:class:`~agents.system.health.HealthWatch` times each fault's detection; the first ``Begin``
after a fault times its recovery (the team pushes again).
"""

from __future__ import annotations

import asyncio
import math
import signal
import time
from collections import Counter
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

from agents.system.faults import FaultPlan, RoundInjector
from agents.system.health import HealthWatch
from agents.system.supervisor import Supervisor
from protocol import messages as m
from protocol import topics as t
from protocol.bus.bus import Bus
from world.scenario import FaultEvent

__all__ = ["EpisodeMonitor", "Progress", "Summary"]

_SIGNALS = {"kill": signal.SIGKILL, "stop": signal.SIGSTOP, "cont": signal.SIGCONT}


@dataclass
class Progress:
    """What the live status line shows."""

    sim_time: float = 0.0
    phase: str = "starting"
    leader: str | None = None
    term: int = 0
    round: int = 0
    distance: float | None = None


@dataclass
class Summary:
    """The result of an episode (``--json`` prints exactly this)."""

    run: str
    endpoint: str
    mcap: str
    seed: int
    scenario: str
    strategy: str = "hybrid"
    success: bool = False
    reason: str = ""
    sim_time: float = 0.0
    wall_time: float = 0.0
    time_to_find: float | None = None
    time_to_goal: float | None = None
    rounds: int = 0
    leaders: list[str] = field(default_factory=list)
    terms: int = 0
    choices: dict[str, int] = field(default_factory=dict)
    final_distance: float | None = None
    faults: list[dict[str, Any]] = field(default_factory=list)
    #: Round-triggered faults: what was done, detection_s and recovery_s (wall seconds).
    strikes: list[dict[str, Any]] = field(default_factory=list)
    restarts: dict[str, int] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able data."""
        return asdict(self)


class EpisodeMonitor:
    """Follows the episode on ``bus`` and injects ``faults`` through ``supervisor``."""

    def __init__(self, bus: Bus, supervisor: Supervisor, summary: Summary,
                 faults: Sequence[FaultEvent], time_limit: float,
                 plans: Sequence[FaultPlan] = ()) -> None:
        self.bus = bus
        self.supervisor = supervisor
        self.summary = summary
        self.progress = Progress()
        self.time_limit = time_limit
        self.finished = asyncio.Event()
        self._faults = sorted(faults, key=lambda f: f.at)
        self._choices: Counter[str] = Counter()
        self._started = time.monotonic()
        self.health = HealthWatch(bus)
        self._injectors = [RoundInjector(p, supervisor) for p in plans]
        self._begins: list[float] = []
        self._experiences: set[str] = set()
        self._learner_taken = 0
        self._learner_heard = False  # a learner elsewhere (another host's launch) counts too
        self._all_taken = asyncio.Event()

    def start(self) -> None:
        """Subscribe to what the monitor follows."""
        self.health.start()
        self.bus.subscribe(t.BEGIN, self._on_begin)
        self.bus.subscribe(t.EXPERIENCE, self._on_experience)
        self.bus.subscribe(t.GROUND_TRUTH, self._on_truth)
        self.bus.subscribe(t.BOX_FOUND, self._on_found)
        self.bus.subscribe(t.LEADER, self._on_leader)
        self.bus.subscribe(t.COMMAND, self._on_command)
        self.bus.subscribe(t.DONE, self._on_done)
        self.bus.subscribe(t.HEARTBEAT, self._on_heartbeat)

    def _on_truth(self, msg: m.GroundTruth) -> None:
        now = msg.header.sim_time
        self.progress.sim_time = self.summary.sim_time = now
        distance = math.hypot(msg.box.x - msg.goal.x, msg.box.y - msg.goal.y)
        self.progress.distance = self.summary.final_distance = distance
        while self._faults and self._faults[0].at <= now:
            self._inject(self._faults.pop(0), now)
        if now >= self.time_limit and not self.finished.is_set():
            self._finish(False, f"time limit of {self.time_limit:g} s (sim) reached")

    def _inject(self, fault: FaultEvent, now: float) -> None:
        target = self.progress.leader if fault.agent == "leader" else fault.agent
        record: dict[str, Any] = {"at": fault.at, "sim_time": now, "fault": fault.fault,
                                  "agent": fault.agent, "target": target}
        try:
            record["applied"] = bool(target) and self.supervisor.signal(
                str(target), _SIGNALS[fault.fault])
        except (KeyError, OSError) as exc:
            # An unknown agent, or one that died between the pid lookup and the signal: the
            # fault is not applied, and the summary says why.
            record["applied"] = False
            record["error"] = str(exc)
        self.summary.faults.append(record)

    def _on_found(self, msg: m.BoxFound) -> None:
        if self.summary.time_to_find is None or msg.found_at < self.summary.time_to_find:
            self.summary.time_to_find = msg.found_at

    def _on_leader(self, msg: m.Leader) -> None:
        if msg.term < self.progress.term:
            return  # a fenced, stale leader
        self.progress.term = self.summary.terms = msg.term
        self.progress.leader = msg.leader
        if not self.summary.leaders or self.summary.leaders[-1] != msg.leader:
            self.summary.leaders.append(msg.leader)

    def _on_command(self, msg: m.Command) -> None:
        if msg.term < self.progress.term:
            return
        if msg.round > self.progress.round or msg.term > self.progress.term:
            self._choices[msg.source] += 1
        self.progress.round = msg.round
        self.summary.rounds = max(self.summary.rounds, msg.round)
        self.summary.choices = dict(self._choices)
        for injector in self._injectors:
            injector.on_command(msg, self.progress.leader)

    def _on_begin(self, msg: m.Begin) -> None:
        if msg.term >= self.progress.term:
            self._begins.append(time.time())

    def _on_experience(self, msg: m.Experience) -> None:
        self._experiences.add(f"{msg.term}/{msg.round}")
        self._check_taken()

    def _check_taken(self) -> None:
        if self._learner_taken >= len(self._experiences):
            self._all_taken.set()
        else:
            self._all_taken.clear()

    async def learned_everything(self) -> None:
        """Wait until the learner has taken in as many experiences as the leaders sent (its
        heartbeat's ``taken``): the end of an episode waits for a learner that is catching up.
        A run without a learner (``--strategy plan``) has nothing to wait for: the leader's own
        rounds still send their Experience, and the end of every such episode used to wait the
        whole settling time for a learner that was never started."""
        if not self._learner_heard and not any(
                a.kind == "learner" for a in self.supervisor.spec.agents):
            return
        await self._all_taken.wait()

    def _on_heartbeat(self, msg: m.Heartbeat) -> None:
        if msg.kind == "world" and msg.state == "time-limit" and not self.finished.is_set():
            # The world says so in every heartbeat, not only in its one last GroundTruth: a
            # host that missed that one (a link cut at the wrong moment) still ends.
            self._finish(False, f"time limit of {self.time_limit:g} s (sim) reached")
            return
        taken = msg.info.get("taken")
        if msg.kind == "learner":
            self._learner_heard = True
        if msg.agent == "learner" and isinstance(taken, int):
            self._learner_taken = taken
            self._check_taken()
        if msg.agent == self.progress.leader or (self.progress.leader is None
                                                 and msg.kind == "robot"):
            self.progress.phase = msg.state

    def _on_done(self, msg: m.Done) -> None:
        if msg.term < self.progress.term or self.finished.is_set():
            return
        self.summary.time_to_goal = msg.sim_time
        self.summary.rounds = max(self.summary.rounds, msg.rounds)
        self._finish(msg.success, "goal reached" if msg.success else "the leader gave up")

    def _strike(self, injector: RoundInjector) -> dict[str, Any]:
        r = injector.record
        out = r.to_dict()
        out["detection_s"] = out["recovery_s"] = None
        if not r.applied or r.target is None:
            return out
        detected = self.health.first_after(r.target, r.wall_time)
        if detected is not None:
            out["detection_s"] = round(detected.wall_time - r.wall_time, 4)
            out["detected_by"] = detected.how
        after = next((b for b in self._begins if b > r.wall_time), None)
        if after is not None:
            out["recovery_s"] = round(after - r.wall_time, 4)
        return out

    def record_strikes(self) -> None:
        """Write the faults' records into the summary again (a freeze may end, and its resume
        be recorded, after the episode itself has ended)."""
        self.summary.strikes = [self._strike(i) for i in self._injectors]

    def fail(self, reason: str) -> None:
        """End the episode as failed (an agent is gone, or the user interrupted)."""
        if not self.finished.is_set():
            self._finish(False, reason)

    def _finish(self, success: bool, reason: str) -> None:
        self.health.stop()
        self.record_strikes()
        self.summary.success = success
        self.summary.reason = reason
        self.summary.wall_time = round(time.monotonic() - self._started, 3)
        self.progress.phase = "done" if success else "failed"
        self.finished.set()
