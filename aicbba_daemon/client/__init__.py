"""The robot side of a swarm: read the agent's plan (docs/live.md)."""

from ..transport.plans import Plan, PlannedTask
from .robot import Robot, StartsOnHold

__all__ = ["Plan", "PlannedTask", "Robot", "StartsOnHold"]
