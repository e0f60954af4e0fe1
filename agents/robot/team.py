"""Who is on the team right now, seen from one robot: liveliness tokens and heartbeats.

Tokens catch crashes (a killed process's token vanishes), heartbeats catch hangs (a frozen
process keeps its token until the zenoh lease runs out but stops heartbeating). So a peer is
alive while its token is present (or was never seen: it may not have arrived yet) and its last
heartbeat, if any was heard, is recent. Everything here counts wall time: failure detection is
about processes, not about the simulation.
"""

from __future__ import annotations

from collections.abc import Callable

from protocol.liveness import silence_timeout
from protocol.messages import Heartbeat

__all__ = ["Team", "is_robot"]


def is_robot(agent: str) -> bool:
    """True for robot agent ids (``robot-1`` …)."""
    return agent.startswith("robot-")


class Team:
    """Liveness of the other agents, for failover and for the leader's team list."""

    def __init__(self, me: str, peer_timeout: float, clock: Callable[[], float]) -> None:
        """``peer_timeout``: the least silence that counts as hung; a peer that announces a
        longer heartbeat period gets :data:`~protocol.liveness.MISSED_BEATS` of them."""
        self.me = me
        self._floor = peer_timeout
        self._clock = clock
        self._tokens: dict[str, bool] = {}
        self._heard: dict[str, float] = {}
        self._timeouts: dict[str, float] = {}
        self._robots: set[str] = {me}

    def on_token(self, agent: str, alive: bool) -> None:
        """A liveliness token appeared or vanished."""
        self._tokens[agent] = alive
        if is_robot(agent):
            self._robots.add(agent)

    def on_heartbeat(self, msg: Heartbeat) -> None:
        """Any agent's heartbeat: it is alive now."""
        self._heard[msg.agent] = self._clock()
        self._timeouts[msg.agent] = silence_timeout(msg.period, self._floor)
        if msg.kind == "robot" or is_robot(msg.agent):
            self._robots.add(msg.agent)

    def heard_since(self, agent: str, since: float) -> bool:
        """True when a heartbeat of ``agent`` arrived after wall time ``since``."""
        return self._heard.get(agent, -1.0) > since

    def gone(self, agent: str) -> bool:
        """True when ``agent``'s token was seen and has vanished (it crashed or exited)."""
        return self._tokens.get(agent) is False

    def alive(self, agent: str) -> bool:
        """True unless ``agent``'s token vanished or its heartbeats stopped."""
        if agent == self.me:
            return True
        if self.gone(agent):
            return False
        heard = self._heard.get(agent)
        return heard is None or self._clock() - heard <= self._timeouts[agent]

    def known(self) -> list[str]:
        """Every agent ever heard of (this one included), alive or not, sorted by id."""
        return sorted({self.me, *self._tokens, *self._heard})

    def robots(self) -> list[str]:
        """The robots alive now (this one included), sorted by id."""
        return sorted(r for r in self._robots if self.alive(r))
