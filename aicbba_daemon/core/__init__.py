"""The pure allocation engine: numpy and the standard library only (a test holds this)."""
