"""A placeholder agent that only heartbeats: stands in for a kind that is not built yet."""

from __future__ import annotations

from agents.runtime import Agent


class IdleAgent(Agent):
    """Joins the run, declares its token and heartbeats until told to stop."""

    kind = "idle"
