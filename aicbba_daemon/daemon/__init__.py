"""Agent daemons over Zenoh, the router and the swarm orchestrator (docs/daemon.md).

- :mod:`.config`: validated settings, loadable from TOML; CLI flags override the file.
- :mod:`.agent`: the daemon loop (transport, clock, inbox bounds, liveliness) around one
  ``session.AgentSession`` per mission (:mod:`.mission`: the receive-side network emulation).
- :mod:`.router`: a Zenoh router as a Python session in router mode.
- :mod:`.orchestrator`: ``swarm run``: spawn, publish the mission, detect convergence, collect.
"""
