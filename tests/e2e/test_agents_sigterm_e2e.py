"""Every agent of the paper's system, started for real over a router, exits 0 on SIGTERM, and
its liveliness token goes with it; SIGKILL also takes the token away. (Waits are guards against
a hang, never speed limits: the machine is shared.)"""

from __future__ import annotations

import asyncio
import signal
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import pytest

from agents.system.launch import RestartPolicy, episode_spec
from agents.system.supervisor import Supervisor
from protocol.bus.transport import free_loopback_endpoint
from world.scenarios import shipped_scenarios

EVENT_TIMEOUT_S = 60.0


def never_restart(tmp_path: Path) -> Supervisor:
    spec = episode_spec("sigterm", free_loopback_endpoint(), robots=3,
                        scenario=shipped_scenarios()["paper"], seed=3, speed="1",
                        out=tmp_path / "sigterm.mcap")
    agents = tuple(replace(a, restart=RestartPolicy("never")) for a in spec.agents)
    return Supervisor(replace(spec, agents=agents), tmp_path / "logs")


def exited(sup: Supervisor, agent: str) -> Callable[[], bool]:
    """A predicate for ``sup.until``: ``agent`` has exited."""
    return lambda: sup.exit_codes()[agent] is not None


def gone(sup: Supervisor, agent: str) -> Callable[[], bool]:
    """A predicate for ``sup.until``: ``agent``'s liveliness token is gone."""
    return lambda: not sup.alive(agent)


@pytest.mark.parametrize("how", ["SIGTERM", "SIGKILL"])
def test_each_agent_stops_and_its_token_goes(tmp_path: Path, how: str) -> None:
    async def body() -> None:
        sup = never_restart(tmp_path)
        try:
            await sup.start()
            for agent in sup.spec.agents:
                assert sup.alive(agent.id), f"{agent.id} has no token after start"
                sup.signal(agent.id, signal.Signals[how])
                if how == "SIGTERM":
                    async with asyncio.timeout(EVENT_TIMEOUT_S):
                        await sup.until(exited(sup, agent.id))
                    assert sup.exit_codes()[agent.id] == 0, f"{agent.id} exit code"
                async with asyncio.timeout(EVENT_TIMEOUT_S):
                    await sup.until(gone(sup, agent.id))
        finally:
            await sup.stop()
        if how == "SIGKILL":
            assert all(code == -9 for code in sup.exit_codes().values())

    asyncio.run(body())
