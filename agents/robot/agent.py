"""The robot agent: a physical robot's assistant (§III.B), wired to the bus.

Every ``Sense`` is answered with exactly one ``Drive`` or ``Push`` of the same tick, sent after
whatever the tick produced (``BoxFound``, ``Ready``, ``Blocked``, …), so team-mates hear of it
before the world steps again. Handlers never wait. Behaviour timing counts the sim time of the
latest Sense/WorldState (``bus.sim_time``, which also stamps everything sent); failure detection
counts wall time in :meth:`RobotAgent.on_wall_tick`, which :meth:`run` calls every
``wall_tick`` seconds (tests call it directly, with a fake clock).

State (``self.state``, in every heartbeat): ``wander`` → ``found`` → ``election`` → ``follow``
/ ``assemble`` / ``ready`` / ``push`` / ``hold`` / ``clear``; the leader shows
``lead:<phase>``; ``done`` at the end.
"""

from __future__ import annotations

import time
import zlib
from collections.abc import Callable
from enum import StrEnum
from typing import TypeVar

import numpy as np

from agents.robot.beliefs import Beliefs
from agents.robot.coordinator import WorldView
from agents.robot.member import Member, MemberPhase, Tick
from agents.robot.motion import Mover
from agents.robot.navigate import nearest_target
from agents.robot.params import Params, load_params
from agents.robot.succession import Leadership
from agents.robot.wander import Wander
from agents.runtime.agent import Agent, AgentOptions
from agents.runtime.lifetime import restarts
from agents.runtime.periodic import every
from protocol import messages as m
from protocol import topics as t
from protocol.bus import Subscription
from protocol.liveness import silence_timeout

__all__ = ["LEAD_PREFIX", "RobotAgent", "RobotMode", "robot_index"]

M = TypeVar("M", bound=m.Message)

#: The leader's state is this prefix and its :class:`~agents.robot.coordinator.LeadPhase`.
LEAD_PREFIX = "lead:"


class RobotMode(StrEnum):
    """A robot's state outside a round of its own (inside one it is its ``MemberPhase``, as the
    leader ``lead:<LeadPhase>``). The values are the heartbeat's, unchanged on the wire."""

    WANDER = "wander"  #: looking for the box
    FOUND = "found"  #: my sensor sees the box
    ELECTION = "election"  #: finders are settling who leads
    FOLLOW = "follow"  #: a leader leads; waiting for its Command
    DONE = "done"  #: the goal is reached


def robot_index(robot_id: str) -> int:
    """``robot-3`` → 3; any other id → a stable number derived from it (for seeding)."""
    tail = robot_id.rsplit("-", 1)[-1]
    return int(tail) if tail.isdigit() else zlib.crc32(robot_id.encode())


class RobotAgent(Agent):
    """One robot: wander, find, elect, follow or lead, navigate and push."""

    kind = "robot"

    def __init__(self, options: AgentOptions, *, params: Params | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        super().__init__(options)
        self.params = params or load_params(options.scenario, options.params)
        b, index = self.params.behaviour, robot_index(self.id)
        self._clock = clock
        self.beliefs = Beliefs(clock())
        self.wander = Wander(np.random.default_rng([options.seed, index]), self.params.robot, b)
        self.mover = Mover(self.params.robot, b)
        self.member = Member(self.id, self.mover, lambda msg: self.leadership.send_own(msg))
        self.leadership = Leadership(self.id, self.params, self.beliefs, self.member,
                                     self._publish, clock,
                                     np.random.default_rng([options.seed, index, 1]))
        self.leadership.restarted = restarts() > 0
        self.leadership.first_beat_wait = silence_timeout(self.heartbeat_period, b.peer_timeout)
        self._vision: Subscription | None = None  # vision/state, set up in setup()

    # --- lifecycle -----------------------------------------------------------------------------

    async def setup(self) -> None:
        """Subscribe to everything a robot listens to."""
        bus, lead, then = self.bus, self.leadership, self._then_update
        bus.subscribe(t.SENSE, self.on_sense, id=self.id)
        self._vision = bus.subscribe(t.WORLD_STATE, then(self.on_world_state),
                                     poll=self.params.behaviour.vision_poll)
        bus.subscribe(t.GOAL, then(self.on_goal))
        bus.subscribe(t.BOX_FOUND, then(self.on_box_found))
        bus.subscribe(t.LEADER, then(self.on_leader))
        bus.subscribe(t.COMMAND, then(self.on_command))
        bus.subscribe(t.BEGIN, then(self.on_begin))
        bus.subscribe(t.DONE, then(lead.on_done))
        bus.subscribe(t.READY, then(lead.on_ready))
        bus.subscribe(t.BLOCKED, then(lead.on_blocked))
        bus.subscribe(t.ADVICE, then(lead.on_advice))
        bus.subscribe(t.HEARTBEAT, lead.on_heartbeat, poll=self.params.behaviour.heartbeat_poll)
        bus.watch_alive(lead.on_alive)
        self.state = RobotMode.WANDER

    def _then_update(self, handler: Callable[[M], None]) -> Callable[[M], None]:
        """``handler``, then refresh ``self.state`` (the heartbeat shows it)."""
        def handle(msg: M) -> None:
            handler(msg)
            self._update_state()
        return handle

    async def run(self) -> None:
        """Check the wall-clock timers until told to stop."""
        await every(self.params.behaviour.wall_tick, self.on_wall_tick, self.stopping)

    def heartbeat_info(self) -> dict[str, str | int | float | bool | None]:
        """Term, leader, round and phase for the log; ``found_at`` for the team's failover."""
        lead = self.leadership
        return {"term": lead.election.term, "leader": lead.election.leader,
                "found_at": lead.found_at, "round": self.member.round,
                "member": self.member.phase,
                "lead": lead.coordinator.phase if lead.coordinator else None,
                **lead.known_finds()}

    def on_wall_tick(self) -> None:
        """Wall-clock timers: failure detection, the leader's heartbeat, Advice timeouts."""
        self.leadership.on_wall_tick()
        self._update_state()

    # --- the control tick ----------------------------------------------------------------------

    def on_sense(self, sense: m.Sense) -> None:
        """Answer this tick with exactly one Drive or Push (a zero Drive if deciding fails)."""
        if self._vision is not None:
            self._vision.drain()  # vision's estimate of the last tick first, in this wake-up
        self.beliefs.on_sense(sense)
        self.bus.sim_time = self.beliefs.sim_time
        try:
            reply = self._decide(sense)
        except Exception:
            self.bus.publish(t.DRIVE, m.Drive(robot=self.id, tick=sense.tick, vx=0.0, vy=0.0),
                             id=self.id)
            raise
        if isinstance(reply, m.Push):
            self.bus.publish(t.PUSH, reply, id=self.id)
        else:
            self.bus.publish(t.DRIVE, reply, id=self.id)
        self._update_state()

    def _decide(self, sense: m.Sense) -> m.Drive | m.Push:
        lead = self.leadership
        tick = Tick(sense, self.beliefs.sim_time, self.beliefs.box, self.beliefs.obstacles,
                    self.beliefs.still)
        if sense.touching_box and lead.found_at is None and tick.box is not None:
            lead.found(tick.box, tick.now)
        if lead.done or lead.deciding(tick.now):
            return tick.drive()  # finished, or the finder stays at the box while the team decides
        if lead.coordinator is not None:
            self._lead_tick(sense)
        if lead.election.leader is not None or self.member.phase != MemberPhase.IDLE:
            return self.member.step(tick)
        if sense.box is not None and lead.found_at is None:
            return tick.drive(self._touch(tick, sense.box))
        if tick.box is not None:  # reported by a team-mate: go and wait by the box
            return self.member.step(tick)
        return tick.drive(self.wander.velocity(sense, tick.now))

    def _touch(self, tick: Tick, box: m.Pose) -> tuple[float, float]:
        """Velocity toward the nearest point of a box in sight."""
        r = self.params.robot
        return self.mover.to_target(tick.scene, nearest_target(box, r.box_size, r.radius,
                                                               tick.position))

    def _lead_tick(self, sense: m.Sense) -> None:
        coordinator = self.leadership.coordinator
        assert coordinator is not None
        coordinator.on_tick()
        # Vision silent: the leader's own sensor still sees the box it stands at.
        silent = self._clock() - self.beliefs.vision_wall > self.params.behaviour.vision_timeout
        if silent and sense.box is not None:
            coordinator.on_observation(WorldView(sense.box, self.beliefs.sim_time,
                                                   obstacles=self.beliefs.obstacles))

    def _update_state(self) -> None:
        lead = self.leadership
        if lead.done:
            self.state = RobotMode.DONE
        elif lead.coordinator is not None:
            self.state = f"{LEAD_PREFIX}{lead.coordinator.phase}"
        elif lead.election.deciding:
            self.state = RobotMode.ELECTION
        elif self.member.phase != MemberPhase.IDLE:
            self.state = self.member.phase
        elif lead.election.leader is not None or lead.found_at is not None:
            self.state = RobotMode.FOLLOW
        elif self.beliefs.sense is not None and self.beliefs.sense.box is not None:
            self.state = RobotMode.FOUND
        else:
            self.state = RobotMode.FOLLOW if self.beliefs.box is not None else RobotMode.WANDER

    # --- the world's and the team's messages ---------------------------------------------------

    def on_world_state(self, ws: m.WorldState) -> None:
        """Vision's estimate: goal, obstacles, the box; the leader's trigger for each round."""
        had_goal = self.beliefs.goal
        self.beliefs.on_world_state(ws, self._clock())
        coordinator = self.leadership.coordinator
        if coordinator is None:
            return
        if had_goal is None and self.beliefs.goal is not None:
            coordinator.on_goal(self.beliefs.goal)
        if ws.box is not None and not ws.stale:
            coordinator.on_observation(WorldView(
                ws.box, ws.header.sim_time, {r.id: (r.x, r.y) for r in ws.robots},
                self.beliefs.obstacles))

    def on_goal(self, msg: m.Goal) -> None:
        """A (new) goal: everybody adopts it; the leader re-plans."""
        if msg.goal != self.beliefs.goal:
            self.beliefs.goal = msg.goal
            if self.leadership.coordinator is not None:
                self.leadership.coordinator.on_goal(msg.goal)

    def on_box_found(self, msg: m.BoxFound) -> None:
        """A team-mate reached the box: where it is, and a claim to leadership."""
        self.leadership.on_box_found(msg)
        self.beliefs.report_box(msg.box, msg.header.sim_time)

    def on_leader(self, msg: m.Leader) -> None:
        """A leader's announcement: who leads, and where the box is (a robot that restarted
        learns of the box from it: the BoxFound messages went out before it was back)."""
        self.leadership.on_leader(msg)
        if not self.leadership.election.stale(msg.term):
            self.beliefs.report_box(msg.box, msg.header.sim_time)

    def on_command(self, msg: m.Command) -> None:
        """The leader's command for a round."""
        if self.leadership.admit(msg):
            self.member.on_command(msg, self.beliefs.sim_time)

    def on_begin(self, msg: m.Begin) -> None:
        """Begin transportation."""
        if self.leadership.admit(msg):
            self.member.on_begin(msg, self.beliefs.sim_time)

    def _publish(self, msg: m.Message) -> m.Message:
        sent: m.Message = self.bus.publish(t.topic_of(type(msg)), msg)
        return sent
