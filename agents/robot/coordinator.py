"""The leader's coordination of one transport round after another (§V).

One round: a fresh box observation → ``StrategyRequest`` → ``Advice`` (or, when the learner is
silent or gone, the leader's fallback) → ``Command`` → ``Ready`` from every assigned robot →
``Begin`` → push for ``duration`` → settle → ``Experience`` → the next round. ``Begin`` is sent
only once the Ready of every robot assigned in *this* round's Command has arrived. A ``Blocked``,
a lost team-mate or the assemble timeout re-plans under a new round number; after
``fallback_after_failures`` failed rounds in a row (or with a team of one, which the learner does
not plan for) the leader plans itself, avoiding the contact points that were blocked. Until
the box moves on, every request also lists the contacts robots kept failing to get to
(``StrategyRequest.unreached``: missed twice, by Blocked robots or at the assemble timeout), so
that the learner's next strategy does not send a robot back there.
With ``use_learner = 0`` (``boxpush run --strategy plan``: no learner process at all) every round
is the leader's own plan. Stagnation (the box barely moved over the last few pushes) is passed on as
``StrategyRequest.stagnant``; an unchanged answer is then perturbed here, and a stagnation
that lasts ``stagnant_takeover`` rounds gets one round of the leader's own plan.

Timers: round timing counts sim time (from the agent's latest Sense/WorldState); the Advice
timeout counts wall time (it detects a hung learner). The coordinator never waits: the agent
calls it on messages and ticks, and it sends through ``send``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Literal

import numpy as np

from agents.robot import plans, strategy
from agents.robot.params import Params
from protocol.messages import (
    Advice,
    Assignment,
    Begin,
    Blocked,
    Command,
    Done,
    Experience,
    GoalPose,
    Message,
    Obstacle,
    Pose,
    Ready,
    StrategyRequest,
)
from world.geometry import Point

__all__ = ["Coordinator", "LeadPhase", "Source", "WorldView"]

#: Who chose a round's strategy (``Command.source``).
Source = Literal["ga", "rl", "leader"]


@dataclass(frozen=True)
class WorldView:
    """A fresh, trusted estimate of the world (a non-stale WorldState, or the leader's sensor)."""

    box: Pose
    sim_time: float
    robots: dict[str, Point] = field(default_factory=dict)
    obstacles: tuple[Obstacle, ...] = ()


@dataclass
class _Round:
    """The bookkeeping of the round in progress."""

    number: int
    goal: GoalPose
    state: int = 0
    source: Source = "leader"
    action: int | None = None
    command: Command | None = None
    ready: set[str] = field(default_factory=set)
    before: Pose | None = None
    started: float = 0.0
    #: sim time its Experience's round_time runs from: the start of the first round after the
    #: last Experience, so rounds that failed in between count in the one that pushed
    opened: float = 0.0
    #: the longest push the learner advised (None: the leader's own, ``push_duration``)
    push_length: float | None = None
    approach: float | None = None  #: and the fraction of what is left near the goal
    duration: float = 1.0
    push_end: float = 0.0
    asked_at: float = 0.0
    attempts: int = 0
    rejected: list[float] = field(default_factory=list)  #: advice contacts nobody can reach


class LeadPhase(StrEnum):
    """Where the leader is in a round (``lead:<phase>`` in its heartbeat: the wire's values)."""

    OBSERVE = "observe"  #: waiting for a fresh estimate of the box to start a round
    ADVICE = "advice"  #: asked the learner, waiting for its Advice
    ASSEMBLE = "assemble"  #: Command sent, waiting for every assigned robot's Ready
    PUSH = "push"  #: Begin sent, the robots push
    SETTLE = "settle"  #: pushed, waiting for the box to come to rest before measuring it
    DONE = "done"  #: the goal is reached


class Coordinator:
    """The leader's round state machine (its phases: :class:`LeadPhase`)."""

    def __init__(self, me: str, term: int, first_round: int, goal: GoalPose | None,
                 params: Params, send: Callable[[Message], None],
                 team: Callable[[], list[str]], learner_gone: Callable[[], bool],
                 clocks: tuple[Callable[[], float], Callable[[], float]],
                 rng: np.random.Generator) -> None:
        """``clocks`` is (sim, wall): the agent's latest sim time and its wall clock."""
        self.me, self.term = me, term
        self.goal = goal
        self.phase = LeadPhase.OBSERVE
        self._p, self._send, self._team, self._learner_gone = params, send, team, learner_gone
        self._now, self._clock = clocks
        self._rng = rng
        self._round = _Round(first_round - 1, goal or GoalPose(x=0.0, y=0.0))
        self._since = self._now()  # a round starts on an estimate made after this sim time
        self._latest: WorldView | None = None
        self._failures = 0
        # Contacts robots could not get to since the box last moved, each with how often a
        # robot failed there or next to it (a timeout counts as ``unreached_after`` at once).
        self._missed: dict[float, int] = {}
        self._settled: list[Point] = []
        self._last: Command | None = None
        self._unresponsive = False
        self._speed: float | None = None  # the box's speed under the last push (units/s)
        # The round of the last Experience sent in this term (0: none): the learner waits for
        # that one before it answers, not for round - 1's, which a failed round never sends.
        self._experienced = 0
        # When the rounds since the last Experience began (None: none has begun since).
        self._open_since: float | None = None

    @property
    def round(self) -> int:
        """The current round number."""
        return self._round.number

    @property
    def command(self) -> Command | None:
        """The current round's Command, once sent."""
        return self._round.command

    @property
    def ready(self) -> frozenset[str]:
        """The robots whose Ready for the current round has arrived."""
        return frozenset(self._round.ready)

    @property
    def stagnant(self) -> int:
        """How many consecutive rounds the box has been stagnant."""
        k, p = self._p.behaviour.stagnation_rounds, self._p.behaviour
        count = 0
        while len(self._settled) > k + count and math.dist(
                self._settled[-1 - count], self._settled[-1 - count - k]) < p.stagnation_distance:
            count += 1
        return count

    # --- inputs --------------------------------------------------------------------------------

    def on_observation(self, obs: WorldView) -> None:
        """A fresh box estimate: may start a round or finish one."""
        self._latest = obs
        if self.phase == LeadPhase.OBSERVE and obs.sim_time >= self._since:
            self._start(obs)
        elif self.phase == LeadPhase.SETTLE and obs.sim_time >= self._since:
            self._finish(obs)

    def on_goal(self, goal: GoalPose) -> None:
        """A new goal: rounds still gathering re-plan now; a push under way finishes first."""
        if goal == self.goal or self.phase == LeadPhase.DONE:
            return
        self.goal = goal
        if self.phase in (LeadPhase.ADVICE, LeadPhase.ASSEMBLE):
            self._replan(failed=False)

    def on_advice(self, msg: Advice) -> None:
        """The learner's answer for the current round."""
        if self.phase != LeadPhase.ADVICE or (msg.term, msg.round) != (self.term, self.round):
            return
        self._unresponsive = False
        team, obs = self._team(), self._latest
        assignments = [a for a in msg.assignments if a.robot in team]
        if obs is not None:
            assignments = plans.spaced(assignments, obs.box, self._p.robot)
        unreachable = [] if obs is None else [
            a.beta for a in assignments
            if not plans.reachable(a.beta, obs.box, obs.obstacles, self._p.robot,
                                   self._p.behaviour)]
        if not assignments or unreachable:
            # Nobody left to do it, or a contact nobody can get to (against a wall, an
            # obstacle): waiting for the Blocked would only lose the round. The Experience
            # tells the learner which contacts it was, so that it learns to stand off.
            self._round.rejected = unreachable
            self._command(self._fallback(), "leader")
            return
        self._round.state = msg.state
        self._round.push_length, self._round.approach = msg.push_length, msg.approach
        proposal = msg.ga if msg.choice == "ga" else msg.rl
        self._round.action = proposal.action
        self._command(assignments, msg.choice)

    def on_ready(self, msg: Ready) -> None:
        """A robot is at its contact point: Begin once every assigned robot is."""
        cmd = self._round.command
        if self.phase != LeadPhase.ASSEMBLE or cmd is None or (msg.term, msg.round) != (
                self.term, self.round):
            return
        self._round.ready.add(msg.robot)
        if {a.robot for a in cmd.assignments} <= self._round.ready:
            self._begin()

    def on_blocked(self, msg: Blocked) -> None:
        """A robot cannot reach its contact point: re-plan with a new round."""
        cmd = self._round.command
        if self.phase != LeadPhase.ASSEMBLE or cmd is None or (msg.term, msg.round) != (
                self.term, self.round):
            return
        self._unreached([a.beta for a in cmd.assignments if a.robot == msg.robot], 1)
        self._replan(failed=True)

    def on_tick(self) -> None:
        """Sim-time timers: the end of a push, the assemble timeout."""
        b, now = self._p.behaviour, self._now()
        if self.phase == LeadPhase.PUSH and now >= self._round.push_end:
            self.phase, self._since = LeadPhase.SETTLE, self._round.push_end + b.settle_time
        elif self.phase == LeadPhase.ASSEMBLE and now - self._round.started > b.assemble_timeout:
            # The robots still walking did not get there: their contacts count as a Blocked's.
            cmd = self._round.command
            self._unreached([] if cmd is None else [
                a.beta for a in cmd.assignments if a.robot not in self._round.ready],
                b.unreached_after)
            self._replan(failed=True)

    def replan(self) -> None:
        """Start the current round over (its messages may not have gone out)."""
        if self.phase in ("advice", "assemble", "push", "settle"):
            self._replan(failed=False)

    def on_wall(self) -> None:
        """Wall-time timers: the Advice timeout, a team-mate lost while assembling."""
        cmd = self._round.command
        if self.phase == LeadPhase.ADVICE and self._clock() - self._round.asked_at > (
                self._p.behaviour.advice_timeout):
            self._ask_again()
        elif self.phase == LeadPhase.ASSEMBLE and cmd is not None:
            team = self._team()
            if any(a.robot not in team for a in cmd.assignments):
                self._replan(failed=False)

    # --- the round -----------------------------------------------------------------------------

    def _start(self, obs: WorldView) -> None:
        if self.goal is None:
            return  # no goal heard yet: the next observation tries again
        b = self._p.behaviour
        if strategy.goal_reached(obs.box, self.goal, self._p.robot, b.goal_fraction):
            self.phase = LeadPhase.DONE
            self._send(Done(term=self.term, rounds=max(self.round, 0), sim_time=obs.sim_time))
            return
        now = self._now()
        if self._open_since is None:
            self._open_since = now
        self._round = _Round(self.round + 1, self.goal, started=now, opened=self._open_since,
                             before=obs.box)
        self._round.state = strategy.alpha_bin(strategy.alpha(obs.box, self.goal), b.alpha_bins)
        if (not b.use_learner or self._failures >= b.fallback_after_failures
                or self._learner_gone()
                or self.stagnant >= b.stagnant_takeover or len(self._team()) < 2):
            self._command(self._fallback(), "leader")
            return
        self.phase = LeadPhase.ADVICE
        self._ask()

    def _ask(self) -> None:
        obs, r = self._latest, self._round
        assert obs is not None
        r.asked_at, r.attempts = self._clock(), r.attempts + 1
        self._send(StrategyRequest(term=self.term, round=r.number, leader=self.me,
                                   robots=self._team(), box=obs.box, goal=r.goal,
                                   obstacles=list(obs.obstacles), stagnant=self.stagnant,
                                   last_experience=self._experienced,
                                   unreached=self._told_unreached()))

    def _ask_again(self) -> None:
        attempts = 1 if self._unresponsive else self._p.behaviour.advice_attempts
        if self._round.attempts < attempts and not self._learner_gone():
            self._ask()
            return
        self._unresponsive = True  # later rounds wait for one timeout only, until it answers
        self._command(self._fallback(), "leader")

    def _fallback(self) -> list[Assignment]:
        obs = self._latest
        assert obs is not None
        return plans.fallback(obs.box, self._round.goal, self._team(), obs.robots,
                              obs.obstacles, self._p.robot, self._p.behaviour,
                              list(self._missed))

    def _command(self, assignments: Sequence[Assignment], source: Source) -> None:
        if not assignments:  # nobody can stand anywhere useful: try again on the next estimate
            self._replan(failed=True)
            return
        if self.stagnant and self._last is not None and plans.same_strategy(
                assignments, self._last.assignments):
            # The box is stuck and the plan did not change: try a nearby, different one.
            assignments = plans.perturb(assignments, self._rng, self._p.robot,
                                           self._p.behaviour)
            source = "leader"
        obs = self._latest
        if obs is not None:  # the same pushes, by the robots that get there soonest
            assignments = plans.match(assignments, obs.robots, obs.box, self._p.robot)
        r = self._round
        assert r.before is not None  # set when the round started
        r.source, r.action = source, None if source == "leader" else r.action
        # Time the push against where it aims (round an obstacle: the next waypoint), so that
        # a long push does not carry the box past a corner of its way.
        aim = plans.aim(r.before, r.goal, obs.obstacles if obs else (), self._p.robot)
        r.duration = strategy.step_duration(
            r.before, aim, self._p.behaviour, self._speed, final=aim == r.goal,
            longest=None if source == "leader" else r.push_length,
            approach=None if source == "leader" else r.approach)
        r.command = Command(term=self.term, round=r.number, assignments=list(assignments),
                            duration=r.duration, source=source)
        r.ready, r.started, self.phase = set(), self._now(), LeadPhase.ASSEMBLE
        self._send(r.command)

    def _begin(self) -> None:
        r = self._round
        r.before = self._latest.box if self._latest else r.before
        r.push_end = self._now() + r.duration
        self.phase = LeadPhase.PUSH
        self._send(Begin(term=self.term, round=self.round, duration=r.duration))

    def _finish(self, obs: WorldView) -> None:
        r, cmd, b = self._round, self._round.command, self._p.behaviour
        assert cmd is not None and r.before is not None
        goal_now = self.goal or r.goal
        self._send(Experience(
            term=self.term, round=r.number, source=r.source, state=r.state,
            action=r.action, assignments=cmd.assignments,
            reward=strategy.reward(r.before, obs.box, r.goal, b.orientation_weight),
            next_state=strategy.alpha_bin(strategy.alpha(obs.box, goal_now), b.alpha_bins),
            box_before=r.before, box_after=obs.box, goal=r.goal, duration=r.duration,
            rejected=[b % 1.0 for b in r.rejected],
            round_time=max(0.0, obs.sim_time - r.opened)))
        self._experienced, self._open_since = r.number, None
        self._settled.append((obs.box.x, obs.box.y))
        if r.duration > 0.0:
            self._speed = math.hypot(obs.box.x - r.before.x, obs.box.y - r.before.y) / r.duration
        self._failures, self._last = 0, cmd
        if math.dist((obs.box.x, obs.box.y), (r.before.x, r.before.y)) >= b.stagnation_distance:
            # The box moved: the ways to its faces may be open again.
            self._missed = {}
        self.phase = LeadPhase.OBSERVE
        self._start(obs)

    def _unreached(self, betas: Sequence[float], weight: int) -> None:
        """Remember contacts a robot could not get to (once each: the box may stay put a while),
        and count the miss against every remembered contact near it."""
        near = self._p.behaviour.unreached_near
        for beta in betas:
            self._missed.setdefault(beta, 0)
            for other in self._missed:
                if abs(math.remainder(beta - other, 1.0)) <= near:
                    self._missed[other] += weight

    def _told_unreached(self) -> list[float]:
        """The contacts the learner is told to leave out: those missed ``unreached_after`` times.
        One Blocked alone is not enough: it fires after a few seconds without progress, often
        behind a team-mate still on its way, and the same contact asked again is then mostly
        reached (issue 13's obstacle logs: leaving out every Blocked contact lost rounds)."""
        after = self._p.behaviour.unreached_after
        return [b for b, n in self._missed.items() if n >= after]

    def _replan(self, *, failed: bool) -> None:
        self._failures += int(failed)
        self.phase, self._since = LeadPhase.OBSERVE, self._now()
        self._round.command = None
