"""Allocation algorithms: the baselines (icba, prim, exact) and the one SGA (``sga``: the greedy
baseline and the selector's rollouts, in C with a numpy fallback)."""
