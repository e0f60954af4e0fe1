"""The knowledge base: round trip, fresh on a missing file, loud on a bad one, atomic saves."""

from __future__ import annotations

import json
import logging
import os
import stat
from pathlib import Path

import numpy as np
import pytest

from agents.learner.decide import RoundReport, learn
from agents.learner.dynamics import PushResponse
from agents.learner.knowledge import (
    DIR_FSYNC_FAILURES,
    KnowledgeBase,
    KnowledgeError,
    load,
    save,
)
from agents.learner.params import LearnerParams, QParams

PARAMS = LearnerParams()


def trained() -> KnowledgeBase:
    kb = KnowledgeBase.fresh(PARAMS)
    obs = PushResponse((90.0, 10.0), -3.0, 1.0, (6.0, 1.0), -0.02, (60.0, 40.0))
    for i in range(5):
        kb = learn(kb, RoundReport(i, (i * 3) % 16, "ga" if i % 2 else "rl", 1.5 * i, i + 1,
                                  False, obs), PARAMS)
    return kb


def test_save_load_round_trip(tmp_path: Path) -> None:
    kb, path = trained(), tmp_path / "kb" / "learner.json"
    save(kb, path)
    back = load(path, PARAMS)
    assert back.to_dict() == kb.to_dict()
    assert np.array_equal(back.q, kb.q) and back.dynamics == kb.dynamics
    assert back.arbiter == kb.arbiter and back.rounds == 5
    assert [p.name for p in path.parent.iterdir()] == ["learner.json"]  # no temp files left


def test_missing_file_gives_a_fresh_base(tmp_path: Path) -> None:
    kb = load(tmp_path / "nope.json", PARAMS)
    assert kb.shape == (16, 16) and not kb.q.any() and kb.rounds == 0


@pytest.mark.parametrize(("content", "problem"), [
    ("{not json", "cannot read"),
    ('{"version": 2, "q": [[0', "cannot read"),  # truncated
    ("[1, 2]", "expected a JSON object"),
    ('{"version": 99}', "format version 99"),
    ('{"version": 2, "n_bins": 16}', "missing key"),
])
def test_corrupt_file_is_an_error_naming_the_file(tmp_path: Path, content: str,
                                                  problem: str) -> None:
    path = tmp_path / "learner.json"
    path.write_text(content)
    with pytest.raises(KnowledgeError, match=problem) as err:
        load(path)
    assert str(path) in str(err.value)


def test_nan_and_bad_shapes_are_errors(tmp_path: Path) -> None:
    path = tmp_path / "learner.json"
    data = trained().to_dict()
    data["q"][0][0] = float("nan")
    path.write_text(json.dumps(data))
    with pytest.raises(KnowledgeError, match="non-finite"):
        load(path)
    data = trained().to_dict()
    data["q"] = data["q"][:3]
    path.write_text(json.dumps(data))
    with pytest.raises(KnowledgeError, match="header says"):
        load(path)


def test_shape_mismatch_with_the_parameters_is_an_error(tmp_path: Path) -> None:
    path = tmp_path / "learner.json"
    save(trained(), path)
    with pytest.raises(KnowledgeError, match=r"16 bins x 16 actions .* want 12 x 16") as err:
        load(path, LearnerParams(q=QParams(n_bins=12)))
    assert str(path) in str(err.value)


def test_failed_save_leaves_the_old_file_and_no_partial_file(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "learner.json"
    save(KnowledgeBase.fresh(PARAMS), path)
    before = path.read_bytes()

    def crash(*_: object) -> None:
        raise OSError("disk on fire")

    monkeypatch.setattr(os, "replace", crash)
    with pytest.raises(OSError, match="disk on fire"):
        save(trained(), path)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["learner.json"]


def test_unserialisable_base_fails_before_touching_the_disk(tmp_path: Path) -> None:
    kb = trained()
    q = kb.q.copy()
    q[0, 0] = np.inf
    bad = KnowledgeBase(q, kb.visits.copy(), kb.dynamics, kb.arbiter, kb.rounds)
    with pytest.raises(ValueError):
        save(bad, tmp_path / "learner.json")
    assert list(tmp_path.iterdir()) == []


def test_a_refused_directory_fsync_is_counted_and_logged_once(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture) -> None:
    real_fsync = os.fsync

    def no_directory_fsync(fd: int) -> None:  # as on filesystems that refuse it
        if stat.S_ISDIR(os.fstat(fd).st_mode):
            raise OSError(22, "Invalid argument")
        real_fsync(fd)

    monkeypatch.setattr(os, "fsync", no_directory_fsync)
    kb, path = trained(), tmp_path / "learner.json"
    with caplog.at_level(logging.WARNING, logger="agents.learner.knowledge"):
        save(kb, path)
        save(kb, path)
    assert load(path, PARAMS).to_dict() == kb.to_dict()  # the saves themselves stand
    assert DIR_FSYNC_FAILURES[str(tmp_path)] == 2
    assert sum("cannot fsync" in r.getMessage() for r in caplog.records) == 1


def test_arrays_are_read_only() -> None:
    kb = KnowledgeBase.fresh(PARAMS)
    with pytest.raises(ValueError):
        kb.q[0, 0] = 1.0
