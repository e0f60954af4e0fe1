"""benchmarks.tick gives up, naming who never answered, when an echo is gone (it resent the
unanswered tick forever)."""

from __future__ import annotations

import asyncio

import pytest

from agents.runtime.agent import loop_factory
from benchmarks import tick


def test_a_tick_nobody_answers_ends_the_measurement_naming_the_silent_robots(
        router_endpoint: str, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(tick, "MAX_RESENDS", 2)
    with asyncio.Runner(loop_factory=loop_factory()) as runner, \
            pytest.raises(tick.NoReplies, match=r"no reply from \['robot-1', 'robot-2'\]"):
        runner.run(tick.tick_bus(router_endpoint, ["robot-1", "robot-2"], 10))
