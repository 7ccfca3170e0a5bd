"""One daemon per id, including two started at the same instant (docs/protocol.md, "One daemon per id").

A daemon asks whether ``alive/<id>`` (or a holder token, below) is held before it declares its
own (:meth:`Fence.taken`); two daemons that ask at the same instant both find nothing. Zenoh's
answers cannot tell two holders of one key apart (measured, zenoh 1.10: a liveliness query of
``alive/<id>`` held by two sessions returns one reply to a third session and to the first
holder, two to the second; replies carry no replier id), so each daemon also holds a token of
its own, ``alive/<id>/<nonce>`` (a random 64-bit hex nonce), and asks for ``alive/<id>/*``
:data:`CHECKS_S` after declaring it. A daemon that finds a holder with a smaller nonce exits 2
(:class:`DuplicateId`); the smallest runs on. The rule is monotone (only a smaller nonce stops a
daemon), so exactly one of the twins survives whatever each check sees, as long as the loser
sees the winner once: two that both passed the first question declared their holder tokens
within one query of each other, well inside the last check.
A twin's exit leaves ``alive/<id>`` up (zenoh withdraws a key only when its last holder goes).
"""

from __future__ import annotations

import logging
import secrets
import threading
from collections.abc import Callable

from ..transport.keys import SwarmKeys
from ..transport.memory import Transport

log = logging.getLogger("aicbba.agent")
#: Seconds after declaring the holder token at which a daemon looks for twins.
CHECKS_S = (0.5, 1.5)
#: How long one look may wait for replies.
QUERY_S = 1.0


class DuplicateId(RuntimeError):
    """Another daemon holds this agent's id in the swarm (docs/protocol.md, "One daemon per id")."""


def already_live(agent: str, swarm: str, twin: bool = False) -> DuplicateId:
    """The one-line refusal (``twin``: found by the checks after the start)."""
    why = " (another daemon of this id started at the same time)" if twin else ""
    return DuplicateId(f"--id: agent '{agent}' is already live in swarm '{swarm}'{why}")


class Fence:
    """The holder token of one daemon and its checks for a twin; ``on_twin`` is called (once, from
    the checks' thread) when this daemon must stop."""

    def __init__(
        self, transport: Transport, keys: SwarmKeys, agent: str, on_twin: Callable[[DuplicateId], None]
    ) -> None:
        self.transport, self.keys, self.agent, self.on_twin = transport, keys, agent, on_twin
        self.nonce = secrets.token_hex(8)

    def taken(self) -> bool:
        """The question at the start, before this daemon holds anything: is ``alive/<id>`` held, or a
        holder token of a daemon of this id still starting (it declares ``alive/<id>`` last)?"""
        t, k = self.transport, self.keys
        return t.token_live(k.alive(self.agent), QUERY_S) or bool(t.live_tokens(k.holder(self.agent), QUERY_S))

    def declare(self) -> None:
        """Hold ``alive/<id>/<nonce>`` (before ``alive/<id>`` itself)."""
        self.transport.declare_token(self.keys.holder(self.agent, self.nonce))

    def holders(self) -> set[str]:
        """The nonces of the daemons holding this id now (a liveliness query)."""
        prefix = self.keys.holder(self.agent, "")
        keys = self.transport.live_tokens(self.keys.holder(self.agent), QUERY_S)
        return {k[len(prefix) :] for k in keys if k.startswith(prefix)}

    def check(self) -> bool:
        """Whether a holder with a smaller nonce runs (then ``on_twin`` has been called)."""
        smaller = sorted(n for n in self.holders() if n < self.nonce)
        if not smaller:
            return False
        log.info("agent '%s' is also held by daemon %s (this one is %s): stopping", self.agent, smaller[0], self.nonce)
        self.on_twin(already_live(self.agent, self.keys.swarm, twin=True))
        return True

    def watch(self, stop: threading.Event) -> threading.Thread:
        """Run :meth:`check` at each of :data:`CHECKS_S` (until ``stop`` or a twin), in a thread."""

        def run() -> None:
            waited = 0.0
            for at in CHECKS_S:
                if stop.wait(at - waited):
                    return
                waited = at
                try:
                    if self.check():
                        return
                except Exception as exc:  # a closing session: nothing left to fence
                    log.debug("twin check failed: %s", exc)
                    return

        thread = threading.Thread(target=run, name=f"fence-{self.agent}", daemon=True)
        thread.start()
        return thread
