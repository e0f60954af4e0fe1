"""The receiving side's refusal of messages that lie, before any handler sees them.

The bus asks its :class:`Guard` about every message that passed schema validation; a message the
guard refuses is counted (``refused``, per key expression, in ``Bus.statistics()`` and in every
heartbeat) and never delivered. The rules, in the order they are checked:

1. **Owners** (:func:`~protocol.bus.owners.owner_problem`): the world's topics only from the
   world, ``vision/state`` only from vision, a robot's keys only from that robot, advice only
   from the learner, robots named only if they are in the team.
2. **Numbers**: every number in the body within :data:`HUGE` (a pose a million units away or a
   force of 10¹² is a bug, not a push).
3. **Sim time**: it comes from the world, so nobody's clock may run ahead of what was admitted
   by more than :data:`MAX_STEP` plus :data:`MAX_RATE` times the wall time since (measured from
   whichever admitted message allows the most, not merely the newest).
   That wall time is the larger of the senders' (``wall_time``: what matters is when they were
   sent, not when a busy receiver got to them) and the receiver's own (a sender's clock may be
   off; the receiver's cannot be forged); a ``wall_time`` more than :data:`FUTURE_SLACK` ahead
   is refused, and one merely ahead is remembered as the receiver's now, so that a liar's
   future clock cannot widen the window for the liars after it, nor narrow it for the honest
   senders. On one of the world's keys the sim clock never goes back (a lower ``seq`` means the
   world restarted: its clock starts over).
   Others merely repeat the world's time (vision stamps the frame it fused, which may be older
   than the one before), so only their leaps are refused.
4. **Terms and rounds**: a term older than the newest admitted is stale; a term may not skip
   more than :data:`TERM_JUMP` ahead; each term has one leader, the first robot heard leading
   it, and ``Command``/``Begin``/``Done``/``Experience`` of that term come from it alone; a
   ``Ready``/``Begin``/``Blocked`` for a round further than :data:`ROUND_SLACK` beyond the
   newest commanded round names a round that does not exist.

What it cannot do: a message that copies the real sender's name, a current term and a
plausible clock is indistinguishable from the real thing; keeping such strangers out is the
routers' access control.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Collection, Iterable
from dataclasses import dataclass

from protocol import messages as m
from protocol.bus.memo import Recent, shared
from protocol.bus.owners import WORLD_SENDERS, owner_problem

__all__ = ["HUGE", "MAX_RATE", "MAX_STEP", "ROUND_SLACK", "TERM_JUMP", "Guard"]

#: Largest magnitude of any number in a message body (arena units, newtons, seconds, counts).
HUGE = 1.0e6
#: Sim seconds a clock may lead the newest admitted one at once (a few ticks' slack).
MAX_STEP = 5.0
#: Sim seconds per wall second the world can possibly run at (``--speed max`` does ~15-70).
MAX_RATE = 500.0
#: Wall seconds a sender's clock may run ahead of the receiver's (hosts' clocks are synced).
FUTURE_SLACK = 60.0
#: A term may be at most this far ahead of the newest admitted term.
TERM_JUMP = 10
#: A Ready/Begin/Blocked may name at most this many rounds beyond the newest commanded one.
ROUND_SLACK = 2
#: Sim seconds a key's clock may go back without a restart (nothing is reordered on one key).
BACK_SLACK = 1.0e-6

_TERMED = (m.Leader, m.Command, m.Begin, m.Done, m.Ready, m.Blocked, m.StrategyRequest,
           m.Experience, m.Advice)
#: Only the leader of the term sends these.
_LEADER_ONLY = (m.Command, m.Begin, m.Done, m.Experience, m.StrategyRequest, m.Leader)
#: Never refused as stale: the learner keeps every experience (it fences terms itself).
_NEVER_STALE = (m.Experience,)
_ROUNDED = (m.Ready, m.Begin, m.Blocked)


@dataclass
class _KeyClock:
    seq: int
    sim: float
    wall: float  #: the sender's wall clock, never later than the receiver's ``seen``
    seen: float  #: the receiver's wall clock when it was admitted


class Guard:
    """The memory-keeping refusal rules of one receiver; see the module docstring."""

    def __init__(self, team: Collection[str] | None = None,
                 clock: Callable[[], float] = time.time) -> None:
        self.team = frozenset(team) if team is not None else None
        self._clock = clock
        self._high: tuple[_KeyClock | None, _KeyClock | None] = (None, None)
        self._keys: dict[str, _KeyClock] = {}
        self.newest_term = 0
        self._leaders: dict[int, str] = {}
        self._round = 0

    def refuse(self, suffix: str, key: str, key_id: str | None, msg: m.Message) -> str | None:
        """Why ``msg`` arriving on ``key`` must be refused, or None (and remember it)."""
        why = (owner_problem(suffix, key_id, msg, self.team) or _huge(msg)
               or self._clock_problem(key, msg) or self._term_problem(msg))
        if why is None:
            self._admit(key, msg)
        return why

    # --- sim time --------------------------------------------------------------------------

    def _clock_problem(self, key: str, msg: m.Message) -> str | None:
        sim, seq, wall = msg.header.sim_time, msg.header.seq, msg.header.wall_time
        now = self._clock()
        if wall > now + FUTURE_SLACK:
            return f"wall time {wall:.0f} lies in the future"
        wall = min(wall, now)
        last = self._keys.get(key)
        if last is not None and seq > last.seq:
            if sim < last.sim - BACK_SLACK and msg.header.sender in WORLD_SENDERS:
                return f"sim time went back from {last.sim:g} to {sim:g} s"
            if _leaps(last, sim, wall, now):
                return f"sim time leaps from {last.sim:g} to {sim:g} s"
        by_seen, by_wall = self._high
        if by_seen is None or by_wall is None:
            return f"sim time {sim:g} s is absurd" if sim > HUGE else None
        allowed = max(by_seen.sim + MAX_RATE * max(0.0, now - by_seen.seen),
                      by_wall.sim + MAX_RATE * max(0.0, wall - by_wall.wall)) + MAX_STEP
        if sim > allowed:
            newest = max(by_seen.sim, by_wall.sim)
            return f"sim time {sim:g} s leaps ahead of the newest {newest:g} s"
        return None

    # --- terms and rounds ------------------------------------------------------------------

    def _term_problem(self, msg: m.Message) -> str | None:
        if not isinstance(msg, _TERMED):
            return None
        term, sender = msg.term, msg.header.sender
        if term < self.newest_term and not isinstance(msg, _NEVER_STALE):
            return f"stale term {term} (term {self.newest_term} is under way)"
        if term > self.newest_term + TERM_JUMP and self.newest_term > 0:
            return f"term {term} skips far ahead of term {self.newest_term}"
        leader = self._leaders.get(term)
        if isinstance(msg, _LEADER_ONLY) and leader is not None and sender != leader:
            return f"term {term} is led by {leader}, not {sender!r}"
        if isinstance(msg, _ROUNDED) and self._round and msg.round > self._round + ROUND_SLACK:
            return f"round {msg.round} was never commanded (newest: {self._round})"
        return None

    def _admit(self, key: str, msg: m.Message) -> None:
        header, seen = msg.header, self._clock()
        self._keys[key] = now = _KeyClock(header.seq, header.sim_time,
                                          min(header.wall_time, seen), seen)
        # The references for "how far may a clock lead": of everything admitted, the one that
        # allows the most by the receiver's clock, and by the senders'. (Merely the newest would
        # let a late message, a hair newer than the last, reset the allowance just before the
        # world's next tick arrives from a long way ahead, as after a router restart.)
        by_seen, by_wall = self._high
        sim = header.sim_time
        if by_seen is None or sim - MAX_RATE * now.seen > by_seen.sim - MAX_RATE * by_seen.seen:
            by_seen = now
        if by_wall is None or sim - MAX_RATE * now.wall > by_wall.sim - MAX_RATE * by_wall.wall:
            by_wall = now
        self._high = (by_seen, by_wall)
        if isinstance(msg, _TERMED):
            if msg.term > self.newest_term and not isinstance(msg, m.Experience | m.Advice):
                self.newest_term = msg.term
            if isinstance(msg, _LEADER_ONLY):
                self._leaders.setdefault(msg.term, header.sender)
        if isinstance(msg, m.Command | m.StrategyRequest):
            self._round = max(self._round, msg.round)


def _leaps(since: _KeyClock, sim: float, wall: float, now: float) -> bool:
    """True when ``sim`` is further ahead of ``since`` than the world could have run in the
    wall time between them (the sender's or the receiver's, whichever is longer)."""
    elapsed = max(wall - since.wall, now - since.seen, 0.0)
    return sim > since.sim + MAX_STEP + MAX_RATE * elapsed


#: The verdicts of :func:`_huge` on the last messages judged, by identity (each kept alive by
#: its entry, so an id is not reused while remembered): the agents of one process share decoded
#: messages (:mod:`protocol.bus.memo`), and this verdict depends on the message alone.
_judged: Recent[int, tuple[m.Message, str | None]] = Recent()


def _huge(msg: m.Message) -> str | None:
    if isinstance(msg, m.Heartbeat):
        return None  # its info is free-form for the log (a recorder's byte count is large)
    if not shared():  # one bus in the process: nobody else judges this message
        return _too_big_fields(msg)
    seen = _judged.get(id(msg))
    if seen is not None and seen[0] is msg:
        return seen[1]
    why = _too_big_fields(msg)
    _judged.put(id(msg), (msg, why))
    return why


def _too_big_fields(msg: m.Message) -> str | None:
    """:func:`_too_big` over every field of ``msg`` but its header.

    :func:`_any_too_big` answers first, without names: nearly every message has nothing to
    refuse, and only a refusal needs the name of the field."""
    if not _any_too_big([v for k, v in msg.__dict__.items() if k != "header"]):
        return None
    return _too_big([(k, v) for k, v in reversed(msg.__dict__.items()) if k != "header"])


def _any_too_big(values: Iterable[object]) -> bool:
    """True if any number among ``values`` (and inside them) is beyond :data:`HUGE` or not
    finite: what :func:`_too_big` finds, judged alike, but without naming it.

    A recursion over the values as they are, rather than the stack of ``(name, value)`` pairs
    that names the culprit: no pair is built per number, so a robot's ``Sense`` is judged in
    half the time (3 µs against 7; 11 against 29 for a 24-robot ``WorldState``), on every
    message every agent receives."""
    for value in values:
        kind = type(value)
        if kind is float or kind is int:
            if not -HUGE <= value <= HUGE:  # type: ignore[operator]  # NaN fails it too
                return True
        elif kind is str or kind is bool or value is None or kind is bytes:
            continue
        elif isinstance(value, m.Frozen):
            if _any_too_big(value.__dict__.values()):
                return True
        elif isinstance(value, list | tuple):
            if _any_too_big(value):
                return True
        elif isinstance(value, dict):
            if _any_too_big(value.values()):
                return True
        elif (isinstance(value, int | float) and not isinstance(value, bool)
              and not -HUGE <= float(value) <= HUGE):  # a subclass (an IntEnum…): by value
            return True
    return False


def _too_big(todo: list[tuple[str, object]]) -> str | None:
    """The first number beyond :data:`HUGE` (or not finite) among ``todo``'s values, depth
    first in field order, named by its field, or None.

    A loop over a stack, type by type, rather than a recursion of generators: this runs on
    every message every agent receives (a robot's Sense each tick), and was twice the cost of
    decoding it."""
    while todo:
        name, value = todo.pop()
        kind = type(value)
        if kind is float or kind is int:
            # Written so that NaN, which fails every comparison, fails it too.
            if not -HUGE <= value <= HUGE:  # type: ignore[operator]
                return f"{name} = {value:g} is absurd"
        elif kind is str or kind is bool or value is None or kind is bytes:
            continue
        elif isinstance(value, m.Frozen):
            todo.extend(reversed(value.__dict__.items()))
        elif isinstance(value, list | tuple):
            todo.extend((name, v) for v in reversed(value))
        elif isinstance(value, dict):
            todo.extend((str(k), v) for k, v in reversed(value.items()))
        elif isinstance(value, int | float) and not isinstance(value, bool):
            todo.append((name, float(value)))  # a subclass (an IntEnum…): judged by value
    return None
