"""Every message of the system, as frozen pydantic v2 models.

The names of the models and of the fields listed in DESIGN.md §3 are fixed: tools outside the
repository read logs by them. Conventions:

* positions are in arena units, angles in radians, times in seconds;
* force directions ``theta`` and locations ``beta`` are in the **box frame**
  (see :mod:`world.geometry`), so a strategy does not change meaning when the box turns;
* no float may be NaN or infinite: :data:`Finite` rejects them at construction and at decode;
* every message carries a :class:`Header` that the bus stamps on publish.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field

from protocol.liveness import BASE_PERIOD_S, MAX_PERIOD_S

__all__ = [
    "Advice",
    "AgentParams",
    "Assignment",
    "Begin",
    "Blocked",
    "BoxFound",
    "CameraFrame",
    "Command",
    "Done",
    "Drive",
    "Experience",
    "Finite",
    "Goal",
    "GoalPose",
    "GroundTruth",
    "Header",
    "Heartbeat",
    "KnowledgeSnapshot",
    "Leader",
    "Message",
    "Obstacle",
    "Pose",
    "Prediction",
    "Proposal",
    "Push",
    "Ready",
    "RobotPose",
    "Sense",
    "SensedRobot",
    "StrategyRequest",
    "WorldState",
]

#: A float that is neither NaN nor infinite.
Finite = Annotated[float, Field(allow_inf_nan=False)]
NonNegative = Annotated[float, Field(ge=0.0, allow_inf_nan=False)]
Count = Annotated[int, Field(ge=0)]


class Frozen(BaseModel):
    """Base of every model here: immutable, strict about unknown fields, finite floats."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)


class Header(Frozen):
    """Who sent a message, its place in the sender's stream, and when (sim and wall clock)."""

    sender: str = ""
    seq: Count = 0
    sim_time: NonNegative = 0.0
    wall_time: NonNegative = 0.0


class Message(Frozen):
    """A message on the bus: a header plus its own fields. The bus stamps the header."""

    header: Header = Field(default_factory=Header)


# --- shared value types -------------------------------------------------------------------


class Pose(Frozen):
    """A planar pose: position in arena units, heading in radians."""

    x: Finite
    y: Finite
    theta: Finite = 0.0


class GoalPose(Frozen):
    """A goal: a position, and an orientation only when the task asks for one."""

    x: Finite
    y: Finite
    theta: Finite | None = None


class RobotPose(Frozen):
    """A robot's pose, with its id (``robot-1`` …)."""

    id: str
    x: Finite
    y: Finite
    theta: Finite = 0.0


class Obstacle(Frozen):
    """A static axis-aligned rectangular obstacle."""

    x: Finite
    y: Finite
    width: Annotated[float, Field(gt=0.0, allow_inf_nan=False)]
    height: Annotated[float, Field(gt=0.0, allow_inf_nan=False)]


class Assignment(Frozen):
    """One robot's part of a cooperation strategy: push direction and location, box frame."""

    robot: str
    theta: Finite
    beta: Annotated[float, Field(ge=0.0, lt=1.0, allow_inf_nan=False)]
    force: NonNegative = 0.0


# --- liveness -------------------------------------------------------------------------------


class Heartbeat(Message):
    """An agent is alive and its event loop is turning; carries its state for the log.

    ``period`` is the wall seconds until its next heartbeat (it grows with the team:
    :mod:`protocol.liveness`); receivers time its silence by it.
    """

    agent: str
    kind: str
    state: str = "running"
    period: Annotated[float, Field(gt=0.0, le=MAX_PERIOD_S)] = BASE_PERIOD_S
    info: dict[str, str | int | float | bool | None] = Field(default_factory=dict)


class AgentParams(Message):
    """What an agent runs with, published once at start so that the log can replay it.

    ``params`` are the agent's effective parameters as text: its ``--param``s plus the resolved
    defaults it chose to report (the learner: every number of its :class:`LearnerParams`,
    flattened to dotted keys); ``seed`` and ``scenario`` are the options it was started with.
    """

    agent: str
    kind: str
    seed: Count = 0
    scenario: str = ""
    params: dict[str, str] = Field(default_factory=dict)


# --- world --------------------------------------------------------------------------------


class GroundTruth(Message):
    """The true state of the world, for the recorder and evaluation; never used by agents."""

    tick: Count
    box: Pose
    robots: list[RobotPose]
    goal: GoalPose
    complete: bool = False


class CameraFrame(Message):
    """A top-down image of the arena, row 0 = top of the arena.

    ``encoding`` is ``png`` (8-bit RGB PNG, the default: a few KB a frame) or ``rgb8`` (raw,
    row-major, ``step = 3 * width``).
    """

    model_config = ConfigDict(ser_json_bytes="base64", val_json_bytes="base64")

    frame: Count
    width: Annotated[int, Field(gt=0)]
    height: Annotated[int, Field(gt=0)]
    scale: Annotated[float, Field(gt=0.0, allow_inf_nan=False)]
    encoding: Literal["rgb8", "png"] = "rgb8"
    data: bytes


class SensedRobot(Frozen):
    """Another robot inside this robot's sensor range."""

    id: str
    x: Finite
    y: Finite


class Sense(Message):
    """What the world tells robot ``robot`` each control tick: odometry and its local sensor."""

    robot: str
    tick: Count
    odometry: Pose
    vx: Finite = 0.0
    vy: Finite = 0.0
    box: Pose | None = None
    robots: list[SensedRobot] = Field(default_factory=list)
    walls: dict[str, NonNegative] = Field(default_factory=dict)
    obstacles: list[Obstacle] = Field(default_factory=list)
    touching_box: bool = False
    bumped: bool = False
    pushing: bool = False


class Drive(Message):
    """A robot's motion set-point for one control tick: world-frame velocity."""

    robot: str
    tick: Count
    vx: Finite
    vy: Finite


class Push(Message):
    """A robot pushes the box at ``beta`` in direction ``theta`` (box frame) for one tick."""

    robot: str
    tick: Count
    beta: Annotated[float, Field(ge=0.0, lt=1.0, allow_inf_nan=False)]
    theta: Finite
    force: NonNegative


class Goal(Message):
    """A (new) goal pose: from the scenario at start, or the paper's sudden goal change."""

    goal: GoalPose
    reason: str = ""


# --- vision -------------------------------------------------------------------------------


class WorldState(Message):
    """The vision agent's estimate of the world, fused from camera frames and odometry."""

    frame: Count = 0
    box: Pose | None = None
    robots: list[RobotPose] = Field(default_factory=list)
    goal: GoalPose | None = None
    obstacles: list[Obstacle] = Field(default_factory=list)
    stale: bool = False
    age: NonNegative = 0.0


# --- team protocol ------------------------------------------------------------------------


class BoxFound(Message):
    """A robot reached the box: the first to do so (by sim time, then id) leads."""

    robot: str
    box: Pose
    found_at: NonNegative


class Leader(Message):
    """The leader of ``term``; repeated as the leader's heartbeat."""

    term: Annotated[int, Field(ge=1)]
    leader: str
    box: Pose | None = None
    found_at: NonNegative = 0.0


class Prediction(Frozen):
    """The local dynamic model's prediction of a strategy's outcome."""

    dx: Finite = 0.0
    dy: Finite = 0.0
    dtheta: Finite = 0.0
    distance: NonNegative = 0.0
    reward: Finite = 0.0


class Proposal(Frozen):
    """One candidate strategy (GA or RL) with the numbers that justify it."""

    source: Literal["ga", "rl"]
    assignments: list[Assignment]
    score: Finite = 0.0
    action: int | None = None
    visits: Count = 0
    generations: Count = 0
    prediction: Prediction = Field(default_factory=Prediction)


class StrategyRequest(Message):
    """The leader asks the learner for the next round's strategy."""

    term: Annotated[int, Field(ge=1)]
    round: Count
    leader: str
    robots: list[str]
    box: Pose
    goal: GoalPose
    obstacles: list[Obstacle] = Field(default_factory=list)
    #: Consecutive rounds the box has barely moved (Kube & Zhang's stagnation): > 0 asks the
    #: learner for a different strategy than the last one.
    stagnant: Count = 0
    #: The round of the last Experience this leader sent in this term (0: none yet). A round
    #: that failed (Blocked, assemble timeout) sends none, so the learner must not wait for
    #: round - 1's; ``None`` (a leader that does not say) makes it wait for round - 1's.
    last_experience: Count | None = None
    #: Contact points (β) that a robot could not get to since the box last moved (its
    #: Blocked, or not Ready by the assemble timeout): the learner leaves them out this time.
    unreached: list[Annotated[float, Field(ge=0.0, lt=1.0)]] = Field(default_factory=list)


class Advice(Message):
    """The learner's answer: both proposals, the arbitrator's probabilities, its choice."""

    term: Annotated[int, Field(ge=1)]
    round: Count
    subgoal: GoalPose
    alpha: Finite
    state: Count
    ga: Proposal
    rl: Proposal
    p_ga: Annotated[float, Field(ge=0.0, le=1.0, allow_inf_nan=False)]
    p_rl: Annotated[float, Field(ge=0.0, le=1.0, allow_inf_nan=False)]
    choice: Literal["ga", "rl"]
    #: The chosen proposal's pushes. Empty when neither proposal is predicted to gain
    #: (``arbitration["yielded"]`` 1): the leader then plans the round itself, and ``choice``
    #: and the probabilities are still the arbitrator's, logged as they came out.
    assignments: list[Assignment]
    #: Everything the arbitrator's choice depended on, so it can be recomputed from the log:
    #: ga_predicted, rl_predicted, rl_q, rl_visits, discount, the records (ga_count, ga_mean,
    #: rl_count, rl_mean, scale_count, scale_mean), the blended ga_value and rl_value, and
    #: ``action`` (the catalogue action executed; absent for a GA formation of its own).
    arbitration: dict[str, float] = Field(default_factory=dict)
    #: The softmax temperature of this choice (reward units).
    temperature: Annotated[float, Field(gt=0.0, allow_inf_nan=False)] = 1.0
    #: The learner's mode (``boxpush run --strategy``): hybrid arbitrates, ga/rl are fixed.
    strategy: Literal["hybrid", "ga", "rl"] = "hybrid"
    #: The longest push the learner advises for this round (sim s; it learns how long pushes
    #: pay). The leader bounds it and still times its approach to the goal; None: its own.
    push_length: Annotated[float, Field(gt=0.0, le=60.0, allow_inf_nan=False)] | None = None
    #: The fraction of what is left that a push near the goal should cover (the learner learns
    #: it with the push length); None: the leader's own.
    approach: Annotated[float, Field(gt=0.0, le=1.0, allow_inf_nan=False)] | None = None


class Command(Message):
    """The leader's command for one round: an assignment for every robot taking part."""

    term: Annotated[int, Field(ge=1)]
    round: Count
    assignments: list[Assignment]
    duration: Annotated[float, Field(gt=0.0, allow_inf_nan=False)] = 2.0
    source: Literal["ga", "rl", "leader"] = "leader"


class Ready(Message):
    """A robot stands at its assigned contact point for this round."""

    term: Annotated[int, Field(ge=1)]
    round: Count
    robot: str


class Blocked(Message):
    """A robot cannot reach its assigned contact point; the leader should re-plan."""

    term: Annotated[int, Field(ge=1)]
    round: Count
    robot: str
    reason: str = ""


class Begin(Message):
    """"Begin transportation": every assigned robot pushes for ``duration`` sim seconds."""

    term: Annotated[int, Field(ge=1)]
    round: Count
    duration: Annotated[float, Field(gt=0.0, allow_inf_nan=False)] = 2.0


class Experience(Message):
    """The outcome of a finished round, for the learner to learn from."""

    term: Annotated[int, Field(ge=1)]
    round: Count
    source: Literal["ga", "rl", "leader"]
    state: Count
    action: int | None = None
    assignments: list[Assignment]
    reward: Finite
    next_state: Count
    box_before: Pose
    box_after: Pose
    goal: GoalPose
    duration: NonNegative = 0.0
    #: Contact points (betas) of the learner's advice that the leader found unreachable this
    #: round (it then planned the round itself): the learner learns to stand further off.
    rejected: list[Annotated[float, Field(ge=0.0, lt=1.0)]] = Field(default_factory=list)
    #: Sim seconds from the start of the first round since the leader's last Experience (the
    #: rounds that failed in between count) to the box's measurement: what the round cost, for
    #: the learner's choice of push length. None: not said.
    round_time: NonNegative | None = None


class KnowledgeSnapshot(Message):
    """The learner's knowledge base, as its JSON file: once after setup, once in teardown.

    ``start`` is what a replay starts a replaced learner from; ``end`` is what the run's learning
    left (``boxpush check`` finds every experience the leaders sent in its ids); ``start`` against
    ``end`` shows what the run taught. The recorder also stores each as an MCAP attachment
    ``knowledge/<sender>/<phase>.json``.
    """

    phase: Literal["start", "end"]
    knowledge: str
    rounds: Count = 0


class Done(Message):
    """The leader declares the task complete."""

    term: Annotated[int, Field(ge=1)]
    rounds: Count
    sim_time: NonNegative
    success: bool = True
