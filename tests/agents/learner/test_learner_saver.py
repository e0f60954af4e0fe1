"""The knowledge base is saved off the learner's loop: the newest text wins, nothing is lost."""

from __future__ import annotations

import threading
from pathlib import Path

import pytest

from agents.learner import saver as saver_module
from agents.learner.saver import BackgroundSaver


def test_a_newer_save_replaces_one_not_yet_written_and_every_waiter_hears(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    started, release = threading.Event(), threading.Event()
    written: list[str] = []

    def slow_write(text: str, path: Path, durable: bool = True) -> None:
        if not written:  # the first write holds the thread until the test has queued more
            started.set()
            assert release.wait(30)
        written.append(text)
        path.write_text(text)

    monkeypatch.setattr(saver_module, "write_atomic", slow_write)
    saver, heard = BackgroundSaver(), []
    path = tmp_path / "kb.json"
    saver.save("first", path, lambda: heard.append("first"))
    assert started.wait(30)
    saver.save("second", path, lambda: heard.append("second"))
    saver.save("third", path, lambda: heard.append("third"))
    release.set()
    saver.close()
    assert written == ["first", "third"]  # "second" was never the newest when written
    assert heard == ["first", "second", "third"]
    assert path.read_text() == "third"


def test_a_failed_write_is_counted_and_the_next_save_writes(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[str] = []
    failing = threading.Event()

    def flaky_write(text: str, path: Path, durable: bool = True) -> None:
        calls.append(text)
        if len(calls) == 1:
            failing.set()
            raise OSError("disk full")
        path.write_text(text)

    monkeypatch.setattr(saver_module, "write_atomic", flaky_write)
    saver, heard = BackgroundSaver(), threading.Event()
    path = tmp_path / "kb.json"
    saver.save("lost", path, heard.set)
    assert failing.wait(30)
    saver.save("kept", path, heard.set)
    saver.close()
    assert saver.failures == 1 and calls == ["lost", "kept"]
    assert heard.is_set() and path.read_text() == "kept"


def test_close_writes_what_is_due_and_a_later_save_at_once(tmp_path: Path) -> None:
    saver = BackgroundSaver()
    path = tmp_path / "deep" / "kb.json"
    saver.save('{"rounds": 3}', path)
    saver.close()
    assert path.read_text() == '{"rounds": 3}'
    heard: list[str] = []
    saver.save('{"rounds": 4}', path, lambda: heard.append("late"))  # during shutdown
    assert path.read_text() == '{"rounds": 4}' and heard == ["late"]
