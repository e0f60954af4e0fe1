"""Who leads: the first robot at the box, terms that fence old leaders, and failover.

* **Election.** A robot that reaches the box sends ``BoxFound`` and, if nobody leads yet,
  collects the others' for ``election_window`` sim seconds. The earliest (``found_at``, then id)
  announces ``Leader(term=1)``; every other robot expects it.
* **Fencing.** The newest term seen wins: anything older is ignored, so a leader that froze and
  came back cannot command. Two leaders of the same term (a split decision) resolve by the same
  (``found_at``, id) order; the loser steps down when it hears the winner.
* **Failover.** When the expected leader is silent for ``leader_timeout`` wall seconds (or its
  token vanished), it is suspected and every robot picks the same successor: among the live,
  unsuspected robots, the smallest (``found_at``, id), robots that never reached the box last.
  The successor announces ``term + 1``; if it stays silent too, it is suspected in turn.

The class is pure bookkeeping: the agent feeds it events and acts on its answers.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable

from agents.robot.params import BehaviourParams
from protocol.messages import Leader

__all__ = ["Election", "claim_key"]


def claim_key(found_at: float | None, robot: str) -> tuple[float, str]:
    """The order of leadership claims: earliest at the box first, then by id."""
    return (math.inf if found_at is None else found_at, robot)


class Election:
    """One robot's view of the leadership."""

    def __init__(self, me: str, params: BehaviourParams, clock: Callable[[], float]) -> None:
        self.me = me
        self._params = params
        self._clock = clock
        #: The newest term seen (0: no leader yet).
        self.term = 0
        self.leader: str | None = None
        self._leader_claim: tuple[float, str] = claim_key(None, "")
        #: Robot → the earliest ``found_at`` it reported.
        self.found: dict[str, float] = {}
        self._window_end: float | None = None
        #: Whom this robot waits to hear from (the leader, or the one it expects to lead).
        self.expected: str | None = None
        self._heard_at = 0.0
        self._suspects: dict[str, float] = {}

    # --- facts ---------------------------------------------------------------------------------

    @property
    def leading(self) -> bool:
        """True when this robot is the leader of the newest term."""
        return self.leader == self.me

    def stale(self, term: int) -> bool:
        """True for a message of a term older than the newest seen (fenced)."""
        return term < self.term

    def record_found(self, robot: str, found_at: float) -> None:
        """``robot`` reached the box at sim time ``found_at``."""
        self.found[robot] = min(found_at, self.found.get(robot, found_at))
        if self.leader is None and self._window_end is None:
            # Nobody leads yet: expect the earliest finder (not yet suspected) to announce.
            pool = [r for r in self.found if r not in self._suspects]
            winner = min(pool, key=lambda r: claim_key(self.found[r], r), default=None)
            if winner is not None and winner != self.expected:
                self._expect(winner)

    def my_claim(self, now_sim: float) -> float:
        """The ``found_at`` this robot claims when it leads (takeover time if it never found)."""
        return self.found.get(self.me, now_sim)

    # --- election ------------------------------------------------------------------------------

    def open_window(self, found_at: float) -> None:
        """This robot reached the box: collect claims until the window closes (if nobody leads)."""
        self.record_found(self.me, found_at)
        if self.leader is None:
            self._window_end = found_at + self._params.election_window
            self.expected = None

    @property
    def deciding(self) -> bool:
        """True while this robot's election window is open."""
        return self._window_end is not None

    def close_window(self, now_sim: float) -> bool:
        """Close the window once it is due; True when this robot won and now leads."""
        if self._window_end is None or now_sim < self._window_end:
            return False
        self._window_end = None
        if self.leader is not None:
            return False
        winner = min(self.found, key=lambda r: claim_key(self.found[r], r))
        if winner == self.me:
            self._become(self.term + 1, now_sim)
            return True
        self._expect(winner)
        return False

    # --- leaders -------------------------------------------------------------------------------

    def on_leader(self, msg: Leader) -> bool:
        """A ``Leader`` announcement; True when it changed who leads (maybe deposing this robot)."""
        if self.stale(msg.term):
            return False
        claim = claim_key(msg.found_at, msg.leader)
        newer = msg.term > self.term or self.leader is None
        if not newer and msg.leader != self.leader and claim >= self._leader_claim:
            return False  # a same-term rival that loses the tie-break: it will step down
        changed = newer or msg.leader != self.leader
        self.term, self.leader, self._leader_claim = msg.term, msg.leader, claim
        self._window_end = None
        self._suspects.pop(msg.leader, None)
        self._expect(msg.leader)
        return changed

    def on_leader_sign(self, term: int, sender: str) -> None:
        """A Command/Begin of the current leader also shows it is alive."""
        if term == self.term and sender == self.leader:
            self._heard_at = self._clock()

    def _become(self, term: int, now_sim: float) -> None:
        self.term, self.leader = term, self.me
        self._leader_claim = claim_key(self.my_claim(now_sim), self.me)
        self._expect(self.me)

    def _expect(self, robot: str) -> None:
        self.expected, self._heard_at = robot, self._clock()

    # --- failover ------------------------------------------------------------------------------

    def check(self, now_sim: float, candidates: Iterable[str],
              gone: Callable[[str], bool], heard_since: Callable[[str, float], bool]) -> bool:
        """Detect a silent or vanished leader; True when this robot takes over."""
        self._forgive(heard_since)
        target = self.expected
        if target is None or target == self.me:
            return False
        silent = self._clock() - self._heard_at > self._params.leader_timeout
        if not (silent or gone(target)):
            return False
        self._suspects[target] = self._clock()
        pool = [r for r in candidates if r not in self._suspects] or [self.me]
        successor = min(pool, key=lambda r: claim_key(self.found.get(r), r))
        if successor == self.me:
            self._become(self.term + 1, now_sim)
            return True
        self._expect(successor)
        return False

    def _forgive(self, heard_since: Callable[[str, float], bool]) -> None:
        # A suspect that heartbeats again (well after it was suspected) came back: it may lead
        # again one day. A heartbeat already in flight when it was suspected does not count.
        grace = self._params.leader_period
        for robot, since in list(self._suspects.items()):
            if heard_since(robot, since + grace):
                del self._suspects[robot]
