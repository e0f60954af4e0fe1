"""``boxpush train``'s headless loop: it moves the box, and the knowledge accumulates."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from agents.learner import knowledge
from agents.learner.decide import Decision, TaskState
from agents.learner.knowledge import KnowledgeBase
from agents.learner.params import LearnerParams
from agents.robot.params import BehaviourParams
from agents.system.headless import run_headless
from agents.system.training import TrainPlan, train
from protocol import messages as m
from world.scenario import load_scenario, resolve
from world.scenarios import find_scenario

PAPER = load_scenario(find_scenario("paper"))


def test_a_headless_episode_reaches_the_goal_and_learns() -> None:
    params = LearnerParams()
    result, kb = run_headless(resolve(PAPER.model_copy(update={"seed": 3})),
                              KnowledgeBase.fresh(params), params, "hybrid", 3)
    assert result.success and result.time_to_goal is not None
    assert kb.rounds == sum(v for k, v in result.choices.items() if k != "leader") > 0
    assert kb.dynamics.observations == kb.rounds


def test_a_headless_episode_ends_where_the_leader_would_send_done() -> None:
    # Seeds 4, 9 and 11 left the box 8.6-9.5 units off when the loop ended at the world's
    # tolerance (10); the leader sends Done only inside goal_fraction of it (8 units), so on
    # the real system each took one more round.
    params, b = LearnerParams(), BehaviourParams()
    for seed in (4, 9, 11):
        result, _ = run_headless(resolve(PAPER.model_copy(update={"seed": seed})),
                                 KnowledgeBase.fresh(params), params, "hybrid", seed)
        assert result.success and result.final_distance is not None
        assert result.final_distance <= b.goal_fraction * PAPER.goal.tolerance


def test_a_round_the_learner_leaves_to_the_leader_is_the_leaders_plan(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """An Advice without assignments (decide.yields): the leader plans that round at once,
    as the coordinator does, instead of counting it as a failed one."""
    from agents.system import headless

    real_decide = headless.decide  # type: ignore[attr-defined]

    def decide(state: TaskState, *args: object) -> Decision:
        d: Decision = real_decide(state, *args)  # type: ignore[arg-type]
        return dataclasses.replace(d, assignments=())

    monkeypatch.setattr(headless, "decide", decide)
    params = LearnerParams()
    result, kb = run_headless(resolve(PAPER.model_copy(update={"seed": 3})),
                              KnowledgeBase.fresh(params), params, "hybrid", 3)
    assert result.success and set(result.choices) == {"leader"}
    assert kb.wall_margin == 0.0  # nothing was refused: the margin has nothing to learn


def test_training_accumulates_across_episodes_and_sessions(tmp_path: Path) -> None:
    kb_path = tmp_path / "kb.json"
    first = train(TrainPlan(PAPER, 2, kb_path, tmp_path / "out", holdout=0))
    assert [p["episode"] for p in first["curve"]] == [1, 2]
    kb1 = knowledge.load(kb_path, LearnerParams())
    assert kb1.episodes == 2 and kb1.rounds > 0
    # The same file again, on later seeds: it goes on from where it was.
    train(TrainPlan(PAPER, 1, kb_path, tmp_path / "out", first_seed=3, holdout=1))
    kb2 = knowledge.load(kb_path, LearnerParams())
    assert kb2.episodes == 3 and kb2.rounds > kb1.rounds
    curve = json.loads((tmp_path / "out" / "curve.json").read_text())
    assert {"rounds", "time_to_goal", "reward_per_round", "q_coverage"} <= set(curve["curve"][0])
    assert curve["holdout"]["trained"]["episodes"] == 1
    assert (tmp_path / "out" / "curve.png").stat().st_size > 0


def test_headless_rounds_fail_as_the_leaders_do(monkeypatch: pytest.MonkeyPatch) -> None:
    """Two failed assemblies: the second request names the contact nobody got to, the third
    round is the leader's own plan away from both, and a push that moves the box forgets them."""
    from agents.system import headless

    real_assemble, real_decide = headless._assemble, headless.decide  # type: ignore[attr-defined]
    missed: list[float] = []
    requests: list[tuple[float, ...]] = []
    sources: list[str] = []

    def assemble(team: object, pushes: list[m.Assignment]) -> list[float]:
        if len(missed) < 2:  # the first two rounds: one robot never gets there
            missed.append(pushes[0].beta)
            return [pushes[0].beta]
        sources.append("pushed")
        return list(real_assemble(team, pushes))  # type: ignore[arg-type]

    def decide(state: TaskState, *args: object) -> object:
        requests.append(state.unreached)
        return real_decide(state, *args)  # type: ignore[arg-type]

    def own_plan(team: object, avoid: list[float]) -> list[m.Assignment]:
        sources.append(f"leader avoiding {sorted(avoid)}")
        return real_own_plan(team, avoid)  # type: ignore[arg-type]

    real_own_plan = headless._own_plan
    monkeypatch.setattr(headless, "_assemble", assemble)
    monkeypatch.setattr(headless, "decide", decide)
    monkeypatch.setattr(headless, "_own_plan", own_plan)
    params = LearnerParams()
    result, _ = run_headless(resolve(PAPER.model_copy(update={"seed": 3})),
                             KnowledgeBase.fresh(params), params, "hybrid", 3)
    assert result.success
    assert requests[:2] == [(), (missed[0],)]
    assert sources[0] == f"leader avoiding {sorted(missed)}"  # after fallback_after_failures
    assert sources[1] == "pushed"
    assert requests[2] == ()  # that push moved the box: the ways to its faces may be open


def test_training_tries_rl_actions_that_a_real_run_would_not_draw_yet(tmp_path: Path) -> None:
    # A fresh base has no visits: in a real run (the defaults) the GA's proposal is executed
    # every round; training draws between the two, so the Q-learner's own actions are tried.
    report = train(TrainPlan(PAPER, 3, tmp_path / "kb.json", tmp_path / "out", holdout=0))
    assert sum(p["choices"].get("rl", 0) for p in report["curve"]) > 0
    params = LearnerParams()
    for seed in (1, 2, 3):
        result, _ = run_headless(resolve(PAPER.model_copy(update={"seed": seed})),
                                 KnowledgeBase.fresh(params), params, "hybrid", seed)
        assert result.choices.get("rl", 0) == 0
