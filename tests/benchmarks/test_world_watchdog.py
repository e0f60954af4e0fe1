"""benchmarks.world stops with the name of a process that died instead of waiting on for it."""

from __future__ import annotations

import asyncio
import subprocess
import sys

import pytest

from benchmarks.world import AgentDied, process_names, watched


def test_a_process_that_dies_is_named_with_its_exit_code() -> None:
    dead = subprocess.Popen([sys.executable, "-c", "import sys; sys.exit(3)"])
    alive = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(600)"])
    try:
        with pytest.raises(AgentDied, match=r"world \(exit 3\) exited while waiting for ticks"):
            asyncio.run(watched(asyncio.Event(), {"world": dead, "robot-1": alive}, 600, "ticks"))
        assert alive.poll() is None  # only the dead one is named; nothing else is touched
    finally:
        alive.kill()
        alive.wait()
        dead.wait()


def test_waiting_ends_when_the_event_is_set() -> None:
    async def body() -> None:
        done = asyncio.Event()
        asyncio.get_running_loop().call_soon(done.set)
        await watched(done, {}, 600, "ticks")

    asyncio.run(body())


def test_every_process_of_a_placement_has_a_name() -> None:
    robots = ["robot-1", "robot-2"]
    assert process_names("process", robots) == ["world", "robot-1", "robot-2"]
    assert len(process_names("shared", robots)) == 2
    assert len(process_names("one", robots)) == 1
