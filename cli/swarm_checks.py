"""Checks of ``swarm run``, ``agent`` and ``router`` flags that the daemon package cannot make itself:
a swarm larger than the machine can hold, ``--weights``, implicit sizes, and error text meant for
the command line (flag names, no Rust source paths). (A schedule that contradicts itself, such as
a resume without a hang, is refused by ``daemon.faultplan.check_order``.)

Every refusal is one ``error:`` line and exit 2 (``common.die``); a warning is one line.
"""

from __future__ import annotations

import os
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import typer

from .common import check_out_file, die, load_or_die, option_error

#: Resident memory of one agent daemon, with headroom over the largest agent's peak (VmHWM): 41-44 MB
#: in swarms of 10 x 50 and 50 x 200 (``python benchmarks/bench_swarm.py``), 56-57 MB under a bid
#: flood (tests/daemon/test_agent_flood.py); the README's table holds the current figures.
AGENT_MEMORY_BYTES = 60 * 2**20
#: Share of the available memory a spawned swarm may take.
MEMORY_SHARE = 0.8


def available_memory() -> int | None:
    """Bytes of memory available for new processes (``MemAvailable``), or None where unknown."""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def machine_capacity() -> int | None:
    """How many agent processes this machine can hold now (None when memory is unknown)."""
    mem = available_memory()
    return None if mem is None else max(1, int(mem * MEMORY_SHARE // AGENT_MEMORY_BYTES))


def _gb(n: float) -> str:
    return f"{n / 2**30:.1f} GB"


def check_mission_caps(n_agents: int, n_tasks: int, file: Path | None) -> None:
    """Refuse a mission over what an agent daemon takes (transport.wire ``MAX_MISSION_*``): the
    agents would drop it and the run would wait for nothing."""
    from aicbba_daemon.transport.wire import MAX_MISSION_AGENTS, MAX_MISSION_TASKS

    for n, cap, what, flag in (
        (n_agents, MAX_MISSION_AGENTS, "agents", "--agents"),
        (n_tasks, MAX_MISSION_TASKS, "tasks", "--tasks"),
    ):
        if n > cap:
            die(
                f"{file if file is not None else flag}: {n} {what}: more than {cap}, "
                "the most an agent daemon takes in one mission"
            )


def check_size(n_agents: int, spawn: bool, max_agents: int | None, file: Path | None = None) -> None:
    """Refuse to spawn more agents than the machine can hold, unless ``--max-agents`` allows it."""
    if not spawn:
        return
    if max_agents is not None:
        if max_agents < 1:
            die(f"--max-agents: must be >= 1 (got {max_agents})")
        if n_agents > max_agents:
            die(f"--max-agents: the scenario has {n_agents} agents, more than --max-agents {max_agents}")
        return
    cap = machine_capacity()
    if cap is not None and n_agents > cap:
        die(
            f"{file if file is not None else '--agents'}: {n_agents} agent processes need about "
            f"{_gb(n_agents * AGENT_MEMORY_BYTES)} of memory; "
            f"this machine has {_gb(available_memory() or 0)} available (room for about {cap}); "
            f"pass --max-agents {n_agents} to spawn them anyway"
        )


def warn_implicit_size(file: Path | None, agents: int | None, tasks: int | None) -> None:
    """One warning line when only one of --agents / --tasks is given: say what the other one is."""
    if file is not None:
        return
    if tasks is not None and agents is None:
        typer.echo(f"warning: --tasks {tasks} without --agents: generating 4 agents (the default)", err=True)
    elif agents is not None and tasks is None:
        typer.echo(f"warning: --agents {agents} without --tasks: generating 12 tasks (the default)", err=True)


def use_weights(weights: Path | None, algorithm: str, spawn: bool) -> None:
    """``--weights`` for the agents this run spawns: checked, then named in ``$AICBBA_WEIGHTS``,
    which every spawned agent (and this process's own selector check) loads instead of the shipped
    weights. Daemons started elsewhere (``--no-spawn``) load their own, so it is refused there."""
    if weights is None:
        return
    if algorithm != "ai-cbba":
        die(f"--weights: only with -a ai-cbba or -H auto (-a {algorithm} uses no learned selector)")
    if not spawn:
        die(
            "--weights: only for agents this run spawns (--no-spawn daemons load their own weights; "
            "set AICBBA_WEIGHTS where they run)"
        )
    from aicbba_daemon.learned import WEIGHTS_ENV
    from aicbba_daemon.learned.gcn import WeightsError, load_weights

    try:
        load_weights(weights)
    except WeightsError as exc:
        die(f"--weights: {str(exc).split(': ', 1)[-1]}")
    os.environ[WEIGHTS_ENV] = str(weights.resolve())


def check_swarm(
    scn: Any,
    opts: Any,
    *,
    file: Path | None,
    agents: int | None,
    tasks: int | None,
    max_agents: int | None,
    weights: Path | None,
    out_file: Path | None = None,
) -> None:
    """Every check of ``swarm run`` on the scenario and the built options (exits 2 on a refusal),
    before anything is spawned."""
    check_out_file(out_file)
    warn_implicit_size(file, agents, tasks)
    check_mission_caps(scn.n_agents, scn.n_tasks, file)
    check_size(scn.n_agents, opts.spawn, max_agents, file)
    use_weights(weights, opts.algorithm, opts.spawn)


_FAULT_FLAGS = {
    "drop": "--drop",
    "latency_ms": "--latency-ms",
    "jitter_ms": "--jitter-ms",
    "duplicate": "--duplicate",
    "seed": "--seed",
}


def agent_flag_error(exc: Exception, flags: Mapping[str, Any]) -> str:
    """Name the ``agent`` flag in a config error (``faults.drop: ...`` -> ``--drop (faults.drop): ...``)
    when the value came from that flag; a value from the settings file keeps its TOML field name."""
    field, sep, problem = str(exc).partition(": ")
    key = field.removeprefix("faults.")
    if sep and field.startswith("faults.") and flags.get(key) is not None and key in _FAULT_FLAGS:
        return f"{_FAULT_FLAGS[key]} ({field}): {problem}"
    return str(exc)


_SOURCE_PATH = re.compile(r"\s+at\s+\S+\.rs:\d+(:\d+)?\.?")


def without_source_paths(message: str) -> str:
    """Zenoh's errors end with ``at /root/.cargo/.../orchestrator.rs:1253``: drop that part."""
    return _SOURCE_PATH.sub("", message).rstrip()


def check_router_mode(mode: str | None) -> None:
    """A router in client mode would only wait for some other router: refuse it in one line."""
    if mode == "client":
        die("--mode client: a router accepts connections; run it in router mode (the default) or peer mode")


#: ``swarm run``'s flag for each SwarmOptions field (and fault-flag name) an error may start with.
_SWARM_FLAGS = {
    "algorithm": "-a/--algorithm",
    "heuristic": "-H/--heuristic",
    "seed": "--seed",
    "drop": "--drop",
    "duplicate": "--duplicate",
    "latency_ms": "--latency-ms",
    "jitter_ms": "--jitter-ms",
    "topology": "--topology",
    "timeout_s": "--timeout",
    "startup_timeout_s": "--startup-timeout",
    "settle_ms": "--settle-ms",
    "period_ms": "--period-ms",
    "swarm": "--swarm",
    "no-spawn": "--no-spawn",
    "linger": "--linger",
    "config": "-c/--config",
    "kill": "--kill",
    "restart": "--restart",
    "hang": "--hang",
    "resume": "--resume",
    "partition": "--partition",
    "heal": "--heal",
    "clock-skew": "--clock-skew",
    "mode": "-m/--mode",
    "cfg": "--cfg",
}


def swarm_flag_error(exc: Exception) -> str:
    """A SwarmOptions error ``field: problem`` as ``--flag: problem`` (a faults-file field such as
    ``faults.event[0].at`` is kept: it names the file's entry)."""
    field, sep, problem = str(exc).partition(": ")
    return f"{_SWARM_FLAGS[field]}: {problem}" if sep and field in _SWARM_FLAGS else str(exc)


def check_heuristic_flag(algorithm: str, heuristic: str, source: Any) -> None:
    """``-a ai-cbba`` picks the heuristic itself: a fixed ``-H`` given (``source``: where click
    took it from) would be ignored, so it is refused (as ``solve`` does)."""
    given = source is not None and source.name not in ("DEFAULT", "DEFAULT_MAP")
    if algorithm == "ai-cbba" and given and heuristic != "auto":
        die(
            f"-H/--heuristic {heuristic}: -a ai-cbba picks the heuristic itself "
            f"(use -a cbba -H {heuristic} for a fixed one)"
        )


def swarm_scenario(file: Path | None, agents: int | None, tasks: int | None, seed: int) -> Any:
    """The scenario of ``swarm run``: FILE, the bundled one, or a generated uniform one."""
    from aicbba_daemon.core.catalog import default_scenario_path
    from aicbba_daemon.core.generate import generate

    if file is not None:
        if agents is not None or tasks is not None:
            die("--agents/--tasks: only without FILE (they generate a uniform scenario)")
        return load_or_die(file)
    if agents is None and tasks is None:
        return load_or_die(default_scenario_path())
    try:
        return generate("uniform", agents if agents is not None else 4, tasks if tasks is not None else 12, seed)
    except ValueError as exc:
        die(option_error(exc, {"n_agents": "--agents", "n_tasks": "--tasks", "seed": "--seed"}))
