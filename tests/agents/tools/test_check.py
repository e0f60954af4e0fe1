"""``boxpush check``: each invariant catches its violation; a clean split log passes as one."""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from agents.tools.check import check_log
from protocol import messages as m
from protocol import topics as t
from protocol.codec import encode
from protocol.log import TrafficWriter
from tests.support import ROOT

RUN = "checked"
BOX, GOAL = m.Pose(x=100.0, y=100.0), m.GoalPose(x=300.0, y=300.0)
TEAM = ("robot-1", "robot-2")


class Log:
    """A script of one run's traffic, written as a (split) MCAP log."""

    def __init__(self) -> None:
        self.parts: list[list[tuple[str, bytes]]] = [[]]
        self.seq = 0

    def say(self, topic: t.Topic[Any], msg: m.Message, sender: str, sim: float,
            id: str | None = None) -> None:
        self.seq += 1
        header = m.Header(sender=sender, seq=self.seq, sim_time=sim, wall_time=1.7e9 + sim)
        key = topic.key(RUN, id) if topic.per_agent else topic.key(RUN)
        self.parts[-1].append((key, encode(msg.model_copy(update={"header": header}))))

    def split(self) -> None:
        """The recorder restarts: what follows goes into the next part."""
        self.parts.append([])

    def write(self, first: Path) -> Path:
        for index, samples in enumerate(self.parts):
            path = first if index == 0 else first.with_name(f"{first.stem}.{index}.mcap")
            writer = TrafficWriter(path, RUN)
            for n, (key, payload) in enumerate(samples):
                writer.write(key, payload, log_time=(index * 10_000 + n) * 1_000_000)
            writer.finish()
        return first


def truth(log: Log, sim: float, box: m.Pose, complete: bool = False) -> None:
    log.say(t.GROUND_TRUTH, m.GroundTruth(tick=int(sim * 10), box=box, robots=[], goal=GOAL,
                                          complete=complete), "world", sim)


def one_round(log: Log, term: int, round: int, sim: float, leader: str = "robot-1",
              ready: tuple[str, ...] = TEAM, experience: bool = True) -> None:
    assignments = [m.Assignment(robot=r, theta=0.0, beta=0.2 * i) for i, r in enumerate(TEAM)]
    log.say(t.COMMAND, m.Command(term=term, round=round, assignments=assignments), leader, sim)
    for robot in ready:
        log.say(t.READY, m.Ready(term=term, round=round, robot=robot), robot, sim + 0.5)
    log.say(t.BEGIN, m.Begin(term=term, round=round, duration=1.0), leader, sim + 1.0)
    for robot in TEAM:
        log.say(t.PUSH, m.Push(robot=robot, tick=1, beta=0.0, theta=0.0, force=1.0), robot,
                sim + 1.5, id=robot)
    truth(log, sim + 2.0, BOX)
    if experience:
        log.say(t.EXPERIENCE, m.Experience(
            term=term, round=round, source="ga", state=0, assignments=assignments, reward=1.0,
            next_state=0, box_before=BOX, box_after=BOX, goal=GOAL), leader, sim + 2.5)


def finish(log: Log, sim: float, taken: list[str]) -> None:
    truth(log, sim, m.Pose(x=GOAL.x, y=GOAL.y), complete=True)
    log.say(t.DONE, m.Done(term=1, rounds=2, sim_time=sim), "robot-1", sim)
    log.say(t.KNOWLEDGE, m.KnowledgeSnapshot(
        phase="end", knowledge=json.dumps({"experiences": taken})), "learner", sim)


def clean() -> Log:
    log = Log()
    truth(log, 0.0, BOX)
    log.say(t.LEADER, m.Leader(term=1, leader="robot-1"), "robot-1", 0.5)
    one_round(log, 1, 1, 1.0)
    one_round(log, 1, 2, 5.0)
    finish(log, 9.0, ["1/1", "1/2"])
    return log


def test_a_clean_log_passes(tmp_path: Path) -> None:
    report = check_log(clean().write(tmp_path / "r.mcap"))
    assert report.ok, report.violation
    assert report.messages > 20


def _two_leaders(log: Log) -> None:
    one_round(log, 1, 3, 12.0, leader="robot-2", experience=False)


def _early_begin(log: Log) -> None:
    one_round(log, 1, 3, 12.0, ready=("robot-1",), experience=False)


def _stray_push(log: Log) -> None:
    log.say(t.PUSH, m.Push(robot="robot-2", tick=1, beta=0.0, theta=0.0, force=1.0),
            "robot-2", 30.0, id="robot-2")


def _lost_experience(log: Log) -> None:
    one_round(log, 1, 3, 12.0)  # its experience is not in the final snapshot written above


def _clock_back(log: Log) -> None:
    truth(log, 3.0, BOX)


@pytest.mark.parametrize(("spoil", "invariant", "why"), [
    (_two_leaders, "one leader per term", "robot-1 and by robot-2"),
    (_early_begin, "Begin after every Ready", "before the Ready of robot-2"),
    (_stray_push, "Push only in its round", "robot-2 pushed at 30.0 s"),
    (_lost_experience, "every Experience learned", "experience 1/3"),
    (_clock_back, "sim time forward", "went back from 9 s to 3 s"),
])
def test_each_invariant_catches_its_violation(tmp_path: Path, spoil: Callable[[Log], None],
                                              invariant: str, why: str) -> None:
    log = clean()
    spoil(log)
    report = check_log(log.write(tmp_path / "r.mcap"))
    assert report.violation is not None and report.violation.startswith(invariant), \
        report.violation
    assert why in report.violation


def _pushes(log: Log, robot: str, *times: float) -> None:
    for sim in times:
        log.say(t.PUSH, m.Push(robot=robot, tick=int(sim * 10), beta=0.0, theta=0.0, force=1.0),
                robot, sim, id=robot)


def late_begin(pushes: tuple[float, ...]) -> Log:
    """A third round whose Begin (12.0 s, 1 s push) reached robot-2 late: its pushes follow."""
    log = clean()
    assignments = [m.Assignment(robot=r, theta=0.0, beta=0.2 * i) for i, r in enumerate(TEAM)]
    log.say(t.COMMAND, m.Command(term=1, round=3, assignments=assignments), "robot-1", 11.0)
    for robot in TEAM:
        log.say(t.READY, m.Ready(term=1, round=3, robot=robot), robot, 11.5)
    log.say(t.BEGIN, m.Begin(term=1, round=3, duration=1.0), "robot-1", 12.0)
    _pushes(log, "robot-1", 12.1, 12.9)
    _pushes(log, "robot-2", *pushes)
    return log


def test_a_robot_that_heard_begin_late_pushes_its_duration_from_then(tmp_path: Path) -> None:
    """A robot pushes for the Begin's duration from when the Begin reached it (its clock): 0.8 s
    late, its last push at 13.7 s is past the Begin's 12.0 + 1.0 s, and still in its round."""
    report = check_log(late_begin((12.8, 13.2, 13.7)).write(tmp_path / "r.mcap"))
    assert report.ok, report.violation


@pytest.mark.parametrize(("pushes", "at"), [
    ((12.6, 13.2, 14.5), "14.5"),  # pushed on past its own duration
    ((14.5, 15.0), "14.5"),  # began further after the Begin than any Begin takes to arrive
])
def test_a_push_past_its_own_round_is_still_a_violation(tmp_path: Path,
                                                        pushes: tuple[float, ...],
                                                        at: str) -> None:
    report = check_log(late_begin(pushes).write(tmp_path / "r.mcap"))
    assert report.violation is not None
    assert report.violation.startswith("Push only in its round")
    assert f"robot-2 pushed at {at} s" in report.violation


def test_a_box_short_of_the_goal_is_a_violation_with_its_distance(tmp_path: Path) -> None:
    log = Log()
    truth(log, 0.0, BOX)
    one_round(log, 1, 1, 1.0, experience=False)
    report = check_log(log.write(tmp_path / "r.mcap"))
    assert report.violation is not None and "did not reach the goal" in report.violation
    assert "282.8 units away" in report.violation


def test_a_split_log_is_judged_as_one_and_its_gap_reported(tmp_path: Path) -> None:
    log = Log()
    truth(log, 0.0, BOX)
    log.say(t.LEADER, m.Leader(term=1, leader="robot-1"), "robot-1", 0.5)
    one_round(log, 1, 1, 1.0)
    log.split()  # the recorder was killed and restarted between the rounds
    one_round(log, 1, 2, 5.0)
    finish(log, 9.0, ["1/1", "1/2"])
    first = log.write(tmp_path / "r.mcap")
    report = check_log(first.with_name("r.1.mcap"))  # any part names the set
    assert report.ok, report.violation
    assert len(report.parts) == 2 and len(report.gaps_s) == 1 and report.gaps_s[0] > 0


def test_the_command_exits_1_with_the_violation_and_2_on_a_bad_file(tmp_path: Path) -> None:
    log = clean()
    _two_leaders(log)
    path = log.write(tmp_path / "r.mcap")
    cli = [sys.executable, "-m", "agents.cli", "check"]
    bad = subprocess.run([*cli, str(path)], cwd=ROOT, capture_output=True, text=True,
                         timeout=120)
    assert bad.returncode == 1 and "VIOLATION: one leader per term" in bad.stdout, bad.stdout
    missing = subprocess.run([*cli, str(tmp_path / "nope.mcap")], cwd=ROOT,
                             capture_output=True, text=True, timeout=120)
    assert missing.returncode == 2 and "nope.mcap" in missing.stderr
