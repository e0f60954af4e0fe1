"""What one decision of the learner is about and what it says: the data of ``decide``.

:class:`TaskState` is everything a decision depends on besides the knowledge base; the
proposals (:class:`GAProposal`, :class:`RLProposal`) and the :class:`Decision` are what an
``Advice`` carries; :class:`RoundReport` is one finished round as the learner learns from it.
All are frozen and JSON-able (``to_dict``), so a log shows every input and output.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

from agents.learner.arbitrator import Arbitration, Source
from agents.learner.dynamics import ExpectedResponse, PushResponse
from agents.learner.params import DEFAULT_PUSH_DURATION, to_jsonable
from agents.learner.pushlength import PushLengthChoice
from world.geometry import Point
from world.paths import Rect

__all__ = ["STRATEGIES", "Decision", "GAProposal", "RLProposal", "RobotPush", "RoundReport",
           "Strategy", "TaskState", "require"]

Strategy = Literal["hybrid", "ga", "rl"]
#: The learner's modes; ``plan`` (no learner at all) is the leader's business.
STRATEGIES: tuple[Strategy, ...] = ("hybrid", "ga", "rl")


@dataclass(frozen=True)
class TaskState:
    """Everything one decision depends on (world frame, arena units, radians)."""

    box: tuple[float, float, float]  #: box pose x, y, theta
    box_size: tuple[float, float]  #: width (box-frame x), height
    goal: Point
    robots: tuple[str, ...]  #: N >= 2 ids; assignment i goes to robots[i]
    robot_radius: float
    max_force: float  #: per robot
    arena: tuple[float, float]
    goal_theta: float | None = None
    obstacles: tuple[Rect, ...] = ()  #: raw, axis-aligned or turned
    term: int = 0
    round: int = 0
    push_duration: float = DEFAULT_PUSH_DURATION
    stagnant: int = 0  #: rounds the box has barely moved (StrategyRequest.stagnant)
    #: contacts (β) robots could not get to since the box last moved (StrategyRequest.unreached)
    unreached: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        nums = (*self.box, *self.box_size, *self.goal, self.robot_radius, self.max_force,
                *self.arena, self.push_duration, *self.unreached,
                *(() if self.goal_theta is None else (self.goal_theta,)))
        require(all(math.isfinite(v) for v in nums), "every number must be finite")
        require(len(self.robots) >= 2, "at least two robots")
        require(len(set(self.robots)) == len(self.robots), "robot ids must be unique")
        require(min(self.box_size) > 0 and min(self.arena) > 0, "sizes must be > 0")
        require(self.robot_radius >= 0 and self.max_force >= 0 and self.push_duration >= 0,
                 "radius, force and duration must be >= 0")
        require(self.term >= 0 and self.round >= 0 and self.stagnant >= 0,
                 "term, round and stagnant must be >= 0")

    def to_dict(self) -> dict[str, Any]:
        """JSON-able copy."""
        return dict(to_jsonable(self))

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> TaskState:
        """Inverse of :meth:`to_dict`."""
        d = dict(data)
        d["box"] = tuple(float(v) for v in d["box"])
        for key in ("box_size", "goal", "arena"):
            d[key] = tuple(float(v) for v in d[key])
        d["robots"] = tuple(str(r) for r in d["robots"])
        d["unreached"] = tuple(float(b) for b in d.get("unreached", ()))
        d["obstacles"] = tuple(Rect(**{k: float(v) for k, v in o.items()})
                               for o in d.get("obstacles", ()))
        return cls(**d)


@dataclass(frozen=True)
class RobotPush:
    """One robot's part: push direction theta (box frame), location beta, force magnitude."""

    robot: str
    theta: float
    beta: float
    force: float


@dataclass(frozen=True)
class GAProposal:
    """The GA's best strategy and what the dynamic model expects of it."""

    assignments: tuple[RobotPush, ...]
    fitness: float
    generations: int
    repaired: bool  #: robots overlapped and were moved apart
    force: Point  #: net force, box frame
    torque: float
    prediction: ExpectedResponse
    genes: tuple[int, ...] = ()  #: per robot ``32·θcode + βcode``
    seeded: int = 0  #: seed individuals in the first generation
    torque_target: float = 0.0  #: Γ* the fitness aimed at (normalised)
    kept: bool = False  #: the robots' current contacts, re-aimed, beat the GA's best per second
    factor: float = 1.0  #: share of the round spent pushing (formation.round_factor)


@dataclass(frozen=True)
class RLProposal:
    """The Q-learner's strategy (a catalogue action) and what the model expects of it."""

    action: int
    heading: float  #: the action's push heading, box frame
    q_value: float
    visits: int
    explored: bool  #: picked by the ε-greedy coin, not by Q
    assignments: tuple[RobotPush, ...]
    force: Point
    torque: float
    prediction: ExpectedResponse
    value: float = 0.0  #: the ranking value: Q trusted by visits, else the model's prediction
    factor: float = 1.0  #: share of the round spent pushing (formation.round_factor)
    #: every contact is one a robot can stand at (reach.py's mask); False only when no
    #: catalogue action has all of its contacts usable
    standable: bool = True


@dataclass(frozen=True)
class Decision:
    """Both proposals, the arbitration and the chosen assignments: the content of an Advice."""

    term: int
    round: int
    seed: int
    subgoal: Point
    alpha: float  #: goal angle in the box frame (rad)
    state_bin: int
    ga: GAProposal
    rl: RLProposal
    arbitration: Arbitration
    action: int | None  #: catalogue action executed (None: a GA formation of its own)
    assignments: tuple[RobotPush, ...]
    strategy: Strategy = "hybrid"
    usable: int = 32  #: β codes where a robot can stand this round
    #: the longest push advised (pushlength.py); None: the leader's own
    push: PushLengthChoice | None = None
    #: every contact of the chosen assignments is one the learner's mask allows. When one is
    #: not, the leader's refusal of it teaches nothing about the margin (learn_rejection).
    standable: bool = True

    @property
    def choice(self) -> Source:
        """Which proposal was chosen."""
        return self.arbitration.choice

    def to_dict(self) -> dict[str, Any]:
        """JSON-able copy."""
        return dict(to_jsonable(self))


@dataclass(frozen=True)
class RoundReport:
    """One finished round, as the leader reports it."""

    state_bin: int
    action: int | None  #: ``Decision.action``: None updates no Q entry
    chosen: Source
    reward: float  #: ``qlearning.reward`` toward ``Decision.subgoal``
    next_state_bin: int  #: ``situate(next_state)[2]``
    done: bool = False  #: the goal was reached: no bootstrap from the next state
    observation: PushResponse | None = None  #: for the dynamic model
    genes: tuple[int, ...] = ()  #: the GA formation executed (``GAProposal.genes``), if GA
    #: The chosen source's estimate at decision time (``Arbitration.estimate``): its record
    #: learns the residual. None (not known) leaves the records as they are.
    estimate: float | None = None
    #: The push-length context and arm advised (``PushLengthChoice``), and the round's sim
    #: time from the request to its measurement: the arm learns reward / round_time. None
    #: (not advised, or a leader that does not say) teaches the push lengths nothing.
    push_context: int | None = None
    push_arm: int | None = None
    round_time: float | None = None
    push_time: float | None = None  #: sim s the round pushed (part of ``round_time``)
    push_next: int | None = None  #: the push-length context the round left the box in
    #: the box's distance to the (final) goal before and after the round
    goal_distances: tuple[float, float] | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-able copy."""
        return dict(to_jsonable(self))

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> RoundReport:
        """Inverse of :meth:`to_dict`."""
        require(data["chosen"] in ("ga", "rl"), "chosen must be 'ga' or 'rl'")
        obs = data.get("observation")
        chosen: Source = "ga" if data["chosen"] == "ga" else "rl"
        action = data.get("action")
        return cls(int(data["state_bin"]), None if action is None else int(action), chosen,
                   float(data["reward"]), int(data["next_state_bin"]),
                   bool(data.get("done", False)),
                   None if obs is None else PushResponse.from_dict(obs),
                   tuple(int(g) for g in data.get("genes", ())),
                   None if data.get("estimate") is None else float(data["estimate"]),
                   _int_or_none(data.get("push_context")), _int_or_none(data.get("push_arm")),
                   None if data.get("round_time") is None else float(data["round_time"]),
                   None if data.get("push_time") is None else float(data["push_time"]),
                   _int_or_none(data.get("push_next")), _pair_or_none(data.get("goal_distances")))


def _int_or_none(value: Any) -> int | None:
    return None if value is None else int(value)


def _pair_or_none(value: Any) -> tuple[float, float] | None:
    return None if value is None else (float(value[0]), float(value[1]))


def require(condition: bool, message: str) -> None:
    """Raise ValueError(``message``) unless ``condition``."""
    if not condition:
        raise ValueError(message)
