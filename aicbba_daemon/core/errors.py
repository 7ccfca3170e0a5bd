"""Errors raised for bad input, each naming the offending field in one line."""

from __future__ import annotations


class ScenarioError(ValueError):
    """A scenario (or result) file is malformed.

    ``field`` is a path such as ``agents[2].energy``; ``str(err)`` is ``"<field>: <problem>"``.
    """

    def __init__(self, field: str, problem: str) -> None:
        self.field = field
        self.problem = problem
        super().__init__(f"{field}: {problem}")
