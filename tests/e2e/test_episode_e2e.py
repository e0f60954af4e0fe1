"""The whole system, as a user runs it: ``boxpush run`` over a real router, then its MCAP log.

The log must show the paper's protocol: per round a ``Command`` from the current leader, a
``Ready`` from every robot it assigned, then ``Begin``, in that order of log time; exactly one
leader per term; the episode ends with ``Done`` and the box at the goal.
"""

from __future__ import annotations

import json
import math
import statistics
import subprocess
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader

from protocol.bus.transport import free_loopback_endpoint

ROOT = Path(__file__).resolve().parents[2]


def run_episode(tmp_path: Path, scenario: str, seed: int, *extra: str
                ) -> tuple[dict[str, Any], Path]:
    out = tmp_path / f"{scenario}-{seed}.mcap"
    cmd = [sys.executable, "-m", "agents.cli", "run", scenario, "--seed", str(seed), "--json",
           "--speed", "max", "--listen", free_loopback_endpoint(),
           "--run", f"e2e-{scenario}-{seed}", "--out", str(out), *extra]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert proc.stdout, f"no summary; stderr:\n{proc.stderr[-3000:]}"
    summary: dict[str, Any] = json.loads(proc.stdout)
    assert proc.returncode == 0, f"exit {proc.returncode}: {summary}\n{proc.stderr[-3000:]}"
    return summary, out


def messages(path: Path, *schemas: str) -> list[tuple[int, str, dict[str, Any]]]:
    """(log time, schema name, decoded JSON) of every message of the given schemas."""
    out = []
    with open(path, "rb") as f:
        for schema, _channel, message in make_reader(f).iter_messages(log_time_order=True):
            if schema is not None and schema.name in schemas:
                out.append((message.log_time, schema.name, json.loads(message.data)))
    return out


def check_protocol(path: Path) -> int:
    """Assert the round protocol in the log; the number of rounds that began."""
    log = messages(path, "Leader", "Command", "Ready", "Begin", "Done")
    leaders: dict[int, set[str]] = defaultdict(set)
    for _, name, msg in log:
        if name == "Leader":
            leaders[msg["term"]].add(msg["leader"])
    assert leaders, "no Leader in the log"
    for term, who in leaders.items():
        assert len(who) == 1, f"term {term} has several leaders: {who}"
    commands: dict[tuple[int, int], tuple[int, dict[str, Any]]] = {}
    ready: dict[tuple[int, int], dict[str, int]] = defaultdict(dict)
    begun = 0
    for t, name, msg in log:
        key = (msg.get("term", 0), msg.get("round", 0))
        if name == "Command":
            leader = next(iter(leaders[msg["term"]]))
            assert msg["header"]["sender"] == leader, f"Command {key} not from the leader"
            commands.setdefault(key, (t, msg))
        elif name == "Ready":
            ready[key].setdefault(msg["robot"], t)
        elif name == "Begin":
            assert key in commands, f"Begin {key} without a Command"
            t_cmd, cmd = commands[key]
            assert t_cmd < t
            for a in cmd["assignments"]:
                assert a["robot"] in ready[key], f"Begin {key} before Ready of {a['robot']}"
                assert t_cmd <= ready[key][a["robot"]] < t
            begun += 1
    assert any(name == "Done" for _, name, _ in log), "no Done in the log"
    return begun


def vision_errors(path: Path) -> tuple[float, float, float]:
    """Mean box position error, mean box heading error (deg, mod 180) and mean robot position
    error of every ``WorldState`` against the ``GroundTruth`` of the same sim time."""
    truth = {round(msg["header"]["sim_time"], 6): msg
             for _, _, msg in messages(path, "GroundTruth")}
    box_err, turn_err, robot_err = [], [], []
    for _, _, est in messages(path, "WorldState"):
        true = truth.get(round(est["header"]["sim_time"], 6))
        if true is None or est["stale"] or est["box"] is None:
            continue
        b, tb = est["box"], true["box"]
        box_err.append(math.hypot(b["x"] - tb["x"], b["y"] - tb["y"]))
        turn = (b["theta"] - tb["theta"] + math.pi / 2) % math.pi - math.pi / 2
        turn_err.append(abs(math.degrees(turn)))
        where = {r["id"]: r for r in true["robots"]}
        robot_err += [math.hypot(r["x"] - where[r["id"]]["x"], r["y"] - where[r["id"]]["y"])
                      for r in est["robots"]]
    assert len(box_err) > 100, "too few WorldStates matched to ground truth"
    return (statistics.fmean(box_err), statistics.fmean(turn_err), statistics.fmean(robot_err))


@pytest.mark.parametrize("scenario, seed", [("paper", 1), ("goal-change", 2)])
def test_episode_reaches_goal_and_log_shows_protocol(tmp_path: Path, scenario: str,
                                                     seed: int) -> None:
    summary, out = run_episode(tmp_path, scenario, seed)
    assert summary["success"], summary
    assert summary["run"] == f"e2e-{scenario}-{seed}" and summary["endpoint"].startswith("tcp/")
    # Every round that began passed the checks; a round can end before its Begin (re-planned on
    # Blocked or a timeout), so at least one but at most all of the summary's rounds began.
    begun = check_protocol(out)
    assert 0 < begun <= summary["rounds"], (begun, summary["rounds"])
    truth = messages(out, "GroundTruth")
    assert truth[-1][2]["complete"], "ground truth does not agree that the box is at the goal"
    box, turn, robots = vision_errors(out)
    assert box <= 1.0 and turn <= 2.0 and robots <= 1.5, (box, turn, robots)


def test_six_robots_reach_the_goal_with_the_protocol_intact(tmp_path: Path) -> None:
    summary, out = run_episode(tmp_path, "swarm-6", 1)
    assert summary["success"], summary
    begun = check_protocol(out)
    assert 0 < begun <= summary["rounds"], (begun, summary["rounds"])
    team = {f"robot-{i}" for i in range(1, 7)}
    assigned = {a["robot"] for _, _, cmd in messages(out, "Command") for a in cmd["assignments"]}
    assert assigned == team, assigned  # all six took part, not just the paper's three
    truth = messages(out, "GroundTruth")
    assert {r["id"] for r in truth[-1][2]["robots"]} == team
    assert truth[-1][2]["complete"], "ground truth does not agree that the box is at the goal"


def test_a_box_in_a_corner_gets_the_learners_strategy_and_reaches_the_goal(
        tmp_path: Path) -> None:
    # Two faces against the walls: the GA used to park the robots it had no use for there, the
    # leader refused every such Advice, and its own plan rocked the box in a cycle.
    summary, out = run_episode(tmp_path, "corner", 1, "--strategy", "ga")
    assert summary["success"], summary
    begun = check_protocol(out)
    assert 0 < begun <= summary["rounds"], (begun, summary["rounds"])
    first = min((msg for _, _, msg in messages(out, "Command")), key=lambda m: m["round"])
    assert first["source"] == "ga", first  # the learner's advice was taken, not refused
    assert 0 < len(first["assignments"]) <= 3
