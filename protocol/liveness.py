"""How often an agent heartbeats, and how long a silence means it hung.

Every agent of a run hears every other's heartbeat, so with ``n`` agents beating at a fixed rate
each of them receives ``n`` beats per period and the network carries ``n²``: with 24 robots
(28 agents) a robot process spent more of its CPU on heartbeats than on its own control loop,
and a run with a process per robot went about 40% faster without them. So the period grows
with the team, as RTCP's report interval grows with the session's size (RFC 3550, 6.2): each
agent receives at most :data:`BEATS_PER_RECEIVER_HZ` heartbeats a second, whatever the team.
Teams of up to ten agents (six robots) keep the base 5 Hz.

The price is a slower *hang* detection in large teams (a crash is still seen at once: the
process's liveliness token vanishes with its socket). Each heartbeat says its own period, so a
receiver times a silence by what the sender promised, not by a guess: an agent counts as hung
after :data:`MISSED_BEATS` periods of silence, never sooner than the receiver's own floor.
"""

from __future__ import annotations

__all__ = ["BASE_PERIOD_S", "BEATS_PER_RECEIVER_HZ", "MAX_PERIOD_S", "MISSED_BEATS",
           "heartbeat_period", "silence_timeout"]

#: The heartbeat period of a small team (DESIGN: ~5 Hz).
BASE_PERIOD_S = 0.2
#: At most this many heartbeats a second reach each agent: ten agents at the base rate.
BEATS_PER_RECEIVER_HZ = 50.0
#: The longest period a heartbeat may announce (2,500 agents): a sender that claims more would
#: never be found hung, so the message is refused as invalid.
MAX_PERIOD_S = 60.0
#: Beats a sender may miss before it counts as hung (four: a loaded machine starves a loop for a
#: few hundred milliseconds now and then, and a false alarm costs a re-plan).
MISSED_BEATS = 4


def heartbeat_period(agents: int) -> float:
    """The wall seconds between heartbeats in a run of ``agents`` agents (all kinds)."""
    if agents < 1:
        raise ValueError(f"a run has at least one agent, not {agents}")
    return min(MAX_PERIOD_S, max(BASE_PERIOD_S, agents / BEATS_PER_RECEIVER_HZ))


def silence_timeout(period: float, floor: float) -> float:
    """Wall seconds of silence after which a sender that beats every ``period`` s has hung
    (``floor``: the receiver's own minimum, e.g. four beats at the base rate)."""
    return max(floor, MISSED_BEATS * period)
