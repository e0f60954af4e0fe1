"""Shared fixtures for tests that run real processes (the helpers are in ``tests/support.py``).

* ``router_endpoint``: a real ``agents.router`` on a free loopback port, stopped afterwards;
* ``processes``: spawn agent processes that are SIGKILLed (as a group) at teardown whatever
  the test did;
* ``zenoh_session``: a raw zenoh client session to that router.

Add fixtures here that more than one test module needs; keep module-specific ones local.

Import path: test modules import helpers by their path from the repository root
(``from tests.support import ...``, ``tests.agents.robot.robot_harness``), as mypy resolves
them (``explicit_package_bases``), so the root must be on ``sys.path``. pytest also puts
``tests/`` there for this file; with only ``tests/`` there, ``tests/agents/learner`` would make
``agents.learner`` a namespace package and hide the real one (the editable install's finder
comes after ``sys.path``), so the repository root goes on the path too, as
``python -m pytest`` (the CI's command) does anyway: a real package beats a namespace portion.
"""

from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
import zenoh

_ROOT = str(Path(__file__).resolve().parents[1])
if _ROOT not in sys.path:
    sys.path.append(_ROOT)

from protocol.transport import free_loopback_endpoint  # noqa: E402
from tests.support import (  # noqa: E402 - only once the root is on sys.path
    Processes,
    kill_group,
    open_session,
    start_router,
    stop,
)


@pytest.fixture
def router_endpoint(tmp_path: Path) -> Iterator[str]:
    """The endpoint of a freshly started router (``tcp/127.0.0.1:<port>``)."""
    endpoint = free_loopback_endpoint()
    router = start_router(endpoint, tmp_path / "router.log")
    try:
        yield endpoint
    finally:
        try:
            stop(router)
        finally:
            kill_group(router)


@pytest.fixture
def processes(router_endpoint: str, tmp_path: Path) -> Iterator[Processes]:
    """Start agent processes against ``router_endpoint``; all are killed at teardown."""
    procs = Processes(router_endpoint, tmp_path)
    try:
        yield procs
    finally:
        procs.kill_all()


@pytest.fixture
def zenoh_session(router_endpoint: str) -> Iterator[zenoh.Session]:
    """A raw zenoh client session connected to ``router_endpoint``."""
    with open_session(router_endpoint) as session:
        yield session
