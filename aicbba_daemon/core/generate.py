"""Seeded scenario generator: reproducible scenario families for tests, benchmarks and the CLI.

Every family draws from one ``np.random.default_rng(seed)`` (never the global random state), so
the same arguments give an identical scenario. Coordinates live in a ``SIZE`` x ``SIZE`` square
(or cube for ``dim=3``); rewards are ``U[20, 60]``, which is below the typical distance between
two random points, so some tasks are not worth doing and the allocation problem is non-trivial.

Families (see ``docs/scenarios.md``): ``uniform``, ``clustered``, ``depot``, ``tight``,
``loose`` and ``hetero``. Part of the pure core: numpy and the standard library only.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from .catalog import default_scenario_path  # noqa: F401  (re-exported: its home is the light catalog)
from .model import MAX_AGENTS, MAX_TASKS, Scenario
from .validate import scenario_from_dict

#: Side of the square (cube) every family places agents and tasks in.
SIZE = 100.0
#: The capabilities of the ``hetero`` family.
CAPABILITIES = ("survey", "sample", "lift")
REWARD_RANGE = (20.0, 60.0)
# MAX_AGENTS and MAX_TASKS are the loader's caps (model.py): the generator draws no more than it takes.

Draw = Callable[[np.random.Generator, int, int, int], tuple[list[dict], list[dict]]]


def _pts(rng: np.random.Generator, n: int, dim: int, lo: float = 0.0, hi: float = SIZE) -> np.ndarray:
    """``n`` points uniform in ``[lo, hi]^dim``, rounded to 2 decimals."""
    return np.round(rng.uniform(lo, hi, size=(n, dim)), 2)


def _tasks(rng: np.random.Generator, pos: np.ndarray) -> list[dict]:
    """Task documents at ``pos`` with rewards ``U[20, 60]``."""
    rewards = np.round(rng.uniform(*REWARD_RANGE, size=len(pos)), 1)
    return [{"id": f"t{j}", "position": p.tolist(), "reward": float(r)} for j, (p, r) in enumerate(zip(pos, rewards))]


def _agents(starts: np.ndarray, energy: np.ndarray | None, **extra: Any) -> list[dict]:
    """Agent documents at ``starts``; ``extra`` maps a field to a per-agent sequence (None = omit)."""
    out = []
    for i, s in enumerate(starts):
        doc: dict[str, Any] = {
            "id": f"a{i}",
            "start": s.tolist(),
            "energy": None if energy is None else float(energy[i]),
        }
        for key, values in extra.items():
            if values is not None and values[i] is not None:
                v = values[i]
                doc[key] = v.tolist() if isinstance(v, np.ndarray) else v
        out.append(doc)
    return out


def _uniform(rng: np.random.Generator, n: int, m: int, dim: int) -> tuple[list[dict], list[dict]]:
    """Agents and tasks uniform; moderate budgets; about half the agents return to their start."""
    starts = _pts(rng, n, dim)
    energy = np.round(rng.uniform(100.0, 200.0, size=n), 1)
    returns = rng.random(n) < 0.5
    ends = [s if r else None for s, r in zip(starts, returns)]
    return _agents(starts, energy, end=ends), _tasks(rng, _pts(rng, m, dim))


def _clustered(rng: np.random.Generator, n: int, m: int, dim: int) -> tuple[list[dict], list[dict]]:
    """Tasks in 2-4 Gaussian clusters (sigma 4-10); agents uniform with open paths."""
    starts = _pts(rng, n, dim)
    energy = np.round(rng.uniform(120.0, 240.0, size=n), 1)
    k = int(rng.integers(2, 5))
    centres = rng.uniform(15.0, SIZE - 15.0, size=(k, dim))
    sigma = rng.uniform(4.0, 10.0, size=k)
    which = rng.integers(0, k, size=m)
    pos = centres[which] + rng.normal(size=(m, dim)) * sigma[which, None]
    return _agents(starts, energy), _tasks(rng, np.round(np.clip(pos, 0.0, SIZE), 2))


def _depot(rng: np.random.Generator, n: int, m: int, dim: int) -> tuple[list[dict], list[dict]]:
    """All agents start and end at one shared base near the centre."""
    base = _pts(rng, 1, dim, 30.0, 70.0)[0]
    starts = np.repeat(base[None, :], n, axis=0)
    energy = np.round(rng.uniform(150.0, 300.0, size=n), 1)
    return _agents(starts, energy, end=list(starts)), _tasks(rng, _pts(rng, m, dim))


def _tight(rng: np.random.Generator, n: int, m: int, dim: int) -> tuple[list[dict], list[dict]]:
    """Small budgets (25-55 energy, capacity 1-3): each agent can do only a few tasks."""
    starts = _pts(rng, n, dim)
    energy = np.round(rng.uniform(25.0, 55.0, size=n), 1)
    capacity = [int(c) for c in rng.integers(1, 4, size=n)]
    return _agents(starts, energy, capacity=capacity), _tasks(rng, _pts(rng, m, dim))


def _loose(rng: np.random.Generator, n: int, m: int, dim: int) -> tuple[list[dict], list[dict]]:
    """No energy or capacity limit, open paths: only the score decides what is worth doing."""
    starts = _pts(rng, n, dim)
    return _agents(starts, None, capacity=[None] * n), _tasks(rng, _pts(rng, m, dim))


def _hetero(rng: np.random.Generator, n: int, m: int, dim: int) -> tuple[list[dict], list[dict]]:
    """Capabilities (some tasks need one only some agents have), per-agent efficiency and budgets."""
    starts = _pts(rng, n, dim)
    energy = np.round(rng.uniform(100.0, 300.0, size=n), 1)
    epd = [float(e) for e in np.round(rng.uniform(0.5, 1.5, size=n), 2)]
    capacity = [int(c) for c in rng.integers(2, 7, size=n)]
    caps = CAPABILITIES[: max(1, min(len(CAPABILITIES), n))]
    extra = rng.random((n, len(caps))) < 0.3
    agent_caps = [sorted({caps[i % len(caps)]} | {c for c, e in zip(caps, extra[i]) if e}) for i in range(n)]
    ends = [s if r else None for s, r in zip(starts, rng.random(n) < 0.5)]
    agents = _agents(starts, energy, end=ends, energy_per_distance=epd, capacity=capacity, capabilities=agent_caps)
    tasks = _tasks(rng, _pts(rng, m, dim))
    needs = rng.random(m) < 0.6
    kinds = rng.integers(0, len(caps), size=m)
    for t, need, k in zip(tasks, needs, kinds):
        if need:
            t["requires"] = caps[int(k)]
    return agents, tasks


_FAMILIES: dict[str, Draw] = {
    "uniform": _uniform,
    "clustered": _clustered,
    "depot": _depot,
    "tight": _tight,
    "loose": _loose,
    "hetero": _hetero,
}
#: The scenario families :func:`generate` knows.
FAMILIES: tuple[str, ...] = tuple(_FAMILIES)


def generate(family: str, n_agents: int, n_tasks: int, seed: int, *, dim: int = 2, name: str | None = None) -> Scenario:
    """Generate a reproducible scenario of one family.

    Parameters
    ----------
    family : str
        One of :data:`FAMILIES`.
    n_agents, n_tasks : int
        How many agents (1 to :data:`MAX_AGENTS`) and tasks (0 to :data:`MAX_TASKS`); ids are
        ``a0..`` and ``t0..``.
    seed : int
        Seed of the one ``np.random.default_rng`` the draw uses (non-negative).
    dim : int
        2 or 3 spatial dimensions.
    name : str, optional
        Scenario name; defaults to ``f"{family}-{n_agents}x{n_tasks}-s{seed}"``.

    Returns
    -------
    Scenario
        The validated scenario, with ``meta={"family": family, "seed": seed}``.

    Raises
    ------
    ValueError
        Unknown family, bad counts, seed or dimension (one-line message).
    """
    if family not in _FAMILIES:
        raise ValueError(f"family: unknown scenario family '{family}' (known: {', '.join(FAMILIES)})")
    for label, value, least in (("n_agents", n_agents, 1), ("n_tasks", n_tasks, 0), ("seed", seed, 0)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < least:
            raise ValueError(f"{label}: must be an integer >= {least} (got {value!r})")
    for label, value, most in (
        ("n_agents", n_agents, MAX_AGENTS),
        ("n_tasks", n_tasks, MAX_TASKS),
        ("seed", seed, 2**63 - 1),
    ):
        if value > most:
            raise ValueError(f"{label}: must be at most {most} (got {value!r})")
    if dim not in (2, 3):
        raise ValueError(f"dim: must be 2 or 3 (got {dim!r})")
    rng = np.random.default_rng(int(seed))
    agents, tasks = _FAMILIES[family](rng, int(n_agents), int(n_tasks), dim)
    doc = {
        "version": 1,
        "name": name if name is not None else f"{family}-{n_agents}x{n_tasks}-s{seed}",
        "agents": agents,
        "tasks": tasks,
        "meta": {"family": family, "seed": int(seed)},
    }
    return scenario_from_dict(doc)
