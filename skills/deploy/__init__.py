"""Deployment of the skill stack on a runtime robot: the robot interface and the call record."""
