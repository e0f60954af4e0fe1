"""One realistic instance of every protocol model, shared by the protocol's tests."""

from __future__ import annotations

from protocol import messages as m

POSE = m.Pose(x=1.0, y=2.0, theta=0.5)
GOAL = m.GoalPose(x=10.0, y=380.0)
ASSIGN = [m.Assignment(robot="robot-1", theta=0.1, beta=0.25, force=3.0)]
HEADER = m.Header(sender="robot-1", seq=7, sim_time=1.5, wall_time=1.7e9)

#: One realistic instance of every model in MESSAGE_TYPES (a new model must add one here).
EXAMPLES: dict[str, m.Message] = {
    "Heartbeat": m.Heartbeat(agent="robot-1", kind="robot", info={"a": 1, "b": "x", "c": None}),
    "GroundTruth": m.GroundTruth(
        tick=3, box=POSE, robots=[m.RobotPose(id="robot-1", x=1, y=2)], goal=GOAL
    ),
    "CameraFrame": m.CameraFrame(frame=1, width=2, height=1, scale=0.5, data=b"\x00\xff" * 3),
    "Sense": m.Sense(
        robot="robot-1", tick=9, odometry=POSE, box=POSE,
        robots=[m.SensedRobot(id="robot-2", x=3, y=4)], walls={"north": 12.0},
        obstacles=[m.Obstacle(x=5, y=6, width=7, height=8)], touching_box=True,
    ),
    "Drive": m.Drive(robot="robot-1", tick=1, vx=0.5, vy=-0.5),
    "Push": m.Push(robot="robot-1", tick=1, beta=0.5, theta=3.0, force=2.0),
    "Goal": m.Goal(goal=m.GoalPose(x=340, y=60, theta=1.0), reason="scenario"),
    "WorldState": m.WorldState(frame=2, box=POSE, goal=GOAL, stale=True, age=0.2),
    "BoxFound": m.BoxFound(robot="robot-2", box=POSE, found_at=4.5),
    "Leader": m.Leader(term=2, leader="robot-2", box=POSE, found_at=4.5),
    "StrategyRequest": m.StrategyRequest(
        term=1, round=0, leader="robot-1", robots=["robot-1"], box=POSE, goal=GOAL,
        last_experience=0,
    ),
    "Advice": m.Advice(
        term=1, round=0, subgoal=GOAL, alpha=0.3, state=2,
        ga=m.Proposal(source="ga", assignments=ASSIGN, score=1.0, generations=50),
        rl=m.Proposal(source="rl", assignments=ASSIGN, action=4, visits=3),
        p_ga=0.4, p_rl=0.6, choice="rl", assignments=ASSIGN, arbitration={"q": 0.5},
    ),
    "Command": m.Command(term=1, round=2, assignments=ASSIGN, source="ga"),
    "Ready": m.Ready(term=1, round=2, robot="robot-3"),
    "Blocked": m.Blocked(term=1, round=2, robot="robot-3", reason="obstacle"),
    "Begin": m.Begin(term=1, round=2),
    "Experience": m.Experience(
        term=1, round=2, source="rl", state=1, action=0, assignments=ASSIGN, reward=-0.5,
        next_state=2, box_before=POSE, box_after=POSE, goal=GOAL, duration=2.0,
    ),
    "Done": m.Done(term=1, rounds=12, sim_time=80.0),
    "KnowledgeSnapshot": m.KnowledgeSnapshot(phase="start", knowledge='{"version": 1}',
                                             rounds=3),
    "AgentParams": m.AgentParams(agent="learner", kind="learner", seed=7,
                                 params={"ga.generations": "50"}),
}


def with_header(msg: m.Message) -> m.Message:
    """``msg`` with a non-default header, as the bus would send it."""
    return msg.model_copy(update={"header": HEADER})
