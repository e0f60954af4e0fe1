"""The ``world`` process: the time authority, the physics, the robots' bodies, the camera.

Each control tick it sends every robot its ``Sense``, collects one ``Drive``/``Push`` per robot
for that tick, and steps the physics. Pacing (``--speed``):

* a real-time factor X: a tick lasts ``1 / (control_rate · X)`` wall seconds; commands that are
  not in by then count as "hold still";
* ``max``: as fast as the robots keep up — each tick waits for the reply of every live robot,
  with a wall timeout so a dead or frozen robot cannot stall the world. A robot that misses
  :data:`UNRESPONSIVE_AFTER` ticks in a row is not waited for until it answers again. While
  *no* robot is alive (every token gone: a team whose link is cut, a team restarting) the clock
  holds until one is back: with nobody to keep up with, "as fast as possible" ran 1,200 s of
  sim time in 18 wall seconds of a 5 s cut, and the team came back to a world at its time limit
  (issue 12's cut-link hang).

The world starts stepping only once every expected agent's liveliness token is up (the
readiness barrier). It publishes ``GroundTruth`` every tick and ``CameraFrame`` at the camera
rate, each while anyone subscribes to it, and ``Goal`` at start, on every change and once a sim
second (late joiners need it).
"""

from __future__ import annotations

import asyncio
import logging
import time
from enum import StrEnum
from typing import Literal

from agents.runtime.agent import Agent, AgentOptions
from agents.simulator.timing import PhaseClock
from agents.simulator.translate import camera_frame, ground_truth, sense_message, to_command
from protocol import messages as m
from protocol import topics as t
from world.physics import Snapshot, World
from world.scenario import Goal, Scenario, load_scenario, resolve

__all__ = ["REPLY_TIMEOUT_S", "UNRESPONSIVE_AFTER", "Simulator", "WorldPhase"]

log = logging.getLogger(__name__)

#: At ``--speed max``, how long (wall) a tick waits for a robot's reply before going on.
REPLY_TIMEOUT_S = 0.5
#: Missed ticks in a row after which a robot is no longer waited for (it is frozen or dead).
UNRESPONSIVE_AFTER = 3
#: Sim seconds between repeats of the current goal.
GOAL_REPEAT_S = 1.0
#: Default camera resolution, pixels per arena unit (200x200 for the paper's arena).
CAMERA_SCALE = 0.5


class WorldPhase(StrEnum):
    """The world agent's states (its heartbeat's; the values are the wire's)."""

    WAITING = "waiting"  #: for every expected agent to be alive, or (max) for any robot
    RUNNING = "running"  #: ticking
    TIME_LIMIT = "time-limit"  #: the scenario's time limit passed: idle until stopped


class Simulator(Agent):
    """The world agent (kind ``world``)."""

    kind = "world"

    def __init__(self, options: AgentOptions) -> None:
        super().__init__(options)
        scenario = load_scenario(options.scenario) if options.scenario else Scenario()
        self.scenario = scenario.model_copy(update={"seed": options.seed})
        self.resolved = resolve(self.scenario)
        self.world = World(self.resolved)
        self.speed = None if options.speed == "max" else float(options.speed)
        self.camera_scale = float(options.params.get("camera_scale", CAMERA_SCALE))
        encoding = options.params.get("camera_encoding", "png")
        if encoding not in ("png", "rgb8"):
            raise ValueError(f"camera_encoding must be png or rgb8, not {encoding!r}")
        self.camera_encoding: Literal["png", "rgb8"] = "png" if encoding == "png" else "rgb8"
        expect = options.params.get("expect", "")
        self.expected = {a for a in expect.split(",") if a}
        self._alive: set[str] = set()
        self._everyone_here = asyncio.Event()
        self._a_robot_alive = asyncio.Event()  # any of the world's robots has its token up
        self._commands: dict[str, m.Drive | m.Push] = {}
        self._missing: set[str] = set()
        # Resolved (with "timed out?") when the tick's last awaited reply is in, or on timeout.
        self._replies_in: asyncio.Future[bool] | None = None
        self._missed: dict[str, int] = {}
        self._goal: Goal | None = None
        self._last_goal_sent = -GOAL_REPEAT_S
        self._frames = 0
        physics = self.scenario.physics
        self._camera_every = max(1, round(physics.control_rate / physics.camera_rate))
        self.clock = PhaseClock()

    async def setup(self) -> None:
        """Subscribe to the robots' commands, operator goals and liveliness."""
        self.bus.subscribe(t.DRIVE, self._on_command)
        self.bus.subscribe(t.PUSH, self._on_command)
        self.bus.subscribe(t.GOAL, self._on_goal)
        self.bus.watch_alive(self._on_alive)
        for note in self.resolved.notes:
            log.warning("%s", note)

    def heartbeat_info(self) -> dict[str, str | int | float | bool | None]:
        """Tick, sim time, and which robots are not being waited for."""
        slow = sorted(r for r, n in self._missed.items() if n >= UNRESPONSIVE_AFTER)
        return {"tick": self.world.tick, "sim_time": round(self.world.sim_time, 3),
                "unresponsive": ",".join(slow), "frames": self._frames,
                **self.clock.milliseconds()}

    def _on_alive(self, agent: str, alive: bool) -> None:
        (self._alive.add if alive else self._alive.discard)(agent)
        if self.expected <= self._alive:
            self._everyone_here.set()
        if self._alive.intersection(self.world.robot_ids):
            self._a_robot_alive.set()
        else:
            self._a_robot_alive.clear()
        if agent in self._missing and not alive:
            self._missing.discard(agent)
            if not self._missing:
                self._resolve_replies(timed_out=False)

    def _on_command(self, msg: m.Drive | m.Push) -> None:
        if msg.tick != self.world.tick or msg.robot not in self.world.robot_ids:
            return  # late (for a tick already stepped) or not ours
        self._commands[msg.robot] = msg
        self._missed[msg.robot] = 0
        self._missing.discard(msg.robot)
        if not self._missing:
            self._resolve_replies(timed_out=False)

    def _on_goal(self, msg: m.Goal) -> None:
        if msg.header.sender == self.id:
            return
        self.world.set_goal(msg.goal.x, msg.goal.y, msg.goal.theta)
        self._publish_goal(reason=f"from {msg.header.sender}")

    async def run(self) -> None:
        """Wait for the team, then tick until stopped (idle after the time limit)."""
        self.state = WorldPhase.WAITING
        await self._everyone_here.wait()
        self.state = WorldPhase.RUNNING
        start_wall, start_tick = time.monotonic(), self.world.tick
        tick_s = self.scenario.physics.substeps * self.scenario.physics.dt
        self.clock.start()
        while self.world.sim_time < self.scenario.time_limit:
            if self.speed is None and not self._a_robot_alive.is_set():
                self.state = WorldPhase.WAITING  # the whole team is gone: hold the clock
                await self._a_robot_alive.wait()
                self.state = WorldPhase.RUNNING
            self.bus.sim_time = self.world.sim_time
            self._publish_tick()
            if self.speed is None:
                await self._await_replies(REPLY_TIMEOUT_S)
            else:
                due = start_wall + (self.world.tick + 1 - start_tick) * tick_s / self.speed
                await self._await_replies(max(0.0, due - time.monotonic()))
                await asyncio.sleep(max(0.0, due - time.monotonic()))  # pacing, not sync
            self.clock.mark("wait")
            self.world.step({r: to_command(c) for r, c in self._commands.items()})
            self._commands = {}
            self.clock.mark("step")
        self.state = WorldPhase.TIME_LIMIT
        self.bus.sim_time = self.world.sim_time
        self._publish_truth()
        await self.stopping.wait()

    def _publish_tick(self) -> None:
        # Senses first: the robots' replies are this tick's critical path, so they start
        # computing while the world renders and publishes what nobody waits for.
        waiting = {r for r in self.world.robot_ids
                   if r in self._alive and self._missed.get(r, 0) < UNRESPONSIVE_AFTER}
        self._missing = set(waiting)
        self._replies_in = asyncio.get_running_loop().create_future()
        # Built first, then sent back to back: a robot's reply arriving while the rest are
        # still being built would take the GIL from the world at every put (publish_all).
        self.bus.publish_all(t.SENSE, [(rid, sense_message(self.world.sense(rid)))
                                       for rid in self.world.robot_ids])
        self.clock.mark("sense")
        snap = self.world.snapshot()
        # Like the frames below, the truth is for observers (the recorder, a viewer) and made
        # only while one listens; nobody in the team steers by it.
        if self.bus.subscribed(t.GROUND_TRUTH):
            self.bus.publish(t.GROUND_TRUTH, ground_truth(snap))
        if (snap.goal != self._goal
                or self.world.sim_time - self._last_goal_sent >= GOAL_REPEAT_S):
            self._publish_goal()
        self.clock.mark("truth")
        # A frame costs the world more than anything else it sends (drawing and PNG: half a
        # millisecond alone, and that on the robots' cores), so none is made that nobody would
        # receive. In an episode the vision agent and the recorder always listen.
        if self.world.tick % self._camera_every == 0 and self.bus.subscribed(t.CAMERA):
            self._render(snap)
        self.clock.mark("camera")

    def _render(self, snap: Snapshot) -> None:
        # Drawn and encoded here, on the loop, while the robots compute their replies (the
        # Senses are already out): the tick waits for them anyway. A worker thread was slower
        # (measured 53-60 against 64-72 sim s per wall s on benchmarks/world.py): it held the
        # GIL while drawing, so the Drive replies and the next tick's Senses waited for it.
        frame = camera_frame(snap, self.resolved, self._frames, self.camera_scale,
                             self.camera_encoding)
        self._frames += 1
        # Reliable, like every other topic: a droppable frame may reach vision but not the
        # recorder (the router thins out a lagging subscriber's link), and then the log no
        # longer holds what vision saw, which replay --replace needs. Vision still keeps only
        # the newest frame (its own inbox), so a slow vision never slows the world.
        self.bus.publish(t.CAMERA, frame)

    async def _await_replies(self, within: float) -> None:
        if not self._missing:
            # Nobody to wait for (no live robot): still give the loop a turn every tick, or a
            # world at --speed max would never hear SIGTERM, nor send heartbeats.
            await asyncio.sleep(0)
            return
        replies = self._replies_in
        assert replies is not None  # created by _publish_tick, just before
        # A future and a timer rather than asyncio.wait_for: no task per tick, and at --speed
        # max this wait runs hundreds of times a wall second.
        timer = asyncio.get_running_loop().call_later(within, self._resolve_replies, True)
        try:
            timed_out = await replies
        finally:
            timer.cancel()
        if timed_out:
            for rid in self._missing:
                self._missed[rid] = self._missed.get(rid, 0) + 1
                if self._missed[rid] == UNRESPONSIVE_AFTER:
                    log.warning("%s is not answering; no longer waiting for it", rid)

    def _resolve_replies(self, timed_out: bool) -> None:
        if self._replies_in is not None and not self._replies_in.done():
            self._replies_in.set_result(timed_out)

    def _publish_truth(self) -> None:
        self.bus.publish(t.GROUND_TRUTH, ground_truth(self.world.snapshot()))

    def _publish_goal(self, reason: str = "") -> None:
        goal = self.world.snapshot().goal
        self._goal = goal
        self._last_goal_sent = self.world.sim_time
        self.bus.publish(t.GOAL, m.Goal(goal=m.GoalPose(x=goal.x, y=goal.y, theta=goal.theta),
                                        reason=reason or "scenario"))
