"""Key expressions of the swarm protocol (docs/protocol.md), all under ``aicbba/<swarm>/``.

===========================  =================================  ==========================
key                          what                               who
===========================  =================================  ==========================
``alive/<agent>``            liveliness token of one agent      each agent
``mission``                  the mission: put and queryable     orchestrator
``bid/<agent>``              bid messages (winning bids ...)    each agent, on change
``beat/<agent>``             heartbeat and digest (90 B)        each agent, 4 per dead_ms
``status/<agent>``           status reports                     each agent, on change or ask
``ask``                      a request for statuses             orchestrator
``assignment``               the final assignment               orchestrator
``plan/<agent>``             the agent's plan (JSON), queryable each agent, on change
``held/<agent>``             the mission it runs (queryable)    each agent
``progress/<agent>``         its robot's started / failed       the agent's robot
``join/<agent>``             a newcomer's own description       the joining agent
``phase/<agent>``            improvement phase bids             each agent, after agreeing
===========================  =================================  ==========================
"""

from __future__ import annotations

from dataclasses import dataclass

from ..core.ids import chunk_problem

ROOT = "aicbba"


def check_chunk(value: str, field: str) -> str:
    """Return ``value`` if it can be one key chunk (:mod:`aicbba_daemon.core.ids`: no wildcards,
    separators, verbatim ``@`` chunks or odd file names); else raise ValueError naming ``field``."""
    problem = chunk_problem(value)
    if problem:
        raise ValueError(f"{field}: {problem}")
    return value


@dataclass(frozen=True)
class SwarmKeys:
    """The key expressions of one swarm (``swarm`` is the ``--swarm NAME`` prefix)."""

    swarm: str = "default"

    def __post_init__(self) -> None:
        check_chunk(self.swarm, "swarm")

    @property
    def prefix(self) -> str:
        return f"{ROOT}/{self.swarm}"

    @property
    def mission(self) -> str:
        return f"{self.prefix}/mission"

    @property
    def assignment(self) -> str:
        return f"{self.prefix}/assignment"

    def alive(self, agent: str = "*") -> str:
        return f"{self.prefix}/alive/{agent}"

    def holder(self, agent: str, nonce: str = "*") -> str:
        """The token of one daemon holding ``agent``'s id (docs/protocol.md, "One daemon per id")."""
        return f"{self.prefix}/alive/{agent}/{nonce}"

    def bid(self, agent: str = "*") -> str:
        return f"{self.prefix}/bid/{agent}"

    def status(self, agent: str = "*") -> str:
        return f"{self.prefix}/status/{agent}"

    def beat(self, agent: str = "*") -> str:
        return f"{self.prefix}/beat/{agent}"

    def plan(self, agent: str = "*") -> str:
        """An agent's plan for its robot and any client (``transport/plans.py``)."""
        return f"{self.prefix}/plan/{agent}"

    def progress(self, agent: str = "*") -> str:
        """A robot's progress reports to its agent (``transport/plans.py``)."""
        return f"{self.prefix}/progress/{agent}"

    def held(self, agent: str = "*") -> str:
        """The mission an agent runs, served by that agent (a reader learns it from the swarm)."""
        return f"{self.prefix}/held/{agent}"

    def join(self, agent: str = "*") -> str:
        """A daemon's request to join the live mission, with its robot's description (``transport/joins.py``)."""
        return f"{self.prefix}/join/{agent}"

    def phase(self, agent: str = "*") -> str:
        """An agent's improvement-phase messages (``transport/phases.py``, docs/protocol.md)."""
        return f"{self.prefix}/phase/{agent}"

    @property
    def ask(self) -> str:
        return f"{self.prefix}/ask"

    @staticmethod
    def last_chunk(key: str) -> str:
        """The agent id at the end of a concrete key such as ``aicbba/s/bid/a3``."""
        return str(key).rsplit("/", 1)[-1]
