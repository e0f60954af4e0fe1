"""Every number a robot uses, named and documented in one place (DESIGN §4, last bullet).

Two groups: :class:`RobotParams` is the robot's body and task as the scenario describes them
(radius, speed, sensor range, force, tolerances, arena and box size), so it is filled from the
scenario file; :class:`BehaviourParams` holds the numbers the paper leaves open (wander legs,
election window, timeouts, navigation tolerances, round timing). ``--param KEY=VALUE`` overrides
any behaviour field.

Units: arena units, sim seconds (behaviour timing), wall seconds (failure detection only: the
fields say which), radians.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from world.geometry import DEFAULT_ALPHA_BINS, DEFAULT_ORIENTATION_WEIGHT, DEFAULT_PUSH_CONE
from world.scenario import Defaults, Scenario, load_scenario

__all__ = ["BehaviourParams", "Params", "RobotParams", "load_params", "robot_params"]


@dataclass(frozen=True)
class RobotParams:
    """The robot's body and the task, as the scenario gives them (defaults: the scenario's)."""

    radius: float = Defaults.ROBOT_RADIUS
    max_speed: float = Defaults.MAX_SPEED
    sensor_range: float = Defaults.SENSOR_RANGE
    max_force: float = Defaults.MAX_FORCE
    #: Box centre to goal distance that counts as reached (the world judges at this).
    goal_tolerance: float = Defaults.GOAL_TOLERANCE
    #: Orientation tolerance (rad), only used when the goal has an angle.
    goal_angle_tolerance: float = math.radians(Defaults.GOAL_ANGLE_TOLERANCE)
    arena: tuple[float, float] = Defaults.WORLD_SIZE
    box_size: tuple[float, float] = Defaults.BOX_SIZE
    #: The world's friction cone of a push (geometry's default): a push outside it does nothing.
    push_cone: float = DEFAULT_PUSH_CONE
    #: Sim seconds per control tick (one Sense); the steering never overshoots within one.
    tick: float = 1.0 / Defaults.CONTROL_RATE


@dataclass(frozen=True)
class BehaviourParams:
    """What the paper leaves open: each default says why it has that value."""

    # --- wander (sim time) -------------------------------------------------------------------
    #: Wander speed as a fraction of max speed: fast, yet a tick (0.1 s) moves < 4 units.
    wander_speed: float = 0.8
    #: A wander leg lasts uniformly between these (sim s): 2-6 s is 64-192 units, about half
    #: the arena, so a robot sweeps it without circling near its start.
    leg_min: float = 2.0
    leg_max: float = 6.0
    #: Surface gap (units) to a wall, obstacle or robot at which a wanderer turns away: two
    #: ticks at full speed, so it turns before it touches.
    hazard_gap: float = 10.0
    #: A new heading is the away direction plus up to this much either way (rad).
    turn_spread: float = math.radians(60.0)

    # --- election and failover ---------------------------------------------------------------
    #: Sim seconds a finder collects other BoxFounds before the earliest announces itself:
    #: five ticks, enough for a same-tick finder's message to arrive.
    election_window: float = 0.5
    #: Wall seconds between the leader's ``Leader`` heartbeats (4 Hz).
    leader_period: float = 0.25
    #: Wall seconds of leader silence after which the team re-elects (four missed heartbeats):
    #: a frozen leader is replaced within about a second. The cost of a shorter one is false
    #: alarms on a loaded machine: a leader starved that long is deposed (a new term, one
    #: round re-planned), never two leaders of a term.
    leader_timeout: float = 1.0
    #: Wall seconds after which a robot whose heartbeats (5 Hz) stopped counts as hung (the
    #: supervisor's :data:`~agents.system.health.HEARTBEAT_TIMEOUT_S`, four missed beats).
    peer_timeout: float = 0.8
    #: Wall seconds a team-mate's heartbeat may wait in the robot's inbox before it is read
    #: (``Bus.subscribe(poll=...)``): an eighth of ``peer_timeout``. Woken for each one, a
    #: robot of 24 spent 40% of its CPU on the 140 heartbeats a second of 28 agents.
    heartbeat_poll: float = 0.1
    #: Wall seconds vision's ``WorldState`` may wait in the robot's inbox when no ``Sense``
    #: comes (a paused or dead world); otherwise each ``Sense`` reads it first. It comes once a
    #: tick, like the ``Sense``, but apart from it: woken for both, a robot was woken twice a
    #: tick, and on this VM a wake-up costs more than the work it brings.
    vision_poll: float = 0.1
    #: A gap this long between this robot's own wall ticks (0.1 s apart) means *it* was frozen
    #: (SIGSTOP, a stalled loop): the time is not held against the others, whose messages
    #: are still waiting in its inboxes. Well under ``leader_timeout``.
    stall_after: float = 0.5

    # --- navigation (units, sim time) ---------------------------------------------------------
    #: Extra clearance of the no-go zone around the box and obstacles, beyond the radius.
    clearance: float = 1.0
    #: Waypoints sit this far beyond the radius from the box/obstacle corners (> clearance, so
    #: the edges between them stay outside the no-go zone).
    via_margin: float = 5.0
    #: Proportional gain (1/s) of the final approach: at 10 Hz a tick closes 40 % of the gap,
    #: which converges without overshoot.
    approach_gain: float = 4.0
    #: Within this of the standing point a robot sends Ready (the world pushes within 3).
    ready_tolerance: float = 2.0
    #: Once Ready, a robot holds still until it drifts beyond this (still under the world's 3).
    hold_tolerance: float = 2.5
    #: Surface gap below which a moving robot sidesteps another one.
    avoid_gap: float = 4.0
    #: Gap between a waiting robot and the box (and others' standing points).
    park_gap: float = 14.0
    #: A robot makes progress when it gets this much closer to its standing point ...
    progress_step: float = 1.0
    #: ... and reports Blocked after this many sim seconds without progress.
    blocked_after: float = 6.0

    # --- rounds (the leader) -------------------------------------------------------------------
    #: Sim seconds of the longest "begin transportation" push step. Only the push moves the box;
    #: the rest of a round (advice, walking to the contacts, Ready, settling) is ~1.5-2 s whatever
    #: the push's length, so with 1 s pushes the time to goal was 5-9x the full-force bound
    #: (issue 13). Three seconds move the paper's box ~60 units, a third of a typical distance,
    #: and still leave a round to correct the heading before the box drifts far off the line.
    push_duration: float = 3.0
    #: The longest push the leader accepts from the learner's advice (``Advice.push_length``):
    #: the learner learns how long pushes pay (agents/learner/pushlength.py), within this.
    max_push: float = 15.0
    #: Prior of the box's speed under a push (units/s), until a round has measured it: three
    #: robots of 3300 move the paper's box ~20 units in a 1 s push.
    push_speed: float = 20.0
    #: A push near the goal is timed to cover this fraction of what is left (distance, plus the
    #: orientation error weighted by ``orientation_weight``) at the measured speed: it stops
    #: short rather than overshoot the tolerance back and forth ...
    approach_fraction: float = 0.8
    #: ... and lasts at least this many sim seconds (two ticks).
    min_push: float = 0.2
    #: Sim seconds after a push before the box is measured (it slides briefly after the push;
    #: on the shipped floors it is at rest within two ticks).
    settle_time: float = 0.2
    #: Wall seconds to wait for Advice before asking again ...
    advice_timeout: float = 2.0
    #: ... and how many requests before the leader's own fallback strategy takes the round.
    advice_attempts: int = 3
    #: Sim seconds for every assigned robot to be Ready before the round is re-planned.
    assemble_timeout: float = 30.0
    #: Wall seconds without a usable WorldState (a box, not stale) after which the leader uses
    #: its own sensor's box pose (it stands at the box, so the box is in its sensor range).
    vision_timeout: float = 2.0
    #: Declare Done within this fraction of the scenario's tolerances (estimation error).
    goal_fraction: float = 0.8
    #: Stagnation (Kube & Zhang): the box moved less than ``stagnation_distance`` over the last
    #: ``stagnation_rounds`` pushes.
    stagnation_rounds: int = 3
    stagnation_distance: float = 3.0
    #: Stagnant rounds in a row (see above) after which the leader plans one round itself:
    #: its fallback is known to move the box, so the team never stalls for good.
    stagnant_takeover: int = 2
    #: Bins of alpha, the goal's angle in the box frame: geometry's, as the learner's, so states
    #: agree.
    alpha_bins: int = DEFAULT_ALPHA_BINS
    #: Reward per radian of orientation error removed: geometry's, as the learner's, so rewards
    #: agree.
    orientation_weight: float = DEFAULT_ORIENTATION_WEIGHT
    #: 1: ask the learner for every round; 0: the leader plans every round itself (the
    #: ``plan`` strategy: the baseline without learning, run with no learner process).
    use_learner: int = 1
    #: Failed rounds (Blocked, timeout) in a row after which the leader's fallback plans.
    fallback_after_failures: int = 2
    #: Misses at a contact (or within ``unreached_near`` of it: a fraction of the perimeter)
    #: before the learner is told to leave it out; the assemble timeout counts as this many.
    unreached_after: int = 2
    unreached_near: float = 0.05
    #: The fallback aims its pushes this far inside the friction cone (box may turn a little).
    cone_margin: float = math.radians(10.0)
    #: A stagnation perturbation moves each contact by up to this fraction of the perimeter.
    perturb_beta: float = 0.08

    # --- the agent loop ------------------------------------------------------------------------
    #: Wall seconds between the checks of wall-clock timers (heartbeats, timeouts).
    wall_tick: float = 0.1

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            if getattr(self, f.name) < 0:
                raise ValueError(f"robot parameter {f.name} must be >= 0")
        if self.leg_min > self.leg_max:
            raise ValueError("leg_min must not exceed leg_max")
        if self.alpha_bins < 1 or self.advice_attempts < 1 or self.stagnation_rounds < 1:
            raise ValueError("alpha_bins, advice_attempts and stagnation_rounds must be >= 1")

    def with_overrides(self, values: Mapping[str, str]) -> BehaviourParams:
        """A copy with ``values`` (``--param KEY=VALUE`` strings) applied; ValueError names a
        bad key or value."""
        types = {f.name: f.type for f in dataclasses.fields(self)}
        changes: dict[str, float | int] = {}
        for key, text in values.items():
            if key not in types:
                raise ValueError(f"unknown robot parameter {key!r}; known: {', '.join(types)}")
            try:
                changes[key] = int(text) if types[key] in (int, "int") else float(text)
            except ValueError:
                raise ValueError(f"robot parameter {key}={text!r} is not a number") from None
        return dataclasses.replace(self, **changes)  # type: ignore[arg-type]


@dataclass(frozen=True)
class Params:
    """A robot's parameters: its body (from the scenario) and its behaviour."""

    robot: RobotParams = field(default_factory=RobotParams)
    behaviour: BehaviourParams = field(default_factory=BehaviourParams)


def robot_params(scenario: Scenario) -> RobotParams:
    """The robot's body and task as ``scenario`` describes them."""
    r, g = scenario.robots, scenario.goal
    return RobotParams(
        radius=r.radius, max_speed=r.max_speed, sensor_range=r.sensor_range,
        max_force=r.max_force, goal_tolerance=g.tolerance,
        goal_angle_tolerance=math.radians(g.angle_tolerance),
        arena=(scenario.world.size[0], scenario.world.size[1]),
        box_size=(scenario.box.size[0], scenario.box.size[1]),
        tick=1.0 / scenario.physics.control_rate,
    )


def load_params(scenario: Path | None, overrides: Mapping[str, str]) -> Params:
    """Parameters from a scenario file (defaults without one) and ``--param`` overrides."""
    body = robot_params(load_scenario(scenario)) if scenario is not None else RobotParams()
    return Params(body, BehaviourParams().with_overrides(overrides))
