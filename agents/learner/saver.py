"""Saving the knowledge base off the learner's loop: one worker thread, the newest text per file.

``knowledge.save`` is atomic and durable: a temporary file, fsynced, renamed over the old one,
the directory fsynced. Those two fsyncs took ~5 ms on an idle disk and more while the recorder
wrote the MCAP beside it, and the learner made them after every experience, just before it
answered the request that follows that experience (the leader sends the two back to back):
every round's advice waited for the disk while the world, at ``--speed max``, ran on.

:class:`BackgroundSaver` takes the text (serialised on the loop, so what is saved is the base as
it was learned) and writes it with ``knowledge.write_atomic`` on its thread. A newer text for the
same file replaces one not yet written: the file skips straight to the newest base, never to an
older one. Nothing is lost when the learner dies before a write: the file then lacks that
experience's id too, and the leader resends every experience of its term to a learner that comes
back, which takes it in once (``agent.py``). ``close`` waits for the last write (teardown).
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path

from agents.learner.knowledge import write_atomic

__all__ = ["BackgroundSaver"]

log = logging.getLogger(__name__)


class BackgroundSaver:
    """Atomic, durable file writes on one worker thread; the newest text of each file wins.

    A save's ``then`` runs on the worker thread once a write at least as new as it is complete
    (the learner hops back to its loop from there); a failed write is logged and counted in
    ``failures`` (the callbacks waiting on it are not run), and the next save of that file tries
    again.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        #: path → (newest text not yet written, what to run once it is)
        self._due: dict[Path, tuple[str, list[Callable[[], None]]]] = {}
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="knowledge-save")
        self._closed = False
        self.failures = 0

    def save(self, text: str, path: Path, then: Callable[[], None] | None = None) -> None:
        """Write ``text`` to ``path`` soon (after any write already under way); once closed,
        at once on the caller's thread (an experience heard during shutdown is kept too)."""
        with self._lock:
            closed = self._closed
            if not closed:
                queued = path in self._due
                waiting = self._due[path][1] if queued else []
                self._due[path] = (text, waiting if then is None else [*waiting, then])
                if not queued:
                    self._pool.submit(self._write, path).add_done_callback(self._report)
        if closed:
            write_atomic(text, path)
            if then is not None:
                then()

    def _write(self, path: Path) -> None:
        with self._lock:
            text, then = self._due.pop(path)
        write_atomic(text, path)
        for done in then:
            done()

    def _report(self, done: Future[None]) -> None:
        error = done.exception()
        if error is not None:
            self.failures += 1
            log.error("could not save the knowledge base: %s", error)

    def close(self) -> None:
        """Write what is due and stop the thread (idempotent); later saves write at once."""
        with self._lock:
            self._closed = True
        self._pool.shutdown(wait=True)
