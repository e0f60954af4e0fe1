"""Several agents in one process, when a launch asks for it: ``python -m agents.runtime.container``.

One process per agent is the default and stays the unit of failure. A container is the other
placement (as ROS 2's component containers): one OS process, one asyncio loop, one zenoh session,
and in it several agents, each with its own :class:`~protocol.bus.bus.Bus` over a
:class:`~protocol.bus.shared.TransportView` of that session, its own heartbeat and its own
liveliness token. To everyone else they look like separate agents; a fault of the process is a
fault of all of them: SIGKILL the container and every token goes at once, which the supervisor
reports for each agent.

    python -m agents.runtime.container --member "robot --id robot-1 --run R --connect EP" \
                                       --member "robot --id robot-2 --run R --connect EP"

Each ``--member`` is the argument list of ``python -m agents.runtime.process`` for one agent (as
one shell-quoted string). Every member must join the zenoh network the same way (they share the
session): a container whose members disagree is refused with exit code 2, as is a bad member.

Exit codes: 0 when every member finished, or on SIGINT/SIGTERM; 1 as soon as one member fails
(the others are stopped first: the process is the unit of failure, and the supervisor restarts it
whole).
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import os
import shlex
import sys
from collections.abc import Sequence

from agents.runtime.agent import (
    Agent,
    live,
    loop_factory,
    open_transport,
    stop_on_signals,
)
from agents.runtime.lifetime import die_with_parent
from agents.runtime.process import build_parser, load_agent_class, options_from_args
from protocol.bus.local import LocalHub
from protocol.bus.shared import TransportView
from protocol.bus.transport import TransportConfig

__all__ = ["build_members", "main", "run_container"]

log = logging.getLogger(__name__)


def build_members(members: Sequence[str]) -> tuple[list[Agent], TransportConfig]:
    """The agents of a container from their ``--member`` strings, and their shared transport.

    ValueError names the member that is wrong (unknown kind, bad argument, duplicate id, a
    transport unlike the first member's).
    """
    if not members:
        raise ValueError("a container needs at least one --member")
    parser = build_parser()
    agents: list[Agent] = []
    config: TransportConfig | None = None
    for text in members:
        try:
            options = options_from_args(parser.parse_args(shlex.split(text)))
        except SystemExit:  # argparse has printed why
            raise ValueError(f"bad --member {text!r}") from None
        if any(a.id == options.id for a in agents):
            raise ValueError(f"two members of one container are called {options.id!r}")
        if config is not None and options.transport != config:
            raise ValueError(f"member {options.id!r} joins zenoh unlike {agents[0].id!r}; the "
                             f"members of a container share one session")
        config = options.transport
        agents.append(load_agent_class(options.kind)(options))
    assert config is not None
    return agents, config


async def _serve(agents: list[Agent], config: TransportConfig) -> int:
    """Every agent on this loop over one session; the exit code of the container."""
    main = asyncio.current_task()
    assert main is not None

    def stop() -> None:
        for agent in agents:
            agent.request_stop()
        main.cancel()

    signalled = stop_on_signals(stop)
    transport = None
    members: list[asyncio.Task[int]] = []
    try:
        transport = await open_transport(config)
        loop = asyncio.get_running_loop()
        hub = LocalHub()  # the members hear each other through it, not through zenoh's thread
        members = [asyncio.create_task(live(a, loop.create_future(), TransportView(transport, hub)),
                                       name=f"agent:{a.id}") for a in agents]
        return await _until_done_or_failed(members)
    except asyncio.CancelledError:
        if signalled():
            return 0
        raise
    finally:
        for task in members:
            task.cancel()
        # Every member's teardown runs (and its token goes) before the session closes.
        await asyncio.gather(*members, return_exceptions=True)
        if transport is not None:
            # (Each member flushed after its teardown; the session closes after the last.)
            transport.close()


async def _until_done_or_failed(members: list[asyncio.Task[int]]) -> int:
    """0 once every member finished; 1 as soon as one failed."""
    pending = set(members)
    while pending:
        done, pending = await asyncio.wait(pending, return_when=asyncio.FIRST_COMPLETED)
        for task in done:
            if task.result() != 0:
                log.error("%s failed: stopping the container", task.get_name())
                return 1
    return 0


def run_container(agents: list[Agent], config: TransportConfig) -> int:
    """Run ``agents`` in this process on a fresh event loop; the process exit code."""
    try:
        with asyncio.Runner(loop_factory=loop_factory()) as runner:
            return runner.run(_serve(agents, config))
    except KeyboardInterrupt:  # a second Ctrl-C while shutting down
        return 0


def main(argv: list[str] | None = None) -> int:
    """Parse, build and run a container of agents; the process exit code."""
    die_with_parent()
    p = argparse.ArgumentParser(prog="python -m agents.runtime.container",
                                description="Run several boxpush agents in one process.")
    p.add_argument("--member", action="append", default=[], metavar="AGENT-ARGS",
                   help="one agent's arguments, as for `boxpush agent` (repeatable)")
    p.add_argument("--log-level", default=os.environ.get("BOXPUSH_LOG", "WARNING"))
    args = p.parse_args(argv)
    logging.basicConfig(level=args.log_level.upper(),
                        format="%(asctime)s container %(levelname)s %(name)s %(message)s")
    try:
        agents, config = build_members(args.member)
    except (ValueError, OSError) as exc:
        print(f"boxpush container: {exc}", file=sys.stderr)
        return 2
    return run_container(agents, config)


if __name__ == "__main__":
    sys.exit(main())
