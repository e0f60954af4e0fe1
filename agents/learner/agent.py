"""The ``learner`` process: the paper's learning/evolution agent on the bus.

It answers each ``StrategyRequest`` with an ``Advice`` (the GA proposal, the RL proposal, the
arbitrator's probabilities and choice, the dynamic model's predictions) and folds each
``Experience`` into the knowledge base, which it saves atomically after every update so that a
restarted learner keeps what was learned (on a worker thread, :mod:`agents.learner.saver`, so
that the next answer does not wait for the disk).

Nothing is learned twice or lost: the knowledge base records the id (``term/round``) of every
experience taken in, and a repeat is ignored (the leader resends every experience of its term
when the learner comes back, so those it missed while down arrive after all); the decision of
every answered request is kept on disk (:mod:`agents.learner.pending`), so an experience that
arrives after a restart is learned against the same decision. The ids belong to one episode
(``--param episode=ID``, the same for every restart of the learner within it): a knowledge base
carried into a new episode keeps what it learned but starts a new list. A
``KnowledgeSnapshot`` of the base is published for the log whenever a recorder appears
(``start``; a restarted recorder gets one too) and in teardown (``end``).

Determinism (for replay with a live learner swapped in): an ``Advice`` depends only on the
request, the knowledge base and the seed; a request waits for the previous round's experience
(zenoh may hand the two over in either order), so the knowledge base it meets does not depend on
thread timing. The learner learns toward the subgoal it aimed at, so
it recomputes reward and next state from the experience's box poses relative to the decision it
made for that (term, round); the leader's own reward (toward the final goal) stays in the log.
Everything else a replay needs is published: ``AgentParams`` at start (every number, after the
``--param group.field=VALUE`` overrides) and a ``KnowledgeSnapshot`` of the knowledge base after
setup (``start``) and in teardown (``end``).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import math
from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Literal

from agents.learner import knowledge, qlearning
from agents.learner.arbitrator import Source
from agents.learner.decide import (
    STRATEGIES,
    Decision,
    RobotPush,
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
from agents.learner.dynamics import ExpectedResponse, PushResponse
from agents.learner.params import LearnerParams, flat_params, with_overrides
from agents.learner.pending import Pending, load_pending, save_pending
from agents.learner.pushlength import push_context, way_left
from agents.learner.saver import BackgroundSaver
from agents.runtime.agent import Agent, AgentOptions, default_log
from protocol import messages as m
from protocol import topics as t
from world.paths import Rect
from world.scenario import Scenario, load_scenario

__all__ = ["LearnerAgent", "advice_message", "arbitration_fields", "learner_strategy",
           "task_state"]

log = logging.getLogger(__name__)

#: Decisions remembered for matching experiences (a few rounds of slack is plenty).
REMEMBERED_DECISIONS = 64
#: Wall seconds a request waits for the previous round's experience (see ``_on_request``):
#: half the leader's advice timeout, so a wait never makes it ask again.
EXPERIENCE_WAIT_S = 1.0


def _awaited(req: m.StrategyRequest) -> int:
    """The round whose Experience should be learned before ``req`` is answered."""
    return req.round - 1 if req.last_experience is None else req.last_experience


def task_state(req: m.StrategyRequest, scenario: Scenario) -> TaskState:
    """The learner's view of a request."""
    s = scenario
    return TaskState(
        box=(req.box.x, req.box.y, req.box.theta), box_size=(s.box.size[0], s.box.size[1]),
        goal=(req.goal.x, req.goal.y), robots=tuple(req.robots),
        robot_radius=s.robots.radius, max_force=s.robots.max_force,
        arena=(s.world.size[0], s.world.size[1]), goal_theta=req.goal.theta,
        obstacles=tuple(Rect(o.x, o.y, o.width / 2, o.height / 2) for o in req.obstacles),
        term=req.term, round=req.round, stagnant=req.stagnant, unreached=tuple(req.unreached),
    )


def _assignments(items: Sequence[RobotPush]) -> list[m.Assignment]:
    # Beta is a fraction of the perimeter: wrap it into [0, 1) as the protocol requires.
    return [m.Assignment(robot=a.robot, theta=a.theta, beta=(a.beta % 1.0) % 1.0, force=a.force)
            for a in items]


def _prediction(p: ExpectedResponse) -> m.Prediction:
    return m.Prediction(dx=p.displacement[0], dy=p.displacement[1], dtheta=p.rotation,
                        distance=max(0.0, p.distance), reward=p.reward)


def advice_message(d: Decision) -> m.Advice:
    """The ``Advice`` of a decision."""
    arb = d.arbitration
    ga = m.Proposal(source="ga", assignments=_assignments(d.ga.assignments),
                    score=d.ga.fitness, generations=d.ga.generations,
                    prediction=_prediction(d.ga.prediction))
    rl = m.Proposal(source="rl", assignments=_assignments(d.rl.assignments),
                    score=d.rl.q_value, action=d.rl.action, visits=d.rl.visits,
                    prediction=_prediction(d.rl.prediction))
    return m.Advice(
        term=d.term, round=d.round, subgoal=m.GoalPose(x=d.subgoal[0], y=d.subgoal[1]),
        alpha=d.alpha, state=d.state_bin, ga=ga, rl=rl, p_ga=arb.p_ga, p_rl=arb.p_rl,
        choice=arb.choice, assignments=_assignments(d.assignments),
        arbitration=arbitration_fields(d), temperature=arb.temperature, strategy=d.strategy,
        push_length=None if d.push is None else d.push.length,
        approach=None if d.push is None else d.push.approach,
    )


def arbitration_fields(d: Decision) -> dict[str, float]:
    """The arbitrator's inputs, records and outputs, flat (``Advice.arbitration``)."""
    arb, i = d.arbitration, d.arbitration.inputs
    out = {"ga_value": arb.ga_value, "rl_value": arb.rl_value, "ga_predicted": i.ga_predicted,
           "rl_predicted": i.rl_predicted, "rl_q": i.rl_q, "rl_visits": float(i.rl_visits),
           "discount": i.discount, "forced": float(arb.forced),
           "ga_seeds": float(d.ga.seeded), "ga_kept": float(d.ga.kept),
           "ga_factor": d.ga.factor, "rl_factor": d.rl.factor,
           "torque_target": d.ga.torque_target, "usable_contacts": float(d.usable),
           "rl_standable": float(d.rl.standable),
           "yielded": float(not d.assignments)}  # decide.yields: the leader plans it
    for name in ("ga", "rl", "scale"):
        record = getattr(i.stats, name)
        out[f"{name}_count"], out[f"{name}_mean"] = float(record.count), record.mean
    if d.action is not None:
        out["action"] = float(d.action)
    if d.push is not None:  # the push length's choice: its context, arm and record
        out |= {"push_context": float(d.push.context), "push_arm": float(d.push.arm),
                "push_visits": float(d.push.visits), "push_explored": float(d.push.explored)}
        if d.push.value is not None:  # the expected sim s to the goal, once trusted
            out["push_time_to_goal"] = d.push.value
    return out


class LearnerAgent(Agent):
    """The learning/evolution agent (kind ``learner``)."""

    kind = "learner"

    def __init__(self, options: AgentOptions) -> None:
        super().__init__(options)
        self.scenario = load_scenario(options.scenario) if options.scenario else Scenario()
        self.params = with_overrides(LearnerParams(), options.params)
        default_kb = (options.out or default_log(options.run)).with_suffix(".knowledge.json")
        self.kb_path = Path(options.params.get("knowledge", str(default_kb)))
        self.strategy = learner_strategy(options.params.get("strategy", "hybrid"))
        loaded = knowledge.load(self.kb_path, self.params)
        self._started_from = loaded  # the "start" snapshot: what a replayed learner loads
        self.kb = loaded
        episode = options.params.get("episode", "")
        if self.kb.episode != episode or not episode:
            # A new episode (saved with the first update): what an earlier one took in is not
            # this one's. A learner restarted within its episode keeps both the count and ids.
            self.kb = replace(self.kb, episodes=self.kb.episodes + 1, episode=episode,
                              experiences=(), formation=())
        self._taken = set(self.kb.experiences)
        self._decisions: OrderedDict[tuple[int, int], Pending] = load_pending(self.kb_path)
        self._started = False  # whether the "start" snapshot is out
        #: Set once an experience learned is in the file (tests and tools wait on it).
        self.learned_one = asyncio.Event()
        self._saver = BackgroundSaver()
        self.answered = 0
        self.learned = 0
        self.refused = 0
        self.fenced = 0
        self.repeated = 0
        self.failures = 0  #: advised rounds that never pushed, counted against their source
        self._failed: OrderedDict[tuple[int, int], None] = OrderedDict()
        self.newest_term = 0
        self._ended = False
        self._heard: OrderedDict[tuple[int, int], None] = OrderedDict()  # experiences seen
        self._deferred: m.StrategyRequest | None = None
        self._release: asyncio.TimerHandle | None = None
        self._stood_at = (0, 0)  # the (term, round) whose contacts kb.formation holds

    async def setup(self) -> None:
        """Build the GA's tables and the catalogue, then listen for requests and experiences."""
        self._warm_up()
        self.bus.subscribe(t.STRATEGY_REQUEST, self._on_request)
        self.bus.subscribe(t.EXPERIENCE, self._on_experience)
        self.bus.watch_alive(self._on_alive)

    def _warm_up(self) -> None:
        # One throwaway decision for the scenario's box and team, before the liveliness token
        # (the world waits for it): the first real one otherwise spent ~0.3 s of wall time
        # building lookup tables while the world, at --speed max, ran ~5 s of sim time on.
        s = self.scenario
        if s.robots.count < 2:
            return
        w, h = s.world.size[0], s.world.size[1]
        state = TaskState(
            box=(0.5 * w, 0.5 * h, 0.0), box_size=(s.box.size[0], s.box.size[1]),
            goal=(0.75 * w, 0.5 * h), robots=tuple(f"r{i}" for i in range(s.robots.count)),
            robot_radius=s.robots.radius, max_force=s.robots.max_force, arena=(w, h))
        decide(state, knowledge.KnowledgeBase.fresh(self.params), self.params, 0, self.strategy)

    def _on_alive(self, agent: str, alive: bool) -> None:
        # Published when a recorder is listening, not at setup: sooner it would reach nobody.
        if alive and agent == "recorder" and not self.stopping.is_set():
            self._snapshot("start")

    async def teardown(self) -> None:
        """Publish the knowledge the run leaves (the recorder, stopped last, still hears it)."""
        if self._release is not None:
            self._release.cancel()
        if self._bus is not None and not self._ended:
            self._ended = True
            self._snapshot("end")
        self._saver.close()  # the last knowledge written before the process ends

    def effective_params(self) -> dict[str, str]:
        """The ``--param``s plus every learner number as it is used (dotted keys)."""
        return {**flat_params(self.params), **self.options.params,
                "knowledge": str(self.kb_path)}

    def _snapshot(self, phase: Literal["start", "end"]) -> None:
        # Once each: "start" when a recorder appears or, with none (a replay), before the first
        # answer. It is the base as loaded (before this episode is counted in it), so that a
        # learner started from the snapshot counts the episode the same way.
        if phase == "start":
            if self._started:
                return
            self._started = True
        kb = self._started_from if phase == "start" else self.kb
        text = json.dumps(kb.to_dict(), allow_nan=False)
        self.bus.publish(t.KNOWLEDGE, m.KnowledgeSnapshot(phase=phase, knowledge=text,
                                                          rounds=kb.rounds))

    def heartbeat_info(self) -> dict[str, str | int | float | bool | None]:
        """Requests answered, experiences learned and taken in, knowledge rounds."""
        return {"answered": self.answered, "learned": self.learned, "rounds": self.kb.rounds,
                "taken": len(self._taken), "repeated": self.repeated, "failures": self.failures,
                "save_failures": self._saver.failures,
                "strategy": self.strategy,
                "refused": self.refused, "fenced": self.fenced}

    def _on_request(self, req: m.StrategyRequest) -> None:
        # The round whose Experience the leader sent last (a leader that does not say: r-1).
        # Not r-1 itself when it says: a failed round (Blocked, assemble timeout) sends no
        # Experience, and waiting EXPERIENCE_WAIT_S wall for it cost a team at --speed max
        # ~19 s of sim time per failed round (issue 13, obstacles seed 2).
        self._learn_failures(req)
        previous = (req.term, _awaited(req))
        if previous in self._decisions and previous not in self._heard:
            # The leader sends that Experience before this request, but zenoh hands each
            # subscription's samples over on its own thread, so they may arrive swapped:
            # answer once that experience is in (or after EXPERIENCE_WAIT_S without it), so the
            # advice never depends on which thread won. (Replay relies on this.)
            if self._release is not None:  # a newer request supersedes the one waiting
                self._release.cancel()
            self._deferred = req
            self._release = asyncio.get_running_loop().call_later(
                EXPERIENCE_WAIT_S, self._answer_deferred)
            return
        self._answer(req)

    def _learn_failures(self, req: m.StrategyRequest) -> None:
        """Rounds of this term that we advised after the leader's last Experience and before
        this request sent none: they never pushed (a Blocked, an assembly timeout). Each counts
        against the source that chose it, once. (A leader that says nothing of its last
        Experience, or a fallback round of its own that failed, tells us nothing here.)"""
        if req.last_experience is None:
            return
        failed = [(key, chosen, pending.estimate) for key, pending in self._decisions.items()
                  if key[0] == req.term and req.last_experience < key[1] < req.round
                  and key not in self._heard and key not in self._failed
                  and (chosen := pending.choice) is not None]
        for key, chosen, estimate in failed:
            self._failed[key] = None
            self.kb = learn_failure(self.kb, chosen, estimate, self.params)
            self.failures += 1
        while len(self._failed) > REMEMBERED_DECISIONS:
            self._failed.popitem(last=False)
        if failed:
            self._save()

    def _answer_deferred(self) -> None:
        req, self._deferred = self._deferred, None
        if self._release is not None:
            self._release.cancel()
            self._release = None
        if req is not None:
            self._answer(req)

    def _answer(self, req: m.StrategyRequest) -> None:
        self._snapshot("start")  # no-op once out
        if req.term < self.newest_term:
            self.fenced += 1
            return  # a deposed leader that came back: its term is over
        self.newest_term = req.term
        self.bus.sim_time = req.header.sim_time
        try:
            state = task_state(req, self.scenario)
            decision = decide(state, self.kb, self.params, self.options.seed, self.strategy)
        except ValueError as exc:
            # A request the algorithms cannot serve (e.g. one robot) gets no advice: the
            # leader's timeout falls back to its own plan. Never let one bad request kill us.
            self.refused += 1
            log.warning("no advice for term %d round %d: %s", req.term, req.round, exc)
            return
        self._remember(req, decision)
        self.bus.publish(t.ADVICE, advice_message(decision))
        self.answered += 1

    def _remember(self, req: m.StrategyRequest, decision: Decision) -> None:
        # A round left to the leader (decide.yields) is neither source's: if the leader's own
        # plan for it fails, that failure is not counted against the GA or the RL.
        choice = decision.choice if decision.assignments else None
        self._decisions[(req.term, req.round)] = Pending(
            req, (decision.subgoal[0], decision.subgoal[1]), decision.state_bin, decision.action,
            tuple(decision.ga.genes), decision.arbitration.estimate, choice,
            None if decision.push is None else decision.push.context,
            None if decision.push is None else decision.push.arm, decision.standable)
        while len(self._decisions) > REMEMBERED_DECISIONS:
            self._decisions.popitem(last=False)
        save_pending(self._decisions, self.kb_path)  # before the Advice leaves

    def _on_experience(self, exp: m.Experience) -> None:
        self._heard[(exp.term, exp.round)] = None
        while len(self._heard) > REMEMBERED_DECISIONS:
            self._heard.popitem(last=False)
        self._learn(exp)
        waiting = self._deferred
        if waiting is not None and (waiting.term, _awaited(waiting)) == (exp.term, exp.round):
            self._answer_deferred()

    def _learn(self, exp: m.Experience) -> None:
        eid = knowledge.experience_id(exp.term, exp.round)
        if eid in self._taken:
            self.repeated += 1  # a resend of one already taken in
            return
        remembered = self._decisions.get((exp.term, exp.round))
        kb = self.kb
        # Learned only from our own advice of a current term: a fallback round, or an old
        # term's round arriving late, is taken in (recorded) without being learned from.
        if remembered is not None and exp.term >= self.newest_term:
            if exp.source != "leader":
                kb = learn(kb, self._experience(exp, remembered), self.params)
                self.learned += 1
            elif exp.rejected:
                # It refused our contacts as unreachable: learn to stand further off the walls.
                kb = learn_rejection(kb, self.params, remembered.standable)
                self.learned += 1
        if (exp.term, exp.round) >= self._stood_at and exp.assignments:
            # Where the robots stand now (a resent older round does not move them back).
            self._stood_at = (exp.term, exp.round)
            kb = stood(kb, [a.beta for a in exp.assignments])
        self._taken.add(eid)
        # ``learn`` builds a new base from the learned numbers: carry the episode's ids over.
        self.kb = replace(kb, episode=self.kb.episode, experiences=(*self.kb.experiences, eid))
        self._save(self.learned_one.set)

    def _save(self, then: Callable[[], None] | None = None) -> None:
        """Save the knowledge base as it is now (the write happens on the saver's thread);
        ``then`` runs on this loop once it is on disk."""
        text = knowledge.to_text(self.kb)
        if then is None:
            self._saver.save(text, self.kb_path)
            return
        loop, call = asyncio.get_running_loop(), then

        def back_on_the_loop() -> None:
            if not loop.is_closed():
                # The loop may close in between: then nobody waits any more.
                with contextlib.suppress(RuntimeError):
                    loop.call_soon_threadsafe(call)

        self._saver.save(text, self.kb_path, back_on_the_loop)

    def _experience(self, exp: m.Experience, pending: Pending) -> RoundReport:
        s = self.scenario
        state = task_state(pending.request, self.scenario)
        target = pending.subgoal
        before = (exp.box_before.x, exp.box_before.y, exp.box_before.theta)
        after = (exp.box_after.x, exp.box_after.y, exp.box_after.theta)
        d0 = math.dist(before[:2], target)
        d1 = math.dist(after[:2], target)
        # The next state is the request's situation with the box where it went (same obstacles,
        # same goal unless it changed), so its bin is taken against the planner's next subgoal.
        next_state = replace(state, box=after, goal=(exp.goal.x, exp.goal.y),
                             goal_theta=exp.goal.theta)
        goal = (exp.goal.x, exp.goal.y)
        reached = math.dist(after[:2], goal) <= s.goal.tolerance
        next_target = situate(next_state, self.params)
        pushes = [(a.theta, a.beta, a.force) for a in exp.assignments]
        obs = PushResponse.from_round(pushes, (s.box.size[0], s.box.size[1]), before, after,
                                     exp.duration or 1.0, self.params.push_cone) \
            if pushes else None
        # The angle counts where the decision aimed at the final goal and that goal has one.
        aim = state.goal_theta if target == state.goal else None
        r = qlearning.reward(d0, d1) if aim is None else qlearning.reward(
            d0, d1, before[2] - aim, after[2] - aim, self.params.q.orientation_weight)
        chosen: Source = "rl" if exp.source == "rl" else "ga"
        return RoundReport(
            state_bin=pending.state_bin, action=pending.action, chosen=chosen, reward=r,
            next_state_bin=next_target[2], done=reached, observation=obs,
            genes=pending.genes if chosen == "ga" else (),
            estimate=pending.estimate, push_context=pending.push_context,
            push_arm=pending.push_arm, round_time=exp.round_time, push_time=exp.duration,
            push_next=push_context(after, goal, exp.goal.theta, next_target[0],
                                   self.params.push),
            goal_distances=(way_left(before[:2], target, goal),
                            way_left(after[:2], next_target[0], goal)),
        )


def learner_strategy(text: str) -> Strategy:
    """``--param strategy=...``: hybrid, ga or rl; ValueError names the bad value."""
    for mode in STRATEGIES:
        if text == mode:
            return mode
    raise ValueError(f"learner strategy {text!r} is not one of {', '.join(STRATEGIES)}")
