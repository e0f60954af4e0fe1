"""What a robot believes about the world, merged from its sources in order of trust.

The box: the robot's own sensor this tick is exact; otherwise the newest of the vision
estimate and the team's reports (``BoxFound``, ``Leader``). Until the box is *discovered* (seen
by this robot or reported by a team-mate) the vision estimate is ignored: the robots search
for the box (§V), so the global estimate only helps once the team knows where it is.
Obstacles are the union of what the robot sensed and what vision reported.
"""

from __future__ import annotations

from protocol.messages import GoalPose, Obstacle, Pose, Sense, SensedRobot, WorldState

#: A robot in sight that moved less than this since the previous tick stands still.
STILL = 0.5

__all__ = ["Beliefs"]


class Beliefs:
    """One robot's merged estimates; times are sim seconds, ``vision_wall`` wall seconds."""

    def __init__(self, wall_now: float = 0.0) -> None:
        """``wall_now``: the wall time at start (vision counts as heard then, so the leader
        gives it ``vision_timeout`` to report before relying on its own sensor)."""
        self.sim_time = 0.0
        self.sense: Sense | None = None
        self.discovered = False
        self.goal: GoalPose | None = None
        self.world: WorldState | None = None
        self.vision_wall = wall_now
        self._reported: tuple[Pose, float] | None = None
        self._obstacles: dict[tuple[float, float, float, float], Obstacle] = {}
        #: The robots in sight that stood still since the previous tick.
        self.still: tuple[SensedRobot, ...] = ()

    def on_sense(self, sense: Sense) -> None:
        """This tick's own sensing."""
        before = {r.id: (r.x, r.y) for r in self.sense.robots} if self.sense else {}
        self.still = tuple(r for r in sense.robots if r.id in before
                           and abs(before[r.id][0] - r.x) + abs(before[r.id][1] - r.y) < STILL)
        self.sense = sense
        self.sim_time = max(self.sim_time, sense.header.sim_time)
        for o in sense.obstacles:
            self._obstacles[(o.x, o.y, o.width, o.height)] = o
        if sense.box is not None:
            self.discovered = True
            self._report(sense.box, sense.header.sim_time)

    def on_world_state(self, ws: WorldState, wall: float) -> None:
        """A vision estimate (kept even when stale: it still names the goal and obstacles)."""
        self.world = ws
        if ws.box is not None and not ws.stale:
            self.vision_wall = wall  # when vision last knew where the box is
        self.sim_time = max(self.sim_time, ws.header.sim_time)
        for o in ws.obstacles:
            self._obstacles[(o.x, o.y, o.width, o.height)] = o
        if self.goal is None and ws.goal is not None:
            self.goal = ws.goal
        if self.discovered and ws.box is not None and not ws.stale:
            self._report(ws.box, ws.header.sim_time)

    def report_box(self, box: Pose | None, sim_time: float) -> None:
        """A team-mate's report of the box (BoxFound, Leader): the box is discovered."""
        if box is not None:
            self.discovered = True
            self._report(box, sim_time)

    def _report(self, box: Pose, sim_time: float) -> None:
        if self._reported is None or sim_time >= self._reported[1]:
            self._reported = (box, sim_time)

    @property
    def box(self) -> Pose | None:
        """The best box pose: own sensor this tick, else the newest report or estimate."""
        if self.sense is not None and self.sense.box is not None:
            return self.sense.box
        return self._reported[0] if self._reported and self.discovered else None

    @property
    def obstacles(self) -> tuple[Obstacle, ...]:
        """Every obstacle seen or reported so far."""
        return tuple(self._obstacles.values())
