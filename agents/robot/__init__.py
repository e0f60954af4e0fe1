"""The robot agent: wander, find the box, elect a leader, navigate and push (§V).

Modules: :mod:`~agents.robot.agent` wires the bus; :mod:`~agents.robot.params` holds every
number; :mod:`~agents.robot.wander`, :mod:`~agents.robot.election`,
:mod:`~agents.robot.member` and :mod:`~agents.robot.leader` are the behaviours;
:mod:`~agents.robot.paths`, :mod:`~agents.robot.navigate` and :mod:`~agents.robot.motion` plan
and steer; :mod:`~agents.robot.strategy` is the leader's arithmetic (state, reward, fallback).
"""

from agents.robot.agent import RobotAgent

__all__ = ["RobotAgent"]
