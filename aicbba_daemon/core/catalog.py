"""Names and places that cost nothing to import (no numpy): what the CLI needs to start.

The console script builds its help and checks its flags from these; the modules that do the work
(``core.generate``, ``core.heuristics``, ``solve``) import them from here, so each name
list has one home and a test holds the modules to it.
"""

from __future__ import annotations

from pathlib import Path

#: The bidding heuristics of the paper (docs/formats.md, "The problem").
HEURISTICS: tuple[str, ...] = ("H1", "H2", "H3", "H4")
#: The in-process algorithms of ``solve``.
ALGORITHMS: tuple[str, ...] = ("cbba", "ai-cbba", "oracle", "icba", "greedy", "prim", "exact", "pyvrp")
#: The algorithms the improvement phase may follow (``algorithms/improve.py``).
IMPROVABLE: tuple[str, ...] = ("cbba", "ai-cbba")
#: The seeded scenario families of ``core.generate``.
FAMILIES: tuple[str, ...] = ("uniform", "clustered", "depot", "tight", "loose", "hetero")


def default_scenario_path() -> Path:
    """Path of the bundled default scenario ``aicbba_daemon/data/default.json``.

    It holds ``generate("uniform", 4, 12, seed=1, name="default")``.
    """
    return Path(__file__).resolve().parent.parent / "data" / "default.json"
