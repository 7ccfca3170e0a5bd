"""Output files written whole or not at all (:mod:`.atomic`); the standard library only."""
