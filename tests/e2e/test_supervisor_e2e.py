"""The supervisor over a real router: readiness by token, restart per policy, clean stop."""

from __future__ import annotations

import asyncio
import signal
from pathlib import Path

import pytest

from agents.system import episode
from agents.system.launch import AgentSpec, LaunchSpec, RestartPolicy
from agents.system.supervisor import AgentFailedToStart, Supervisor
from protocol.bus.transport import free_loopback_endpoint
from world.scenario import load_scenario, resolve
from world.scenarios import shipped_scenarios

EVENT_TIMEOUT_S = 60.0


def spec(*agents: AgentSpec) -> LaunchSpec:
    return LaunchSpec(run="suptest", endpoint=free_loopback_endpoint(), agents=agents)


def test_restart_on_failure_after_sigkill(tmp_path: Path) -> None:
    async def scenario() -> None:
        sup = Supervisor(spec(
            AgentSpec("idle", "a", restart=RestartPolicy("on-failure", max_restarts=2)),
            AgentSpec("idle", "b", restart=RestartPolicy("never")),
        ), tmp_path)
        try:
            await sup.start()
            assert sup.alive("a") and sup.alive("b")
            first_pid = sup.pid("a")
            assert sup.signal("a", signal.SIGKILL)
            async with asyncio.timeout(EVENT_TIMEOUT_S):
                await sup.until(lambda: sup.restarts("a") == 1 and sup.alive("a")
                                and sup.pid("a") not in (None, first_pid))
            kinds = [(e.agent, e.what) for e in sup.events]
            assert ("a", "token-lost") in kinds and ("a", "restarting") in kinds
            assert sup.restarts("b") == 0
        finally:
            await sup.stop()
        assert sup.exit_codes() == {"a": 0, "b": 0}

    asyncio.run(scenario())


def test_an_agent_frozen_by_a_fault_is_frozen_until_resumed(tmp_path: Path) -> None:
    """What the end of an episode waits for (a frozen recorder would miss the last words)."""
    async def scenario() -> None:
        sup = Supervisor(spec(AgentSpec("idle", "a", restart=RestartPolicy("never")),
                              AgentSpec("idle", "b", restart=RestartPolicy("never"))), tmp_path)
        try:
            await sup.start()
            assert sup.frozen() == []
            assert sup.signal("a", signal.SIGSTOP)
            assert sup.frozen() == ["a"]
            assert sup.signal("a", signal.SIGCONT)
            assert sup.frozen() == []
            assert sup.signal("b", signal.SIGSTOP) and sup.signal("b", signal.SIGKILL)
            assert sup.frozen() == []
        finally:
            await sup.stop()

    asyncio.run(scenario())


def test_never_policy_gives_up(tmp_path: Path) -> None:
    async def scenario() -> None:
        sup = Supervisor(spec(AgentSpec("idle", "a", restart=RestartPolicy("never"))), tmp_path)
        try:
            await sup.start()
            sup.signal("a", signal.SIGKILL)
            async with asyncio.timeout(EVENT_TIMEOUT_S):
                await sup.until(lambda: any(e.what == "gave-up" for e in sup.events))
            assert not sup.failed.is_set()  # never-restart agents may go; the run goes on
            assert sup.restarts("a") == 0
        finally:
            await sup.stop()

    asyncio.run(scenario())


def test_agent_that_cannot_start_is_reported(tmp_path: Path) -> None:
    async def scenario() -> None:
        sup = Supervisor(spec(AgentSpec("no-such-kind", "x")), tmp_path)
        try:
            with pytest.raises(AgentFailedToStart, match="agent x exited with code 2"):
                await sup.start()
        finally:
            await sup.stop()

    asyncio.run(scenario())


async def _refuse_to_spawn(child: object) -> None:
    raise OSError("no more processes (the test's spawn failure)")


def test_a_failing_watcher_fails_the_run_with_its_message(tmp_path: Path) -> None:
    async def scenario() -> None:
        sup = Supervisor(spec(
            AgentSpec("idle", "a", restart=RestartPolicy("on-failure", max_restarts=2)),
            AgentSpec("idle", "b"),
        ), tmp_path)
        try:
            await sup.start()
            # The restart of ``a`` is the watcher's spawn: make it fail, then make it happen.
            sup._spawn = _refuse_to_spawn  # type: ignore[method-assign]
            assert sup.signal("a", signal.SIGKILL)
            async with asyncio.timeout(EVENT_TIMEOUT_S):
                await sup.failed.wait()
            assert sup.failure == ("the supervisor stopped watching the agents: agent a could "
                                   "not be restarted: no more processes (the test's spawn "
                                   "failure)")
        finally:
            await sup.stop()
        assert sup.exit_codes()["b"] == 0  # the other watcher was cancelled; b stopped cleanly

    asyncio.run(scenario())


def test_a_failing_watcher_ends_the_episode_with_its_message(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Through ``run_episode``: the episode ends as failed, the summary says why, and every
    process is stopped (here a one-agent run stands in for the paper's system)."""
    created: list[Supervisor] = []
    built = asyncio.Event()

    class Recorded(Supervisor):
        def __init__(self, launch: LaunchSpec, log_dir: Path) -> None:
            super().__init__(launch, log_dir)
            created.append(self)
            built.set()

    one_agent = spec(AgentSpec("idle", "a"))
    monkeypatch.setattr(episode, "episode_spec", lambda *args, **kwargs: one_agent)
    monkeypatch.setattr(episode, "Supervisor", Recorded)

    async def scenario() -> tuple[int, dict[str, object]]:
        running = asyncio.create_task(episode.run_episode(options(tmp_path), asyncio.Event()))
        async with asyncio.timeout(EVENT_TIMEOUT_S):
            await built.wait()
            sup = created[0]
            await sup.until(lambda: sup.alive("a"))
            sup._spawn = _refuse_to_spawn  # type: ignore[method-assign]
            assert sup.signal("a", signal.SIGKILL)
            return await running

    code, summary = asyncio.run(scenario())
    assert code == 1 and summary["success"] is False
    assert summary["reason"] == ("the supervisor stopped watching the agents: agent a could not "
                                 "be restarted: no more processes (the test's spawn failure)")
    assert all(proc is None or proc.returncode is not None
               for proc in (c.process for c in created[0]._children.values()))


def test_an_agent_of_no_known_kind_ends_the_episode_with_exit_3(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    unknown = spec(AgentSpec("no-such-kind", "x"))
    monkeypatch.setattr(episode, "episode_spec", lambda *args, **kwargs: unknown)
    code, summary = asyncio.run(episode.run_episode(options(tmp_path), asyncio.Event()))
    assert code == 3
    assert str(summary["reason"]).startswith("agent x exited with code 2")


def options(tmp_path: Path) -> episode.EpisodeOptions:
    path = shipped_scenarios()["paper"]
    return episode.EpisodeOptions(
        scenario_path=path, resolved=resolve(load_scenario(path)), seed=1, speed="max",
        run="suptest", endpoint="unused", out=tmp_path / "episode.mcap", json_output=True)


def test_a_router_that_cannot_listen_is_named_with_its_reason_from_its_log(
        tmp_path: Path) -> None:
    # The router's stderr goes to DIR/router.log, not to a pipe nobody reads once it is up (a
    # router that logs would block on a full pipe and stop routing): the reason it could not
    # start is read back from there.
    from agents.system.supervisor import SupervisorError

    async def scenario() -> None:
        sup = Supervisor(LaunchSpec(run="suptest", endpoint="tcp/256.0.0.1:7447",
                                    agents=(AgentSpec("idle", "a"),)), tmp_path)
        try:
            with pytest.raises(SupervisorError, match=r"router could not start .*256\.0\.0\.1"):
                await sup.start()
        finally:
            await sup.stop()
        log = (tmp_path / "router.log").read_text()
        assert "256.0.0.1" in log

    asyncio.run(scenario())
