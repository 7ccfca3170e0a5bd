"""The robot side of a swarm: read the agent's plan (docs/live.md)."""

from ..transport.plans import Plan, PlannedTask
from .robot import Robot

__all__ = ["Plan", "PlannedTask", "Robot"]
