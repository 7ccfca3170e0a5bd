"""What an agent daemon refuses in a message: a forged sender or stamp (counted per key, the
message dropped; a second daemon of one id: ``fence.py``)."""

from __future__ import annotations

from ..transport.wire import WireError


class ForgedSender(WireError):
    """A well-formed bid or beat whose sender index is not the agent of the key it was put on."""

    counter = "forged_sender"


class ForgedStamp(WireError):
    """A well-formed bid of its own sender claiming another agent's stamp past the stamp bound
    (docs/protocol.md, "Stamp bound"): refused whole, counted against the key it came on."""

    counter = "forged_stamp"
