"""The ``boxpush replay`` command's work: a transport, the live-run check, play or replace.

Without ``--connect`` the replay opens its own zenoh router on a free loopback port (printed),
which is what ``--replace`` needs (the replaced agent connects to it) and lets a viewer connect.
With ``--connect EP`` it joins that router as a client. Either way it refuses to play onto a run
name whose agents are alive right now (liveliness tokens under ``boxpush/NEW/alive/``): replayed
traffic must never mix with a live run. Exit codes: 0 played (replace: every output matched),
1 replace found a divergence, 2 bad input (file, arguments, a live run name).
"""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

from agents.tools.diff import DEFAULT_IGNORE
from agents.tools.keys import open_keys
from agents.tools.recorded import RecordedLog
from agents.tools.replace import ReplaceOptions, Target, replace_agent
from agents.tools.replay import Player, ReplayOptions, live_agents
from protocol.bus.transport import TransportConfig, ZenohTransport, free_loopback_endpoint
from protocol.topics import validate_run_name

__all__ = ["LINGER_S", "PlaybackRequest", "run_playback"]

#: Seconds the replay's session stays open after its last message (ZenohTransport.close).
LINGER_S = 1.0


class PlaybackError(ValueError):
    """Bad input for a replay: the message says which and why (exit code 2)."""


@dataclass(frozen=True)
class PlaybackRequest:
    """Everything ``boxpush replay`` was asked."""

    file: Path
    options: ReplayOptions
    connect: tuple[str, ...] = ()
    replace: str | None = None
    params: dict[str, str] = field(default_factory=dict)
    ignore: tuple[str, ...] | None = None
    tolerance: float = 0.0
    as_json: bool = False


def _status_writer(stream: TextIO) -> Callable[[str, bool], None]:
    tty = stream.isatty()
    last = [0]

    def show(line: str, final: bool) -> None:
        if tty:
            stream.write("\r" + line + ("\n" if final else ""))
        elif final or last[0] % 20 == 0:  # a log file gets a line now and then, not 4 a second
            stream.write(line + "\n")
        last[0] += 1
        stream.flush()

    return show


def _transport(connect: tuple[str, ...]) -> tuple[ZenohTransport, str]:
    if connect:
        return ZenohTransport(TransportConfig(connect=connect)), connect[0]
    endpoint = free_loopback_endpoint()
    config = TransportConfig(mode="router", connect=(), listen=(endpoint,))
    return ZenohTransport(config), endpoint


def run_playback(request: PlaybackRequest, out: TextIO = sys.stdout,
                 err: TextIO = sys.stderr) -> int:
    """Do the replay; the exit code. Raises :class:`PlaybackError` for bad input."""
    log = RecordedLog(request.file)
    recorded = log.run_name()
    target_run = request.options.run or (f"{recorded}-replay-{os.getpid()}" if request.replace
                                         else recorded)
    validate_run_name(target_run)
    target = Target.parse(request.replace) if request.replace else None
    transport, endpoint = _transport(request.connect)
    try:
        live = live_agents(transport, target_run)
        if live:
            raise PlaybackError(f"run {target_run!r} is live right now (agents: "
                                f"{', '.join(live)}): replay under another name with --run NEW")
        err.write(f"replay {request.file} as run {target_run} on {endpoint}\n")
        status = _status_writer(err)
        if target is not None:
            return _replace(log, transport, request, target, target_run, endpoint, status, out)
        return _play(log, transport, request, target_run, status, out)
    finally:
        # Linger: what was published last must reach the subscribers (transport.close).
        transport.close(linger_s=LINGER_S)


def _play(log: RecordedLog, transport: ZenohTransport, request: PlaybackRequest, run: str,
          status: Callable[[str, bool], None], out: TextIO) -> int:
    options = ReplayOptions(**{**request.options.__dict__, "run": run})
    keys = open_keys()
    if keys is not None:
        keys.__enter__()
    try:
        stats = Player(log, transport, options, status=status, keys=keys).play()
    finally:
        if keys is not None:
            keys.close()
    for warning in stats.warnings:
        sys.stderr.write(f"warning: {warning}\n")
    if request.as_json:
        out.write(json.dumps(stats.to_dict(), indent=2) + "\n")
    return 0


def _replace(log: RecordedLog, transport: ZenohTransport, request: PlaybackRequest,
             target: Target, run: str, endpoint: str, status: Callable[[str, bool], None],
             out: TextIO) -> int:
    options = ReplaceOptions(target=target, run=run, endpoint=endpoint, params=request.params,
                             rate=request.options.rate, tolerance=request.tolerance,
                             ignore=request.ignore if request.ignore is not None
                             else DEFAULT_IGNORE)
    report = replace_agent(log, transport, options, status=status)
    report.notes += [f"warning: {t.describe()}" for t in log.truncated]
    out.write((json.dumps(report.to_dict(), indent=2) if request.as_json else report.render())
              + "\n")
    return 0 if report.all_matched else 1
