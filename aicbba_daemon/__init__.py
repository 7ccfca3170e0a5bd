"""aicbba: distributed multi-robot task allocation (CBBA, AI-CBBA) and its agent daemons.

Architecture (each a subpackage):

- ``core``: the pure allocation engine (problem model, scoring, bundle building, consensus);
  numpy and the standard library only.
- ``algorithms``: the ``solve`` entry point and the baselines (greedy, icba, prim, exact).
- ``sim``: the in-process network simulator that drives engine agents over a graph.
- ``transport``: wire messages, fault injection, in-memory and Zenoh transports.
- ``learned``: the GCN heuristic selector (numpy inference; torch only for training).
- ``daemon``: the agent daemon loop, the router and the swarm orchestrator.
- ``metrics``: convergence and result metrics.
"""

__version__ = "0.1.0"
