"""aicbba: distributed multi-robot task allocation (CBBA, AI-CBBA) and its agent daemons.

Architecture (each a subpackage):

- ``core``: the pure allocation engine (problem model, scoring, bundle building, consensus);
  numpy and the standard library only.
- ``files``: output files written whole or not at all.
- ``transport``: wire messages, fault injection, in-memory and Zenoh transports.
- ``session``: one agent's decisions (releases, rejoins, stalls, gathering, settling), pure.
- ``sim``: the in-process network simulator that drives agent sessions over a graph.
- ``algorithms``: the baselines (icba, prim, exact) and the one SGA (the greedy baseline, the selector's rollouts).
- ``learned``: the GCN heuristic selector (numpy inference; torch only for training).
- ``solve``: the ``solve`` entry point of every algorithm.
- ``daemon``: the agent daemon loop, the router and the swarm orchestrator.
- ``deploy``: deployment identities (``aicbba deploy init``): mutual TLS and access control.
- ``experiments``: the paper's figures and tables, and the fault campaign.
"""

__version__ = "0.1.0"
