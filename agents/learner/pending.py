"""The learner's open decisions, kept on disk beside the knowledge base.

An ``Experience`` is learned against the decision the learner made for its (term, round): the
subgoal it aimed at, the state bin, the action it filed the strategy under, and the request's
situation. A learner killed between its ``Advice`` and the round's ``Experience`` would, on
restart, no longer know that decision and could not learn the round. So every answered request
is written here (atomically, like the knowledge base, before the advice leaves) and a restarted
learner reads it back: the experience the leader resends is then learned exactly as the
uninterrupted learner would.
"""

from __future__ import annotations

import json
from collections import OrderedDict
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

from agents.learner.arbitrator import Source
from agents.learner.knowledge import write_atomic
from protocol.messages import StrategyRequest

__all__ = ["Pending", "PendingError", "load_pending", "pending_path", "save_pending"]

Key = tuple[int, int]


class PendingError(ValueError):
    """The open-decisions file exists but cannot be read; names the file and why."""


@dataclass(frozen=True)
class Pending:
    """What learning a round needs of the decision made for it."""

    request: StrategyRequest
    subgoal: tuple[float, float]
    state_bin: int
    action: int | None
    #: The GA proposal's chromosome (the knowledge base keeps those that paid off).
    genes: tuple[int, ...] = ()
    #: The chosen source's estimate (``Arbitration.estimate``): the arbitrator's record learns
    #: how far the round's reward fell from it.
    estimate: float | None = None
    #: The source the advice chose (``ga`` or ``rl``): a round that fails counts against it.
    choice: Source | None = None
    #: The push length's context and arm advised (pushlength.py): its record learns the round.
    push_context: int | None = None
    push_arm: int | None = None
    #: Every advised contact was one the learner's mask allowed (Decision.standable): only
    #: then does the leader's refusal widen the margin. True for files written before it.
    standable: bool = True

    @cached_property
    def text(self) -> str:
        """:meth:`to_dict` as JSON, made once: the file is rewritten with every answer, from
        up to 64 decisions, and encoding them all each time was ~2 ms of the answer's wait."""
        return json.dumps(self.to_dict())

    def to_dict(self) -> dict[str, object]:
        """Plain JSON-able data."""
        return {"request": self.request.model_dump(mode="json"), "subgoal": list(self.subgoal),
                "state_bin": self.state_bin, "action": self.action, "genes": list(self.genes),
                "estimate": self.estimate, "choice": self.choice,
                "push_context": self.push_context, "push_arm": self.push_arm,
                "standable": self.standable}

    @classmethod
    def from_dict(cls, data: dict[str, object]) -> Pending:
        """The inverse of :meth:`to_dict`; raises KeyError/ValueError/TypeError if malformed."""
        subgoal = data["subgoal"]
        if not (isinstance(subgoal, list) and len(subgoal) == 2):
            raise ValueError(f"subgoal {subgoal!r} is not [x, y]")
        state_bin, action = data["state_bin"], data["action"]
        if not (isinstance(state_bin, int) and (action is None or isinstance(action, int))):
            raise TypeError("state_bin must be an integer, action an integer or null")
        genes = data.get("genes", [])
        if not (isinstance(genes, list) and all(isinstance(g, int) for g in genes)):
            raise TypeError("genes must be a list of integers")
        estimate = data.get("estimate")
        if not (estimate is None or isinstance(estimate, (int, float))):
            raise TypeError("estimate must be a number or null")
        raw_choice = data.get("choice")
        if raw_choice not in (None, "ga", "rl"):
            raise ValueError(f"choice {raw_choice!r} is not ga, rl or null")
        choice: Source | None = None if raw_choice is None else (
            "ga" if raw_choice == "ga" else "rl")
        push = [data.get("push_context"), data.get("push_arm")]
        if not all(v is None or isinstance(v, int) for v in push):
            raise TypeError("push_context and push_arm must be integers or null")
        standable = data.get("standable", True)
        if not isinstance(standable, bool):
            raise TypeError("standable must be true or false")
        return cls(StrategyRequest.model_validate(data["request"]),
                   (float(subgoal[0]), float(subgoal[1])), state_bin, action, tuple(genes),
                   None if estimate is None else float(estimate), choice,
                   push[0] if isinstance(push[0], int) else None,
                   push[1] if isinstance(push[1], int) else None, standable)


def pending_path(knowledge: Path) -> Path:
    """Where the open decisions of the knowledge base ``knowledge`` live."""
    return knowledge.with_name(knowledge.name + ".pending")


def save_pending(decisions: OrderedDict[Key, Pending], knowledge: Path) -> None:
    """Write every open decision (atomically) beside ``knowledge``.

    Not fsynced: the file serves a learner restarted within the running episode, after its
    process died (which keeps what the kernel was given); a crash of the machine ends the
    episode and every process of it, and the fsyncs were ~5 ms of each answer's wait."""
    write_atomic("[" + ", ".join(d.text for d in decisions.values()) + "]",
                 pending_path(knowledge), durable=False)


def load_pending(knowledge: Path) -> OrderedDict[Key, Pending]:
    """The open decisions saved beside ``knowledge`` (none if there is no file)."""
    path = pending_path(knowledge)
    found: OrderedDict[Key, Pending] = OrderedDict()
    if not path.exists():
        return found
    try:
        items = json.loads(path.read_text(encoding="utf-8"))
        for item in items:
            pending = Pending.from_dict(item)
            found[(pending.request.term, pending.request.round)] = pending
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise PendingError(f"{path}: cannot read the learner's open decisions: {exc}") from exc
    return found
