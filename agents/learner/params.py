"""Every number the learner uses, named and documented in one place (DESIGN §4, last bullet).

The paper leaves most of these open; each default says why it was chosen. Parameters are grouped
by the module that reads them, and :class:`LearnerParams` bundles the groups. All are frozen
dataclasses that validate themselves, so a bad value fails when it is built, not mid-run.

Units: lengths in arena units, forces in the world's force units, time in sim seconds, angles in
radians. Rewards are in arena units (a change of distance to the goal).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from world.geometry import DEFAULT_ALPHA_BINS, DEFAULT_ORIENTATION_WEIGHT, DEFAULT_PUSH_CONE
from world.paths import PlannerParams

__all__ = [
    "BETA_BITS",
    "DEFAULT_PUSH_DURATION",
    "THETA_BITS",
    "ArbiterParams",
    "DynamicsParams",
    "FormationParams",
    "GAParams",
    "LearnerParams",
    "PushLengthParams",
    "QParams",
    "ReachParams",
    "flat_params",
    "to_jsonable",
    "with_overrides",
]

#: Bits per force direction and per force location in the chromosome (the paper's Fig. 4).
THETA_BITS = 5
BETA_BITS = 5

#: How long one "begin transportation" step pushes, when the request does not say (sim s).
DEFAULT_PUSH_DURATION = 1.0


def _check(condition: bool, message: str) -> None:
    if not condition:
        raise ValueError(message)


@dataclass(frozen=True)
class GAParams:
    """The genetic algorithm of §IV.B and the fitness of eq. 4."""

    #: p, the number of individuals: the paper's ten.
    population: int = 10
    #: r, the fraction of the population replaced by crossover each generation (Mitchell's 0.6).
    crossover_fraction: float = 0.6
    #: m, the fraction of the non-elite members that get one random bit flipped per generation.
    #: All of them: with ten individuals a lower rate lets the population crowd (the paper's
    #: §IV.B observation). Tuned on 200 random goal directions: the best push is a median 4 deg
    #: (p90 7 deg) off the goal with ~0 torque, and beats random search of equal budget 86% of
    #: the time (m = 0.3: 62%).
    mutation_rate: float = 1.0
    #: Generation cap: the DESIGN's quick check used 50.
    generations: int = 50
    #: Stop early once the best fitness reaches this. Off by default: the cap fits the time
    #: budget. For scale, the tuned runs above end at a median fitness of ~3e4.
    fitness_threshold: float = math.inf
    #: Best individuals copied unchanged into the next generation (elitism, allowed by DESIGN).
    elite: int = 1
    #: Guard of the alignment pole, added to (1 + cos θ)² ∈ [0, 4]. At δ off the goal that term
    #: is ≈ δ⁴/4, which equals 1e-2 at δ ≈ 26 deg: closer than that, alignment stops paying.
    #: (Was 3e-4, ~11 deg: then half the force perfectly aligned beat the full force 15 deg
    #: off, though the latter moves the box ~1.9x as far toward the goal.)
    eps_align: float = 1e-2
    #: Guard of the torque pole, added to |Γ - Γ*| / (N·F·half-diagonal) ∈ [0, 1]. Was 1e-2:
    #: then a torque of 0.05 cost 6x the fitness, and the exhaustive optimum on 30/60-deg
    #: headings was a formation whose pushes cancelled to 0.5-0.7 of the combined force. At 0.3
    #: it pushes with >= 0.9 of it, at a torque of about 0.01 (issue 13; test_learner_review).
    eps_torque: float = 0.3
    #: Damping of the spread term: S enters as S_n / (S_n + spread_damping), which still
    #: refuses formations whose robots bunch (S_n -> 0) but stops rewarding spread beyond
    #: ~spread_damping. Raw S_n cost ~9% of the force on axis-aligned headings (it pulls a robot
    #: round a corner to widen the triangle).
    spread_damping: float = 1e-2
    #: The torque the fitness aims at when the goal has an angle, per radian of the rotation
    #: still needed (normalised torque units), capped at ``max_torque_target``. A quarter turn
    #: left asks for ~0.4 of the largest torque: the box turns while it still travels.
    torque_per_radian: float = 0.25
    max_torque_target: float = 0.4
    #: Fitness factor of a chromosome whose robots would overlap (standing points < 2 radii apart).
    clash_penalty: float = 1e-3

    def __post_init__(self) -> None:
        _check(self.population >= 2, "population must be >= 2")
        _check(0.0 <= self.crossover_fraction <= 1.0, "crossover_fraction must be in [0, 1]")
        _check(0.0 <= self.mutation_rate <= 1.0, "mutation_rate must be in [0, 1]")
        _check(self.generations >= 0, "generations must be >= 0")
        _check(0 <= self.elite < self.population, "elite must be in [0, population)")
        _check(self.eps_align > 0.0 and self.eps_torque > 0.0, "eps_* must be > 0")
        _check(self.spread_damping >= 0.0, "spread_damping must be >= 0")
        _check(self.torque_per_radian >= 0.0 and 0.0 <= self.max_torque_target <= 1.0,
               "torque_per_radian must be >= 0 and max_torque_target in [0, 1]")
        _check(0.0 <= self.clash_penalty <= 1.0, "clash_penalty must be in [0, 1]")


@dataclass(frozen=True)
class QParams:
    """Tabular Q-learning over (goal-angle bin, cooperation strategy), §IV.A."""

    #: Bins of alpha, the goal's angle in the box frame (geometry's default).
    n_bins: int = DEFAULT_ALPHA_BINS
    #: Strategies in the catalogue: push headings spaced 360/n_actions deg in the box frame.
    n_actions: int = 16
    #: η in Q ← (1-η)Q + η(r + gamma max Q'); η = 1 is eq. 1. Pushes are noisy, so blend.
    learning_rate: float = 0.3
    #: gamma, the discount (the paper leaves it open).
    discount: float = 0.9
    #: ε of ε-greedy exploration: the one place the learner explores (the arbitrator's floor
    #: ``p_min`` is only a safety net). Exploration picks among the actions that push with some
    #: component toward the goal: a push away from it teaches nothing the model cannot predict.
    exploration: float = 0.1
    #: Reward per radian of orientation error removed, when the goal has an angle (geometry's
    #: default: the box's half-diagonal, the arc its corner sweeps per radian).
    orientation_weight: float = DEFAULT_ORIENTATION_WEIGHT

    def __post_init__(self) -> None:
        _check(self.n_bins >= 1 and self.n_actions >= 1, "n_bins and n_actions must be >= 1")
        _check(0.0 < self.learning_rate <= 1.0, "learning_rate must be in (0, 1]")
        _check(0.0 <= self.discount < 1.0, "discount must be in [0, 1)")
        _check(0.0 <= self.exploration <= 1.0, "exploration must be in [0, 1]")
        _check(self.orientation_weight >= 0.0, "orientation_weight must be >= 0")


@dataclass(frozen=True)
class ArbiterParams:
    """The probabilistic GA-vs-RL arbitrator of §IV.C."""

    #: Floor on either probability, so a source whose record went bad can come back. Small:
    #: exploration is the Q-learner's ε (it was 0.1 on top of ε = 0.1: explored twice).
    #: Never applied against a predicted gain when the other side predicts a loss.
    p_min: float = 0.02
    #: Softmax temperature, as a multiple of the running mean |reward|. At 0.5 a 20% better
    #: value gave only 0.6 : 0.4 (close to a coin flip); at 0.15 ~0.8 : 0.2, and real runs still
    #: executed the proposal predicted to gain less in a third of the rounds; at 0.08 a 10%
    #: better value is taken ~0.78 of the time, a 20% better one ~0.92.
    temperature: float = 0.08
    #: Smallest reward scale the temperature uses (arena units), before any reward is seen.
    scale_floor: float = 1.0
    #: Visits at which a Q value is trusted half-and-half against the model's prediction.
    visit_prior: float = 5.0
    #: Visits of (state, action) before the RL proposal may be drawn against the GA's
    #: (arbitrator.py: untried, its estimate is the GA's own model at its most optimistic).
    #: Headless, 30 seeds: 1 and 3 gave the same episodes (the GA's, with fresh knowledge).
    min_visits: int = 3
    #: Realised-reward rounds at which a source's record counts half against its prediction.
    record_prior: float = 5.0
    #: Weight of the newest reward in the running means (after the first 1/rate rounds).
    stats_rate: float = 0.1

    def __post_init__(self) -> None:
        _check(0.0 <= self.p_min <= 0.5, "p_min must be in [0, 0.5]")
        _check(self.temperature > 0.0 and self.scale_floor > 0.0, "temperature/scale must be > 0")
        _check(self.visit_prior > 0.0 and self.record_prior > 0.0, "priors must be > 0")
        _check(self.min_visits >= 0, "min_visits must be >= 0")
        _check(0.0 < self.stats_rate <= 1.0, "stats_rate must be in (0, 1]")


@dataclass(frozen=True)
class DynamicsParams:
    """The local dynamic model: recursive least squares with a documented prior."""

    #: Prior box speed per unit net force (arena units / (force·s)). Three logged paper runs
    #: gained ~28·f - 8 units per 1 s round at a fraction f of the combined force of three
    #: robots of 3300: 28 / 9900. (Was 0.1: 35x too fast, a first prediction of -590.)
    prior_translation_gain: float = 28.0 / 9900.0
    #: Prior speed lost to friction (arena units / s); negative values mean friction (the fit's -8).
    prior_translation_intercept: float = -8.0
    #: Prior rotation gain in radius-of-gyration units (see dynamics.py): a uniform slab on a
    #: uniform floor answers torque/rho the way it answers force, so the prior equals the above.
    prior_rotation_gain: float = 28.0 / 9900.0
    #: Prior variance of every coefficient: wide against the gains (~3e-3), so a few rounds
    #: override the guess; the intercept's own variance is ``intercept_variance``.
    prior_variance: float = 1e-4
    intercept_variance: float = 25.0
    #: RLS forgetting factor: old rounds fade, so the model follows slow changes (§IV.C).
    forgetting: float = 0.98

    def __post_init__(self) -> None:
        _check(self.prior_variance > 0.0 and self.intercept_variance > 0.0,
               "prior variances must be > 0")
        _check(0.0 < self.forgetting <= 1.0, "forgetting must be in (0, 1]")


@dataclass(frozen=True)
class ReachParams:
    """Where the learner lets a robot stand (reach.py): the leader's test, as it sees it."""

    #: Gap beyond the radius from the standing point to a wall or obstacle (the leader's 0.5
    #: plus a unit of estimation error).
    stand_margin: float = 1.0
    #: How far out along the face's normal the robot must be able to come in from: the leader's
    #: clearance plus its waypoint margin (1 + 5).
    approach: float = 6.0
    #: Each rejection by the leader of a contact the mask allowed widens the margin this much ...
    rejection_step: float = 1.0
    #: ... up to this much in total ...
    max_extra_margin: float = 10.0
    #: ... and each round whose advice the leader executed narrows it this much again. Without
    #: it the margin only grew: 50 training episodes on ``obstacles`` left it at the full 10,
    #: and the trained learner, unable to stand near the obstacles, took a median 52 s to the
    #: goal against 41 s with the margin reset (headless, seeds 101-130). The margin now
    #: settles where about one round in 1 + rejection_step / acceptance_step is refused.
    acceptance_step: float = 0.1
    #: β codes either side of a contact a robot could not get to that are left out with it
    #: (one code is 1/32 of the perimeter: the way round is shut for its neighbours too).
    unreached_width: int = 1

    def __post_init__(self) -> None:
        _check(min(self.stand_margin, self.approach, self.rejection_step,
                   self.max_extra_margin, self.acceptance_step) >= 0.0,
               "reach lengths must be >= 0")
        _check(self.unreached_width >= 0, "unreached_width must be >= 0")


@dataclass(frozen=True)
class FormationParams:
    """What changing the robots' contacts costs a round (formation.py): issue 13's timings."""

    #: Sim seconds of a round's push far from the goal (the leader's longest push step).
    push_time: float = 3.0
    #: Sim seconds of a round besides pushing and walking: advice, Ready, Begin, settling and
    #: the next fresh estimate (0.7-1.0 s in the logs).
    overhead: float = 1.0
    #: Sim seconds a walk half round the box is charged (a shorter one in proportion:
    #: formation.walk). The walk itself took a median 4-5 s in the logs, but it buys a
    #: formation that serves the next rounds too, and one that gains less pushes the box off
    #: its line: charged the full 4 s, the learner kept formations that gained half as much and
    #: the paper's path efficiency fell from 0.99 to ~0.85. Charged 0.8 s for any walk, it
    #: walked as readily to the far side as next door; 1.6 s for the furthest (0.8 s for a
    #: quarter of the way round) walked least in the headless runs (30 seeds; 0.8 and 3.0 more).
    move_time: float = 1.6
    #: A contact within this fraction of the perimeter of the current one needs no walk (half
    #: a β code: ~3 units on the paper's box, the world's contact tolerance).
    tolerance: float = 0.5 / (1 << BETA_BITS)

    def __post_init__(self) -> None:
        _check(self.push_time > 0.0 and self.overhead >= 0.0 and self.move_time >= 0.0,
               "push_time must be > 0, overhead and move_time >= 0")
        _check(0.0 <= self.tolerance < 0.5, "tolerance must be in [0, 0.5)")


@dataclass(frozen=True)
class PushLengthParams:
    """The learned longest push of a round (pushlength.py)."""

    #: The longest pushes (sim s) an arm may advise. The first is the leader's own
    #: (``BehaviourParams.push_duration``); 5 and 8 s are where the headless sweeps differed,
    #: 12 s lets a push from 300 units off cover most of the way.
    lengths: tuple[float, ...] = (3.0, 5.0, 8.0, 12.0)
    #: The fractions of what is left that a push near the goal is timed to cover. The first is
    #: the leader's own (``BehaviourParams.approach_fraction``): 0.8 from 60 units off leaves
    #: 12, outside the paper's tolerance of 10. Headless on ``paper`` (50 training episodes,
    #: seeds 101-130 after), 0.95 was learned to overshoot, and lengths without a second
    #: fraction left a median of 3 rounds where (0.8, 0.9) left 2.
    approaches: tuple[float, ...] = (0.8, 0.9)
    #: Edges of the bands of the box's way to the goal (arena units): an 8 s push of three
    #: robots covers ~160, a 3 s one ~60.
    bands: tuple[float, ...] = (60.0, 160.0)
    #: Edges of the bands of the rotation still needed toward the goal's angle (rad; 0 without
    #: one). With one "turning or not" edge, a push that turned the box past the goal's angle
    #: looked like one that turned it just enough, and on ``oriented`` the learner advised the
    #: 8 s pushes that overshoot (its trained episodes took a median 51 s against 28 s).
    turn_bands: tuple[float, ...] = (0.1, 0.5)
    #: Rounds of an arm in a context before it may replace the first arm, and of the first arm
    #: before anything replaces it (a learner may only leave the leader's own push where it
    #: has the evidence, as in safe policy improvement with baseline bootstrapping).
    min_visits: int = 8
    #: An arm replaces the first only if its time to go plus this many standard errors is
    #: below the first's less as many of its own (pushlength.py). With the first's own error
    #: left out, a first arm seen 7 times in training lost to one seen 68 times.
    confidence: float = 1.0
    #: Whether rounds that aim at a corner round an obstacle choose their push too. Off: on
    #: ``obstacles`` (headless, 50 training episodes, seeds 101-130 after) every learned length
    #: there cost time (a fresh learner with the learned lengths: median 55 s against 40 s).
    #: Beside an obstacle a push's outcome turns on the obstacle's shape, which no context here
    #: holds, and a longer push runs the box into it; those rounds keep the leader's own.
    detours: bool = False
    #: Whether rounds that still turn the box toward the goal's angle (past the first rotation
    #: band) choose their push too. Off: on ``oriented`` (headless, 50-150 training episodes,
    #: seeds 61-90 and 101-130 after) the learned lengths there cost time (a fresh learner
    #: with them: median 36-37 s against 28 s). A turning push's worth depends on the torque
    #: the formation was given, which the contexts do not hold: the formation and the length
    #: were learned apart, and a length learned with one formation overturned the box with
    #: another.
    turning: bool = False
    #: Training only (``boxpush train``): the chance of a random arm once each has been tried.
    explore: float = 0.0

    def __post_init__(self) -> None:
        _check(len(self.lengths) >= 1 and all(0.0 < v < 60.0 for v in self.lengths),
               "push lengths must be in (0, 60) s, at least one")
        _check(len(self.approaches) >= 1 and all(0.0 < v <= 1.0 for v in self.approaches),
               "approaches must be in (0, 1], at least one")
        _check(all(0.0 < a < b for a, b in zip(self.bands, self.bands[1:], strict=False))
               and all(b > 0.0 for b in self.bands), "bands must be positive and increasing")
        _check(all(0.0 < a < b for a, b in zip(self.turn_bands, self.turn_bands[1:],
                                                 strict=False))
               and all(b > 0.0 for b in self.turn_bands),
               "turn_bands must be positive and increasing")
        _check(self.confidence >= 0.0, "confidence must be >= 0")
        _check(self.min_visits >= 0 and 0.0 <= self.explore <= 1.0,
               "min_visits must be >= 0 and explore in [0, 1]")

    @property
    def contexts(self) -> int:
        """Round an obstacle or not, times distance bands, times rotation bands."""
        return 2 * (len(self.bands) + 1) * (len(self.turn_bands) + 1)

    @property
    def arms(self) -> tuple[tuple[float, float], ...]:
        """Every (longest push, approach fraction); the first is the leader's own."""
        return tuple((n, a) for n in self.lengths for a in self.approaches)


@dataclass(frozen=True)
class LearnerParams:
    """All of the learner's parameters."""

    ga: GAParams = field(default_factory=GAParams)
    q: QParams = field(default_factory=QParams)
    arbiter: ArbiterParams = field(default_factory=ArbiterParams)
    dynamics: DynamicsParams = field(default_factory=DynamicsParams)
    planner: PlannerParams = field(default_factory=PlannerParams)
    reach: ReachParams = field(default_factory=ReachParams)
    formation: FormationParams = field(default_factory=FormationParams)
    push: PushLengthParams = field(default_factory=PushLengthParams)
    #: The friction cone of a push: must match the world's (geometry's default).
    push_cone: float = DEFAULT_PUSH_CONE

    def __post_init__(self) -> None:
        _check(0.0 < self.push_cone < math.pi / 2, "push_cone must be in (0, pi/2)")

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able copy (for logs and for the knowledge base's metadata)."""
        return dict(to_jsonable(self))

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> LearnerParams:
        """Build from :meth:`to_dict` output; missing keys take their defaults."""
        groups = {"ga": GAParams, "q": QParams, "arbiter": ArbiterParams,
                  "dynamics": DynamicsParams, "planner": PlannerParams,
                  "reach": ReachParams, "formation": FormationParams,
                  "push": PushLengthParams}
        kwargs: dict[str, Any] = {k: groups[k](**_tuples(v)) for k, v in data.items()
                                  if k in groups}
        if "push_cone" in data:
            kwargs["push_cone"] = float(data["push_cone"])
        return cls(**kwargs)


def _tuples(fields: Mapping[str, Any]) -> dict[str, Any]:
    """A group's fields from JSON: lists back to the tuples the dataclasses hold."""
    return {k: tuple(v) if isinstance(v, list) else v for k, v in fields.items()}


def to_jsonable(value: Any) -> Any:
    """Dataclasses → dicts, tuples → lists, numpy scalars → Python numbers (recursively)."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: to_jsonable(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, Mapping):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [to_jsonable(v) for v in value]
    if hasattr(value, "tolist"):  # numpy arrays and scalars
        return value.tolist()
    return value


def flat_params(params: LearnerParams) -> dict[str, str]:
    """Every number of ``params`` as ``{"ga.generations": "50", …}`` (dotted group.field keys)."""
    flat: dict[str, str] = {}
    for name, value in params.to_dict().items():
        if isinstance(value, dict):
            flat.update({f"{name}.{k}": _flat(v) for k, v in value.items()})
        else:
            flat[name] = _flat(value)
    return flat


def _flat(value: Any) -> str:
    """One value as ``--param`` takes it back: numbers by repr, tuples as "3.0,5.0"."""
    return ",".join(repr(v) for v in value) if isinstance(value, list) else repr(value)


def with_overrides(params: LearnerParams, overrides: Mapping[str, str]) -> LearnerParams:
    """``params`` with ``--param group.field=VALUE`` overrides applied (other keys ignored).

    A dotted key must name an existing group and field, and its value must parse as that
    field's type; anything else raises ValueError naming the key (so ``--param
    ga.generation=5``, a typo, fails at start instead of being ignored).
    """
    data = params.to_dict()
    for key, text in overrides.items():
        group, dot, name = key.partition(".")
        if not dot:
            continue  # not a learner number (e.g. ``knowledge``)
        fields = data.get(group)
        if not isinstance(fields, dict) or name not in fields:
            raise ValueError(f"--param {key}: the learner has no parameter {key!r}")
        fields[name] = _parse_like(fields[name], text, key)
    try:
        return LearnerParams.from_dict(data)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"learner parameters: {exc}") from None


def _parse_like(current: Any, text: str, key: str) -> Any:
    try:
        if isinstance(current, bool):
            if text.lower() not in ("true", "false", "1", "0"):
                raise ValueError(text)
            return text.lower() in ("true", "1")
        if isinstance(current, int):
            return int(text)
        if isinstance(current, list):  # a tuple of numbers: "3,5,8" (or flat_params' "[3, 5]")
            return [float(v) for v in text.strip().strip("[]").split(",") if v.strip()]
        return float(text)
    except ValueError:
        raise ValueError(f"--param {key}={text}: not a {type(current).__name__}") from None
