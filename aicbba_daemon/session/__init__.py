"""One agent's decisions, pure: the session both the daemon and the simulator drive.

- :mod:`.session`: :class:`~.session.AgentSession` (bids, departures, joins and the time in;
  the bids to send, the status and what changed out); :mod:`.batch`'s ``step_sessions`` for rounds.
- :mod:`.membership`: who is alive (liveliness tokens plus heartbeats).

Layer: above ``core`` and ``transport``, below ``sim`` and ``daemon``; no I/O, no clock reads.
"""
