"""Agent daemons over Zenoh, the embedded router and the swarm orchestrator (docs/daemon.md).

- :mod:`.config`: validated settings, loadable from TOML; CLI flags override the file.
- :mod:`.membership`: who is alive (liveliness tokens plus heartbeats).
- :mod:`.agent`: the daemon loop around the engine's pure step.
- :mod:`.router`: a Zenoh router as a Python session in router mode.
- :mod:`.orchestrator`: ``swarm run``: spawn, publish the mission, detect convergence, collect.
"""
