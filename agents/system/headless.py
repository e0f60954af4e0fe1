"""One episode without processes or a bus: the training loop of ``boxpush train``.

The same world (:class:`world.physics.World`), the same learner (:func:`decide`, :func:`learn`,
:func:`learn_rejection`) and the same robot code for the parts that shape a round (the Mover's
routes to the contact points, the leader's reachability test, its fallback plan, its matching of
robots to contacts, its step length and reward), stepped tick by tick in one process. What it
leaves out, and why that is fair for *training*: the wander and the election (the box is known
from the first tick: finding it is not what the learner learns), the camera and the vision's
estimation (ground truth instead), and wall-clock failure detection. So it is faster, not the
real system: ``boxpush eval`` measures the real processes (README says which is which).

Failed rounds follow the leader's rules (agents/robot/coordinator.py): after
``fallback_after_failures`` of them in a row, or a lasting stagnation, the round is the leader's
own plan; a repeated plan on a stuck box is perturbed. There is no ``Blocked`` here, so a robot
that cannot get to its contact waits out the assemble timeout, which the leader counts as enough
misses to name the contact to the learner at once (``StrategyRequest.unreached``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from agents.learner.decide import (
    Decision,
    RoundReport,
    Strategy,
    TaskState,
    decide,
    learn,
    learn_failure,
    learn_rejection,
    situate,
    stood,
)
from agents.learner.dynamics import PushResponse
from agents.learner.knowledge import KnowledgeBase
from agents.learner.params import LearnerParams
from agents.learner.pushlength import push_context, way_left
from agents.learner.qlearning import reward as learner_reward
from agents.robot import plans, strategy
from agents.robot.beliefs import STILL
from agents.robot.motion import Mover, Surroundings
from agents.robot.navigate import stand_target
from agents.robot.params import BehaviourParams, Params, robot_params
from protocol import messages as m
from world.paths import Rect
from world.physics import DriveCommand, PushCommand, World
from world.scenario import ResolvedScenario

__all__ = ["HeadlessResult", "run_headless"]


@dataclass
class HeadlessResult:
    """What one headless episode did."""

    success: bool = False
    time_to_goal: float | None = None
    sim_time: float = 0.0
    rounds: int = 0
    rewards: list[float] = field(default_factory=list)
    choices: dict[str, int] = field(default_factory=dict)
    final_distance: float | None = None  #: from the box's centre to the goal, at the end


@dataclass(frozen=True)
class _Team:
    world: World
    params: Params
    mover: Mover
    obstacles: tuple[m.Obstacle, ...]
    ids: tuple[str, ...]


def run_headless(resolved: ResolvedScenario, kb: KnowledgeBase, params: LearnerParams,
                 mode: Strategy, seed: int) -> tuple[HeadlessResult, KnowledgeBase]:
    """Rounds until the goal or the time limit; returns the result and the knowledge learned."""
    # A new episode: the robots stand nowhere yet (the learner agent forgets the last
    # episode's contacts the same way), so the first walk is not priced from the last one's.
    kb = replace(kb, formation=())
    s = resolved.scenario
    p = Params(robot_params(s), BehaviourParams())
    team = _Team(World(resolved), p, Mover(p.robot, p.behaviour), _obstacles(resolved),
                 resolved.robot_ids)
    out, settled = HeadlessResult(), list[tuple[float, float]]()
    # The coordinator's memory of this stretch of failed rounds: how many, and the contacts
    # robots could not get to (it plans itself after a few, and tells the learner which).
    failures, unreached = 0, list[float]()
    last: list[m.Assignment] = []  # the last round's pushes (a stuck box gets them perturbed)
    rng = np.random.default_rng([seed, 1])
    # When the round being learned began: after the last push, so that the rounds that failed
    # in between (a timed-out assembly) count in its time, as the leader counts them.
    opened = 0.0
    while team.world.sim_time < s.time_limit:
        snap = team.world.snapshot()
        # The episode ends where the real one does: when the leader, looking at the box
        # after a round, finds it safely inside the tolerance (``goal_fraction`` of it, for
        # its estimate's error) and sends Done. The world's own test (the full tolerance)
        # is met sooner: ending there, a box left 8-10 units off counted as arrived here
        # and took one more round on the real system.
        if snap.complete and strategy.goal_reached(_box(team), _goal(team), p.robot,
                                                   p.behaviour.goal_fraction):
            out.success, out.time_to_goal = True, snap.sim_time
            break
        out.rounds += 1
        stagnant = _stagnant(settled, p.behaviour)
        if failures >= p.behaviour.fallback_after_failures or (
                stagnant >= p.behaviour.stagnant_takeover):
            pushes, source, d = _own_plan(team, unreached), "leader", None
        else:
            state = _state(team, out.rounds, stagnant, unreached)
            d = decide(state, kb, params, seed, mode)
            pushes, source = _assignments(team, d, unreached)
            if source == "leader" and pushes and d.assignments:  # refused, not left to it
                kb = learn_rejection(kb, params, d.standable)
        if stagnant and last and pushes and plans.same_strategy(pushes, last):
            # As the coordinator does: the box is stuck and the plan did not change.
            pushes, source = plans.match(plans.perturb(pushes, rng, p.robot, p.behaviour),
                                         _positions(team), _box(team), p.robot), "leader"
        out.choices[source] = out.choices.get(source, 0) + 1
        before = _box(team)
        if not pushes:  # nobody can stand anywhere useful: the leader waits a tick, retries
            failures += 1
            team.world.step({})
            continue
        missed = _assemble(team, pushes)
        if missed:
            failures += 1
            unreached += [b for b in missed if b not in unreached]
            if d is not None and source != "leader":  # as the learner agent does when
                kb = learn_failure(kb, d.choice, d.arbitration.estimate, params)  # asked again
            continue
        failures, last = 0, list(pushes)
        advised = d.push if d is not None and source != "leader" else None
        duration = strategy.step_duration(
            before, _goal(team), p.behaviour, longest=None if advised is None else advised.length,
            approach=None if advised is None else advised.approach)
        _push(team, pushes, duration)
        # Where the robots now stand, as the learner agent takes it from every Experience (the
        # leader's own rounds too): the next decision counts a walk away from here.
        kb = stood(kb, [a.beta for a in pushes])
        after = _box(team)
        settled.append((after.x, after.y))
        if math.dist((after.x, after.y), (before.x, before.y)) >= p.behaviour.stagnation_distance:
            unreached = []
        r = strategy.reward(before, after, _goal(team), p.behaviour.orientation_weight)
        out.rewards.append(r)
        if d is not None and source != "leader":
            kb = learn(kb, _experience(team, state, d, before, after, pushes, duration, params,
                                       team.world.sim_time - opened), params)
        opened = team.world.sim_time
    out.sim_time = team.world.sim_time
    end, goal = _box(team), _goal(team)
    out.final_distance = math.dist((end.x, end.y), (goal.x, goal.y))
    return out, kb


def _obstacles(resolved: ResolvedScenario) -> tuple[m.Obstacle, ...]:
    """The scenario's obstacles as the vision reports them: axis-aligned bounding boxes."""
    out = []
    for o in resolved.scenario.obstacles:
        a = math.radians(o.angle)
        w = abs(o.size[0] * math.cos(a)) + abs(o.size[1] * math.sin(a))
        h = abs(o.size[0] * math.sin(a)) + abs(o.size[1] * math.cos(a))
        out.append(m.Obstacle(x=o.center[0], y=o.center[1], width=w, height=h))
    return tuple(out)


def _box(team: _Team) -> m.Pose:
    b = team.world.snapshot().box
    return m.Pose(x=b.x, y=b.y, theta=b.theta)


def _goal(team: _Team) -> m.GoalPose:
    g = team.world.snapshot().goal
    return m.GoalPose(x=g.x, y=g.y, theta=g.theta)


def _positions(team: _Team) -> dict[str, tuple[float, float]]:
    return {r.id: (r.x, r.y) for r in team.world.snapshot().robots}


def _state(team: _Team, round_: int, stagnant: int, unreached: Sequence[float]) -> TaskState:
    s, b, g = team.world.resolved.scenario, _box(team), _goal(team)
    return TaskState(
        box=(b.x, b.y, b.theta), box_size=(s.box.size[0], s.box.size[1]), goal=(g.x, g.y),
        robots=team.ids, robot_radius=s.robots.radius, max_force=s.robots.max_force,
        arena=(s.world.size[0], s.world.size[1]), goal_theta=g.theta,
        obstacles=tuple(Rect(o.x, o.y, o.width / 2, o.height / 2) for o in team.obstacles),
        term=1, round=round_, stagnant=stagnant, unreached=tuple(unreached))


def _stagnant(settled: Sequence[tuple[float, float]], b: BehaviourParams) -> int:
    """The coordinator's count of stagnant rounds (the box moved < distance over k pushes)."""
    k, count = b.stagnation_rounds, 0
    while len(settled) > k + count and math.dist(
            settled[-1 - count], settled[-1 - count - k]) < b.stagnation_distance:
        count += 1
    return count


def _assignments(team: _Team, d: Decision, unreached: Sequence[float]
                 ) -> tuple[list[m.Assignment], str]:
    """The leader's handling of an Advice: its own plan if a contact is unreachable."""
    box, p = _box(team), team.params
    if not d.assignments:  # the learner leaves the round to the leader's plan
        return _own_plan(team, unreached), "leader"
    advised = plans.spaced([m.Assignment(robot=a.robot, theta=a.theta,
                                         beta=(a.beta % 1.0) % 1.0, force=a.force)
                            for a in d.assignments], box, p.robot)
    if all(plans.reachable(a.beta, box, team.obstacles, p.robot, p.behaviour) for a in advised):
        return plans.match(advised, _positions(team), box, p.robot), d.choice
    return _own_plan(team, unreached), "leader"


def _own_plan(team: _Team, avoid: Sequence[float]) -> list[m.Assignment]:
    """The leader's fallback, away from the contacts robots could not get to."""
    box, p = _box(team), team.params
    own = plans.fallback(box, _goal(team), list(team.ids), _positions(team), team.obstacles,
                         p.robot, p.behaviour, avoid)
    return plans.match(own, _positions(team), box, p.robot)


def _assemble(team: _Team, pushes: Sequence[m.Assignment]) -> list[float]:
    """Drive every robot to its standing point (the Mover's routes). Returns the contacts of
    the robots still short of theirs at the timeout (none: every robot got there)."""
    p, world = team.params, team.world
    deadline = world.sim_time + p.behaviour.assemble_timeout
    before = _positions(team)
    while world.sim_time < deadline:
        box, where = _box(team), _positions(team)
        drives, ready = {}, 0
        for a in pushes:
            target = stand_target(box, a.beta, p.robot.box_size, p.robot.radius)
            # What the robot agent knows (agents/robot/beliefs.py): the robots in its sensor's
            # range, and which of them stood still since the previous tick (planned around;
            # the moving ones are only sidestepped).
            others = [m.SensedRobot(id=r.id, x=r.x, y=r.y) for r in world.sense(a.robot).robots]
            still = [o for o in others
                     if abs(before[o.id][0] - o.x) + abs(before[o.id][1] - o.y) < STILL]
            scene = Surroundings(where[a.robot], box, team.obstacles, others, still)
            if math.dist(where[a.robot], target.point) <= p.behaviour.ready_tolerance:
                ready += 1
                continue
            vx, vy = team.mover.to_target(scene, target)
            drives[a.robot] = DriveCommand(vx, vy)
        if ready == len(pushes):
            return []
        world.step(drives)
        before = where
    box, where = _box(team), _positions(team)
    return [a.beta for a in pushes if math.dist(where[a.robot], stand_target(
        box, a.beta, p.robot.box_size, p.robot.radius).point) > p.behaviour.ready_tolerance]


def _push(team: _Team, pushes: Sequence[m.Assignment], duration: float) -> None:
    world, b = team.world, team.params.behaviour
    commands = {a.robot: PushCommand(a.beta, a.theta, a.force or team.params.robot.max_force)
                for a in pushes}
    end = world.sim_time + duration
    while world.sim_time < end - 1e-9:
        world.step(commands)
    settle = world.sim_time + b.settle_time
    while world.sim_time < settle - 1e-9:
        world.step({})


def _experience(team: _Team, state: TaskState, d: Decision, before: m.Pose, after: m.Pose,
                pushes: Sequence[m.Assignment], duration: float,
                params: LearnerParams, round_time: float) -> RoundReport:
    """What the learner agent makes of the leader's Experience (agents/learner/agent.py)."""
    s = team.world.resolved.scenario
    b0, b1 = (before.x, before.y, before.theta), (after.x, after.y, after.theta)
    target = d.subgoal
    aim = state.goal_theta if target == state.goal else None
    d0, d1 = math.dist(b0[:2], target), math.dist(b1[:2], target)
    r = learner_reward(d0, d1) if aim is None else learner_reward(
        d0, d1, b0[2] - aim, b1[2] - aim, params.q.orientation_weight)
    obs = PushResponse.from_round([(a.theta, a.beta, a.force or s.robots.max_force)
                                  for a in pushes], (s.box.size[0], s.box.size[1]), b0, b1,
                                 duration, params.push_cone)
    goal = _goal(team)
    nxt = replace(state, box=b1, goal=(goal.x, goal.y), goal_theta=goal.theta)
    reached = team.world.snapshot().complete
    push = d.push
    then = situate(nxt, params)
    return RoundReport(d.state_bin, d.action, d.choice, r, then[2], reached, obs,
                       d.ga.genes if d.choice == "ga" else (), d.arbitration.estimate,
                       None if push is None else push.context, None if push is None else push.arm,
                       round_time, duration,
                       push_context(b1, (goal.x, goal.y), goal.theta, then[0], params.push),
                       (way_left(b0[:2], target, (goal.x, goal.y)),
                        way_left(b1[:2], then[0], (goal.x, goal.y))))
