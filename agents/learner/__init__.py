"""The learning/evolution agent: GA, Q-learning, arbitrator, local dynamic model."""
