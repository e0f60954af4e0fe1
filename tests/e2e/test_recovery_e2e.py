"""Faults mid-transport, on real processes: SIGKILL, or SIGSTOP and SIGCONT 3 s later, of the
leader, a follower, the learner and the vision agent when a round is commanded. Each time the
box reaches the goal and ``boxpush check`` passes on the log. A frozen leader that comes back
never commands in its old term. A recorder killed mid-run leaves a split log: everything up to
its last flush, the restart as the only gap, and everything after; ``inspect`` reports the gap.

One seed per case here (the suite runs on a small shared machine); ``boxpush chaos`` runs the
same faults over many seeds (docs/chaos.md)."""

from __future__ import annotations

import asyncio
from pathlib import Path
from typing import Any

import pytest

from agents.recorder.agent import FLUSH_PERIOD_S
from agents.system.episode import EpisodeOptions, run_episode
from agents.system.faults import FaultKind, FaultPlan
from agents.tools.check import check_log
from agents.tools.inspection import inspect_file, render_text
from protocol import messages as m
from protocol.bus.transport import free_loopback_endpoint
from protocol.log.reader import iter_messages
from protocol.log.sets import LogSet
from world.scenario import load_scenario, resolve
from world.scenarios import find_scenario

SCENARIO = find_scenario("paper")


def episode(tmp_path: Path, seed: int, plan: FaultPlan,
            speed: str = "max") -> tuple[int, dict[str, Any], Path]:
    resolved = resolve(load_scenario(SCENARIO).model_copy(update={"seed": seed}))
    out = tmp_path / "run.mcap"
    options = EpisodeOptions(
        scenario_path=SCENARIO, resolved=resolved, seed=seed, speed=speed,
        run=f"recovery-{seed}", endpoint=free_loopback_endpoint(), out=out, json_output=True,
        plans=(plan,))
    code, summary = asyncio.run(run_episode(options, asyncio.Event()))
    return code, summary, out


def delivered(code: int, summary: dict[str, Any], out: Path) -> dict[str, Any]:
    """Assert the box arrived, the fault struck, and the log proves the invariants."""
    strike = summary["strikes"][0]
    assert strike["applied"], strike
    assert code == 0 and summary["success"], (summary["reason"], strike)
    report = check_log(out)
    assert report.ok, report.violation
    return dict(strike)


@pytest.mark.parametrize(("agent", "fault", "seed"), [
    ("leader", "kill", 1), ("leader", "stop", 2), ("follower", "kill", 3),
    ("follower", "stop", 4),
    ("learner", "kill", 5), ("learner", "stop", 6),
    ("vision", "kill", 7), ("vision", "stop", 8),
])
def test_the_box_arrives_after_a_fault_mid_transport(tmp_path: Path, agent: str,
                                                     fault: FaultKind, seed: int) -> None:
    strike = delivered(*episode(tmp_path, seed, FaultPlan(fault, agent, at_round=3, seed=seed)))
    assert strike["detection_s"] is not None and strike["recovery_s"] is not None, strike


def test_a_frozen_leader_never_commands_in_its_old_term(tmp_path: Path) -> None:
    code, summary, out = episode(tmp_path, 9, FaultPlan("stop", "leader", at_round=2, seed=9))
    strike = delivered(code, summary, out)
    old, frozen, resumed = strike["target"], strike["wall_time"], strike["resumed_at"]
    assert resumed is not None, strike
    said: list[m.Command | m.Begin | m.Done | m.Leader] = []
    for logged in LogSet(out).messages():
        if logged.schema_name in ("Command", "Begin", "Done", "Leader"):
            msg = logged.decode()
            assert isinstance(msg, m.Command | m.Begin | m.Done | m.Leader)
            said.append(msg)
    old_term = max(x.term for x in said if x.header.sender == old
                   and x.header.wall_time < frozen)
    successors = {x.header.sender for x in said if x.term > old_term}
    assert successors - {old}, f"no other robot led a term after {old_term}: {successors}"
    late = [(type(x).__name__, x.term) for x in said if x.header.sender == old
            and x.term == old_term and x.header.wall_time >= resumed]
    assert not late, f"{old} spoke in its old term {old_term} after SIGCONT: {late}"


def test_a_recorder_killed_mid_run_leaves_a_split_log_with_one_gap(tmp_path: Path) -> None:
    # What happens while the recorder is down is not in the log, so its restart must end before
    # the episode does. At --speed max a paper episode lasts about 2 s of wall time, and a
    # restart (a new process: imports, a session, subscriptions) takes about 1 s on an idle
    # machine; in one full run on a loaded one the log held the world's truths after the goal
    # but not the leader's Done, which came while the recorder was still coming back. At 4x real
    # time about 5 s are left after round 2.
    code, summary, out = episode(tmp_path, 10, FaultPlan("kill", "recorder", at_round=2),
                                 speed="4")
    strike = delivered(code, summary, out)
    logs = LogSet(out)
    assert len(logs.parts) == 2, logs.parts
    first = [lm.log_time for lm in iter_messages(logs.parts[0], derived=True)]
    # The first part holds everything up to its last flush before the kill ...
    assert strike["wall_time"] - max(first) / 1e9 <= FLUSH_PERIOD_S, (strike, max(first))
    # ... the second everything after the restart, to the end of the run.
    names = {lm.schema_name for lm in iter_messages(logs.parts[1])}
    assert {"Done", "KnowledgeSnapshot", "GroundTruth"} <= names, names
    (gap,) = logs.gaps()
    report = inspect_file(out)
    assert report.gaps_s == (round(gap.seconds, 3),)
    assert "gaps" in render_text(report)
