"""Who leads, seen from one robot, and the leader's coordinator while it leads.

This is the glue between the pure :class:`~agents.robot.election.Election` bookkeeping, the
team's liveness (:class:`~agents.robot.team.Team`), the leader's round
:class:`~agents.robot.coordinator.Coordinator` and the robot's own
:class:`~agents.robot.member.Member`: it fences every team message by term, starts and stops
the coordinator as the leadership changes, sends the leader's ``Leader`` heartbeat and runs the
failover check on wall-clock ticks. The leader's own Commands and Begins reach its member
directly (and again over the bus, harmlessly: the member is idempotent).

The leader keeps every ``Experience`` it sent and sends them all again when the learner comes
back (its token and heartbeats return after a crash or a freeze): the learner takes each in once
(it records their ids), so the rounds it missed while down are learned after all.

Two fences keep a term to one commander. *Quorum*: a robot takes over only while it hears a
majority of the agents it knows (itself included: robots, world, vision, learner, recorder),
so robots cut off from the rest (a router restart drops every session at once) do not each
elect themselves, while robots that die one by one are replaced down to the last.
*Quarantine*: a leader that finds it was itself frozen sends no ``Command``, ``Begin``,
``Done`` or ``Leader`` for ``leader_timeout + leader_period`` after it wakes: long enough to
hear the higher term the others elected meanwhile and step down; if none comes it re-plans
the round and leads on.

Failure detection runs on this robot's *own* wall clock minus the time it was itself frozen
(:meth:`Leadership.wall`): a robot resumed after a SIGSTOP finds every peer "silent" for the
length of its freeze, while their heartbeats and Leader messages are only waiting in its
inboxes. Without the correction it would depose a healthy leader the moment it wakes up.
"""

from __future__ import annotations

import logging
from collections.abc import Callable

import numpy as np

from agents.robot.beliefs import Beliefs
from agents.robot.coordinator import Coordinator
from agents.robot.election import Election
from agents.robot.member import Member
from agents.robot.params import Params
from agents.robot.team import Team
from protocol import messages as m

__all__ = ["Leadership"]

log = logging.getLogger(__name__)


def _seconds(value: object) -> float | None:
    """A heartbeat field as seconds, if it is a number."""
    if isinstance(value, bool) or not isinstance(value, float | int):
        return None
    return float(value)


class Leadership:
    """Election, failover and (while leading) the coordinator of one robot."""

    def __init__(self, me: str, params: Params, beliefs: Beliefs, member: Member,
                 publish: Callable[[m.Message], m.Message], clock: Callable[[], float],
                 rng: np.random.Generator) -> None:
        self.me, self.params = me, params
        self._beliefs, self._member, self._publish, self._clock = beliefs, member, publish, clock
        self._rng = rng
        self._frozen = 0.0
        self._last_tick: float | None = None
        b = params.behaviour
        self.election = Election(me, b, self.wall)
        self.team = Team(me, b.peer_timeout, self.wall)
        self.coordinator: Coordinator | None = None
        self.found_at: float | None = None
        self.done = False
        self.max_round = 0
        self._last_announce = -1.0e9
        #: Every Experience this robot sent as leader, for a learner that comes back.
        self.experiences: list[m.Experience] = []
        self._learner_alive = True
        self._quarantine_until = -1.0e9
        #: Commands/Begins/Dones/Leaders held back by the quarantine (for tests and the log).
        self.withheld = 0
        self._held = False
        self._window_wall = 0.0
        #: A restarted robot joins a team that may already have a leader (see ``deciding``).
        self.restarted = False
        #: How long a restarted robot waits for its first team-mate's heartbeat: the silence
        #: after which a peer counts as hung (longer in a large team, which beats more slowly).
        self.first_beat_wait = b.peer_timeout

    # --- this robot ----------------------------------------------------------------------------

    def found(self, box: m.Pose, now: float) -> None:
        """This robot reached the box: tell the team and, if nobody leads, stand for election."""
        self.found_at = now
        self._publish(m.BoxFound(robot=self.me, box=box, found_at=now))
        self.election.open_window(now)
        self._window_wall = self.wall()

    def deciding(self, now: float) -> bool:
        """True while this robot's election window is open (it holds still meanwhile)."""
        if not self.election.deciding:
            return False
        if self.restarted and self._team_unheard() and \
                self.wall() - self._window_wall < self.first_beat_wait:
            # A restarted robot that has heard none of its team-mates' heartbeats yet cannot know
            # whether someone leads: at --speed max its sim-time window closes long before the
            # first heartbeat (wall time) arrives, and it would lead the current term a second
            # time. It waits for one (their heartbeats name the leader), or a peer timeout.
            return True
        if self.election.close_window(now):
            self._lead()
        return self.election.deciding

    # --- the team's messages -------------------------------------------------------------------

    def on_box_found(self, msg: m.BoxFound) -> None:
        """A team-mate's claim to leadership."""
        self.election.record_found(msg.robot, msg.found_at)

    def on_leader(self, msg: m.Leader) -> None:
        """A leader's announcement or heartbeat (older terms are fenced off)."""
        if self.election.stale(msg.term):
            return
        term = self.election.term
        if not self.election.on_leader(msg):
            return
        if self.coordinator is not None and not self.election.leading:
            log.info("%s steps down: %s leads term %d", self.me, msg.leader, msg.term)
            self.coordinator = None
            self._member.drop()
        elif self.election.term != term:
            self._member.drop()

    def admit(self, msg: m.Command | m.Begin) -> bool:
        """True for a Command/Begin of the current term; a newer term names its sender leader."""
        if self.election.stale(msg.term):
            return False
        if msg.term > self.election.term:
            self.on_leader(m.Leader(term=msg.term, leader=msg.header.sender,
                                    found_at=msg.header.sim_time))
        self.election.on_leader_sign(msg.term, msg.header.sender)
        if isinstance(msg, m.Command):
            self.max_round = max(self.max_round, msg.round)
        return msg.term == self.election.term

    def on_done(self, msg: m.Done) -> None:
        """The task is complete: everybody stops."""
        if not self.election.stale(msg.term):
            self.done = True
            self._member.drop()

    def on_ready(self, msg: m.Ready) -> None:
        """A robot's Ready (only the leader cares)."""
        if self.coordinator is not None:
            self.coordinator.on_ready(msg)

    def on_blocked(self, msg: m.Blocked) -> None:
        """A robot's Blocked (only the leader cares)."""
        if self.coordinator is not None:
            self.coordinator.on_blocked(msg)

    def on_advice(self, msg: m.Advice) -> None:
        """The learner's advice (only the leader cares)."""
        if self.coordinator is not None:
            self.coordinator.on_advice(msg)

    def on_heartbeat(self, msg: m.Heartbeat) -> None:
        """Liveness of every agent. Robots' heartbeats also carry their ``found_at``, so a robot
        that joined late or was restarted learns who reached the box first without the original
        ``BoxFound`` messages, and the failover order agrees across the team; and what they know
        of everyone's (``found:<robot>``), so a restarted robot gets its own back from them."""
        self.team.on_heartbeat(msg)
        if msg.kind != "robot" or msg.agent == self.me:
            return
        found = _seconds(msg.info.get("found_at"))
        if found is not None:
            self.election.record_found(msg.agent, found)
        self._adopt_reported_leader(msg)
        mine = _seconds(msg.info.get(f"found:{self.me}"))
        if mine is not None and self.found_at is None:
            log.info("%s remembers from %s that it found the box at %.1f s", self.me,
                     msg.agent, mine)
            self.found_at = mine
            self.election.record_found(self.me, mine)

    def _team_unheard(self) -> bool:
        return not any(r != self.me and self.team.heard_since(r, -1.0)
                       for r in self.team.robots())

    def _adopt_reported_leader(self, msg: m.Heartbeat) -> None:
        """A team-mate's heartbeat names the leader it follows: a robot that knows of no leader
        (restarted, or joined late) follows it too, instead of electing itself in that term.
        Its Leader messages confirm it; if it is gone, the failover timer replaces it."""
        term, leader = msg.info.get("term"), msg.info.get("leader")
        if not isinstance(term, int) or isinstance(term, bool) or term <= 0:
            return
        if not isinstance(leader, str) or leader == self.me or self.team.gone(leader):
            return
        if self.election.leader is None and term >= self.election.term:
            claim = self.election.found.get(leader, msg.header.sim_time)
            self.on_leader(m.Leader(term=term, leader=leader, found_at=claim))

    def known_finds(self) -> dict[str, str | int | float | bool | None]:
        """``found:<robot>`` for every find this robot knows of (its heartbeat carries them)."""
        return {f"found:{robot}": at for robot, at in sorted(self.election.found.items())}

    def on_alive(self, agent: str, alive: bool) -> None:
        """A liveliness token came or went; a vanished leader is replaced on the next wall
        tick, not here: a leader that finished sends ``Done`` and exits, and its Done travels on
        another subscription that may be delivered after this token news."""
        self.team.on_token(agent, alive)

    # --- wall-clock timers ---------------------------------------------------------------------

    def wall(self) -> float:
        """Wall time without the spells this robot itself was frozen."""
        return self._clock() - self._frozen

    def _count_stall(self) -> None:
        now, last = self._clock(), self._last_tick
        b = self.params.behaviour
        if last is not None and now - last > b.stall_after:
            log.warning("%s was frozen for %.1f s: not counted against the others",
                        self.me, now - last)
            self._frozen += now - last - b.wall_tick
            if self.coordinator is not None:
                self._quarantine_until = self.wall() + b.leader_timeout + b.leader_period
        self._last_tick = now

    def _quarantined(self) -> bool:
        """True while a leader that was frozen waits to hear whether it was replaced."""
        if self._last_tick is not None and (
                self._clock() - self._last_tick > self.params.behaviour.stall_after):
            self._count_stall()  # woken by a message before the wall tick noticed the freeze
        return self.wall() < self._quarantine_until

    def _quorum(self) -> bool:
        """True while this robot hears a majority of the agents it knows (itself included)."""
        known = self.team.known()
        return 2 * sum(self.team.alive(a) for a in known) > len(known)

    def on_wall_tick(self) -> None:
        """Failure detection, the leader's heartbeat, the coordinator's wall timers."""
        self._count_stall()
        self._failover()
        self._watch_learner()
        if self.coordinator is None:
            return
        if self._held and not self._quarantined():
            self._held = False
            log.info("%s: no higher term while it was frozen; re-planning the round", self.me)
            self.coordinator.replan()
        if self.wall() - self._last_announce >= self.params.behaviour.leader_period:
            self._announce()
        self.coordinator.on_wall()

    def _failover(self) -> None:
        if self.done:
            return
        t = self.team
        if not self._quorum():
            return  # cut off: a minority must not elect itself (the others may still lead)
        if self.election.check(self._beliefs.sim_time, t.robots(), t.gone, t.heard_since):
            self._lead()

    def _watch_learner(self) -> None:
        alive = self.team.alive("learner")
        back, self._learner_alive = alive and not self._learner_alive, alive
        if back and self.coordinator is not None:
            log.info("%s: the learner is back; resending %d experiences", self.me,
                     len(self.experiences))
            for exp in self.experiences:
                self._publish(exp)

    # --- leading -------------------------------------------------------------------------------

    def _lead(self) -> None:
        """Become the leader of the election's current term."""
        log.info("%s leads term %d", self.me, self.election.term)
        self._member.drop()
        self.coordinator = Coordinator(
            self.me, self.election.term, self.max_round + 1, self._beliefs.goal, self.params,
            self._send, self.team.robots, lambda: self.team.gone("learner"),
            (lambda: self._beliefs.sim_time, self.wall), self._rng)
        self._announce()

    def _announce(self) -> None:
        self._last_announce = self.wall()
        if self._withhold():
            return
        self._publish(m.Leader(term=self.election.term, leader=self.me, box=self._beliefs.box,
                               found_at=self.election.my_claim(self._beliefs.sim_time)))

    def _withhold(self) -> bool:
        if not self._quarantined():
            return False
        self.withheld += 1
        self._held = True
        return True

    def _send(self, msg: m.Message) -> None:
        """The coordinator's messages: sent, and handed to this robot's own member directly."""
        if isinstance(msg, m.Command | m.Begin | m.Done) and self._withhold():
            return
        sent = self._publish(msg)
        now = self._beliefs.sim_time
        if isinstance(sent, m.Command):
            self.max_round = max(self.max_round, sent.round)
            self._member.on_command(sent, now)
        elif isinstance(sent, m.Begin):
            self._member.on_begin(sent, now)
        elif isinstance(sent, m.Done):
            self.on_done(sent)
        elif isinstance(sent, m.Experience):
            self.experiences.append(sent)

    def send_own(self, msg: m.Message) -> None:
        """The member's Ready/Blocked: sent, and handed to this robot's coordinator directly."""
        sent = self._publish(msg)
        if isinstance(sent, m.Ready):
            self.on_ready(sent)
        elif isinstance(sent, m.Blocked):
            self.on_blocked(sent)
