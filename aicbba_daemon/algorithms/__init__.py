"""Allocation algorithms: the baselines (greedy, icba, prim, exact) and the selector's SGA rollouts."""
