"""Key expressions of the swarm protocol (docs/protocol.md), all under ``aicbba/<swarm>/``.

===========================  =================================  ==========================
key                          what                               who
===========================  =================================  ==========================
``alive/<agent>``            liveliness token of one agent      each agent
``mission``                  the mission: put and queryable     orchestrator
``bid/<agent>``              bid messages (winning bids ...)    each agent
``status/<agent>``           status reports and heartbeats      each agent
``assignment``               the final assignment               orchestrator
===========================  =================================  ==========================
"""

from __future__ import annotations

import re
from dataclasses import dataclass

ROOT = "aicbba"
#: Allowed characters of a swarm name or agent id used in a key (no wildcards, no separators).
_CHUNK = re.compile(r"^[A-Za-z0-9_.\-@]{1,128}$")


def check_chunk(value: str, field: str) -> str:
    """Return ``value`` if it can be one key chunk; else raise ValueError naming ``field``."""
    if not isinstance(value, str) or not _CHUNK.match(value):
        raise ValueError(f"{field}: '{value}' must be 1-128 characters of A-Z a-z 0-9 _ . - @")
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

    def bid(self, agent: str = "*") -> str:
        return f"{self.prefix}/bid/{agent}"

    def status(self, agent: str = "*") -> str:
        return f"{self.prefix}/status/{agent}"

    @staticmethod
    def last_chunk(key: str) -> str:
        """The agent id at the end of a concrete key such as ``aicbba/s/bid/a3``."""
        return str(key).rsplit("/", 1)[-1]
