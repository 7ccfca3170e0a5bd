"""Transports: wire messages, fault injection between engine and wire, in-memory and Zenoh links."""
