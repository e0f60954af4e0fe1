"""benchmarks.world stops with the name of a process that died instead of waiting on for it."""

from __future__ import annotations

import asyncio
import subprocess
import sys
from pathlib import Path
from unittest import mock

import pytest

from benchmarks.world import (
    PLACEMENTS,
    AgentDied,
    agent_args,
    start_agents,
    wait_while_alive,
)


def test_a_process_that_dies_is_named_with_its_exit_code() -> None:
    dead = subprocess.Popen([sys.executable, "-c", "import sys; sys.exit(3)"])
    alive = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(600)"])
    try:
        with pytest.raises(AgentDied, match=r"world \(exit 3\) exited while waiting for ticks"):
            asyncio.run(wait_while_alive(asyncio.Event(), {"world": dead, "robot-1": alive}, 600,
                                         "ticks"))
        assert alive.poll() is None  # only the dead one is named; nothing else is touched
    finally:
        alive.kill()
        alive.wait()
        dead.wait()


def test_waiting_ends_when_the_event_is_set() -> None:
    async def body() -> None:
        done = asyncio.Event()
        asyncio.get_running_loop().call_soon(done.set)
        await wait_while_alive(done, {}, 5, "ticks")  # a TimeoutError, not a hang, if it ignores it

    asyncio.run(body())


def test_nothing_dead_and_nothing_done_is_a_timeout_that_says_what_was_awaited() -> None:
    with pytest.raises(TimeoutError, match=r"no ticks within 0\.01 s"):
        asyncio.run(wait_while_alive(asyncio.Event(), {}, 0.01, "ticks"))


def test_every_process_of_a_placement_is_named_by_what_it_runs() -> None:
    robots = ["robot-1", "robot-2"]
    members = agent_args(Path("s.toml"), "tcp/127.0.0.1:1", robots)
    with mock.patch("benchmarks.world.spawn", side_effect=lambda args: args):
        named = {placement: list(start_agents(placement, members)) for placement in PLACEMENTS}
    assert named == {"process": ["world", "robot-1", "robot-2"],
                     "shared": ["world", "container of robot-1..robot-2"],
                     "one": ["container of world..robot-2"]}
