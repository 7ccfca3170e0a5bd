"""Allocation algorithms: the ``solve`` entry point and the baselines (greedy, icba, prim, exact)."""
