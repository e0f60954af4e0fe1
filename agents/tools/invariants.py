"""The invariants ``boxpush check`` proves from a log, each a small pure class fed in log order.

Every checker sees each decoded message (with the index of the log part it was in) and, at the
end, returns the first violation it found, or ``None``. They judge what the log shows; a
message that fell into a gap between parts (a recorder restart) is not there to judge, so
checks that need an earlier message of the same round skip rounds that straddle a gap.

* :class:`OneLeaderPerTerm`: at most one robot sends ``Command``/``Begin``/``Done`` of a term.
* :class:`BeginAfterReady`: no ``Begin`` before the ``Ready`` of every robot its round's
  ``Command`` assigned (of that term and round).
* :class:`PushInRound`: a ``Push`` only from a robot assigned in a round that began, within that
  round's push window (sim time).
* :class:`ExperiencesLearned`: every ``Experience`` a term's leader sent is among the ids of
  the learner's final knowledge base (its last ``end`` snapshot).
* :class:`ClockForward`: the world's sim time never goes back.
* :class:`GoalReached`: the world saw the box at its goal, and the leader said ``Done``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

from protocol import messages as m

__all__ = ["CHECKERS", "BeginAfterReady", "Checker", "ClockForward", "ExperiencesLearned",
           "GoalReached", "OneLeaderPerTerm", "PushInRound", "all_checkers"]

#: Sim seconds of slack around a round's push window (a tick and the settling).
PUSH_SLACK_S = 0.5
#: Sim seconds after the Begin's stamp by which a robot's first Push of the round must come
#: (the Begin's way to it; at --speed max 2 s of sim time are ~45 ms of wall time).
BEGIN_LATE_S = 2.0


class Checker:
    """One invariant: ``see`` every message in log order, then ``verdict``."""

    name = "invariant"

    def see(self, msg: m.Message, part: int) -> None:
        """One message of the log (``part``: which file of the set it came from)."""

    def verdict(self) -> str | None:
        """The first violation found, or None."""
        return None


class OneLeaderPerTerm(Checker):
    """At most one commanding leader per term."""

    name = "one leader per term"

    def __init__(self) -> None:
        self.leaders: dict[int, str] = {}
        self._first: str | None = None

    def see(self, msg: m.Message, part: int) -> None:
        if not isinstance(msg, m.Command | m.Begin | m.Done) or self._first:
            return
        sender = msg.header.sender
        leader = self.leaders.setdefault(msg.term, sender)
        if leader != sender:
            self._first = (f"term {msg.term} was commanded by {leader} and by {sender} "
                           f"({type(msg).__name__} round "
                           f"{getattr(msg, 'round', getattr(msg, 'rounds', '?'))})")

    def verdict(self) -> str | None:
        return self._first


@dataclass
class _RoundSeen:
    command: m.Command
    part: int
    ready: set[str] = field(default_factory=set)


class BeginAfterReady(Checker):
    """No Begin before every assigned Ready of its round."""

    name = "Begin after every Ready"

    def __init__(self) -> None:
        self.rounds: dict[tuple[int, int], _RoundSeen] = {}
        self.begins = 0
        self._first: str | None = None

    def see(self, msg: m.Message, part: int) -> None:
        if isinstance(msg, m.Command):
            self.rounds.setdefault((msg.term, msg.round), _RoundSeen(msg, part))
        elif isinstance(msg, m.Ready):
            seen = self.rounds.get((msg.term, msg.round))
            if seen is not None:
                seen.ready.add(msg.robot)
        elif isinstance(msg, m.Begin) and self._first is None:
            self._judge(msg, part)

    def _judge(self, msg: m.Begin, part: int) -> None:
        seen = self.rounds.get((msg.term, msg.round))
        if seen is None or seen.part != part:
            return  # its Command is not in this part of the log: nothing to judge it by
        self.begins += 1
        missing = sorted({a.robot for a in seen.command.assignments} - seen.ready)
        if missing:
            self._first = (f"Begin of term {msg.term} round {msg.round} before the Ready of "
                           f"{', '.join(missing)}")

    def verdict(self) -> str | None:
        return self._first


@dataclass
class _PushWindow:
    """One robot's round: from the Begin's sim time, ``duration`` from when it began pushing."""

    start: float  #: the Begin's sim time (the leader's clock when it sent it)
    duration: float
    first: float | None = None  #: the robot's first Push of it, once seen

    def note(self, t: float) -> None:
        """A Push of this robot at sim time ``t``: the first one soon enough after the Begin is
        when it began pushing."""
        if self.first is None and self.start - PUSH_SLACK_S <= t <= self.start + BEGIN_LATE_S:
            self.first = t

    def holds(self, t: float) -> bool:
        """Whether a Push at sim time ``t`` belongs to this round."""
        began = self.start if self.first is None else max(self.start, self.first)
        return self.start - PUSH_SLACK_S <= t <= began + self.duration + PUSH_SLACK_S


class PushInRound(Checker):
    """No Push from a robot outside a round it was commanded in.

    A robot pushes for the Begin's ``duration`` from when the Begin reached it (its own sim
    time), and at ``--speed max`` the world ticks on while the Begin is on its way: a Begin
    more than ``PUSH_SLACK_S`` late (0.5 sim s, ~11 ms of wall time at 45x) puts the robot's
    last pushes past a window fixed at the Begin's own stamp, a violation that is none. (Once,
    in a loaded CI run, the frozen-leader test reported such a push, 36.4 s; its log was not
    kept, and 30 runs since did not repeat it.) So each robot's window ends ``duration`` after
    its first Push of the round, which must come within :data:`BEGIN_LATE_S` of the Begin."""

    name = "Push only in its round"

    def __init__(self) -> None:
        self.commands: dict[tuple[int, int], m.Command] = {}
        #: Per robot: the rounds that began with it assigned.
        self.windows: dict[str, list[_PushWindow]] = {}
        self.part_start: dict[int, float] = {}
        self.pushes = 0
        self._first: str | None = None

    def see(self, msg: m.Message, part: int) -> None:
        self.part_start.setdefault(part, msg.header.sim_time)
        if isinstance(msg, m.Command):
            self.commands.setdefault((msg.term, msg.round), msg)
        elif isinstance(msg, m.Begin):
            cmd = self.commands.get((msg.term, msg.round))
            start = msg.header.sim_time
            for a in cmd.assignments if cmd is not None else ():
                self.windows.setdefault(a.robot, []).append(_PushWindow(start, msg.duration))
        elif isinstance(msg, m.Push) and self._first is None:
            self._judge(msg, part)

    def _judge(self, msg: m.Push, part: int) -> None:
        t = msg.header.sim_time
        if part > 0 and t < self.part_start[part] + 10.0:
            return  # its round may have begun while no recorder was listening
        self.pushes += 1
        windows = self.windows.get(msg.robot, [])
        for w in windows:
            w.note(t)
        if not any(w.holds(t) for w in windows):
            self._first = f"{msg.robot} pushed at {t:.1f} s (sim) outside any round it was in"

    def verdict(self) -> str | None:
        return self._first


class ExperiencesLearned(Checker):
    """Every Experience a term's leader sent is in the learner's final knowledge base."""

    name = "every Experience learned"

    def __init__(self) -> None:
        self.leaders: dict[int, str] = {}
        self.sent: dict[str, str] = {}
        self.final: set[str] | None = None
        self._problem: str | None = None

    def see(self, msg: m.Message, part: int) -> None:
        if isinstance(msg, m.Command | m.Leader):
            self.leaders.setdefault(msg.term, msg.header.sender)
        elif isinstance(msg, m.Experience):
            if self.leaders.get(msg.term, msg.header.sender) == msg.header.sender:
                self.sent.setdefault(f"{msg.term}/{msg.round}", msg.header.sender)
        elif isinstance(msg, m.KnowledgeSnapshot) and msg.phase == "end":
            self.final = self._ids(msg)

    def _ids(self, msg: m.KnowledgeSnapshot) -> set[str]:
        try:
            taken = json.loads(msg.knowledge).get("experiences", [])
        except (ValueError, AttributeError):
            self._problem = "the learner's final knowledge snapshot is not a JSON object"
            return set()
        return {str(i) for i in taken}

    def verdict(self) -> str | None:
        if self._problem or not self.sent:
            return self._problem
        if self.final is None:
            return (f"{len(self.sent)} experiences were sent but the learner's final knowledge "
                    "base is not in the log")
        missing = sorted((i for i in self.sent if i not in self.final),
                         key=lambda i: tuple(int(x) for x in i.split("/")))
        if missing:
            return (f"experience {missing[0]} sent by {self.sent[missing[0]]} is not in the "
                    f"learner's final knowledge base ({len(missing)} of {len(self.sent)} missing)")
        return None


class ClockForward(Checker):
    """The world's sim time never goes back."""

    name = "sim time forward"

    def __init__(self) -> None:
        self.last: float | None = None
        self._first: str | None = None

    def see(self, msg: m.Message, part: int) -> None:
        if not isinstance(msg, m.GroundTruth) or self._first is not None:
            return
        t = msg.header.sim_time
        if self.last is not None and t < self.last:
            self._first = f"sim time went back from {self.last:g} s to {t:g} s"
        self.last = t if self.last is None else max(self.last, t)

    def verdict(self) -> str | None:
        return self._first


class GoalReached(Checker):
    """The box reached the goal (or the reason it did not)."""

    name = "box at the goal"

    def __init__(self) -> None:
        self.truth: m.GroundTruth | None = None
        self.complete_at: float | None = None
        self.done: m.Done | None = None

    def see(self, msg: m.Message, part: int) -> None:
        if isinstance(msg, m.GroundTruth):
            self.truth = msg
            if msg.complete and self.complete_at is None:
                self.complete_at = msg.header.sim_time
        elif isinstance(msg, m.Done) and self.done is None:
            self.done = msg

    def verdict(self) -> str | None:
        if self.truth is None:
            return "the box did not reach the goal: the log holds no ground truth"
        if self.complete_at is None:
            box, goal = self.truth.box, self.truth.goal
            far = math.hypot(box.x - goal.x, box.y - goal.y)
            said = "" if self.done is None else (f"; yet {self.done.header.sender} sent Done "
                                                 f"(success={self.done.success})")
            return (f"the box did not reach the goal: {far:.1f} units away at "
                    f"{self.truth.header.sim_time:.1f} s (sim){said}")
        if self.done is None or not self.done.success:
            return "the box reached the goal but no leader declared Done"
        return None


CHECKERS: tuple[type[Checker], ...] = (OneLeaderPerTerm, BeginAfterReady, PushInRound,
                                       ExperiencesLearned, ClockForward, GoalReached)


def all_checkers() -> list[Checker]:
    """A fresh instance of every invariant, in the order they are reported."""
    return [cls() for cls in CHECKERS]
