"""The transport seam (:class:`Transport`) and an in-memory implementation for tests.

A :class:`MemoryBus` stands for the Zenoh network: every :class:`MemoryTransport` opened on it is
one session. Puts are delivered synchronously to the matching subscribers, liveliness tokens
appear and vanish with their session, and queryables answer fetches; key expressions match as
in Zenoh for ``*`` (one chunk) and ``**`` (any number of chunks).
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Protocol

Callback = Callable[[str, bytes], None]
TokenCallback = Callable[[str, bool], None]
Handler = Callable[[], "bytes | None"]


class Transport(Protocol):
    """What the daemon and the orchestrator need from the network.

    Callbacks may run on transport threads: they must be quick and thread-safe (the daemon only
    enqueues). A subscription with ``keep`` lets at most that many samples wait for its callback:
    under a flood the oldest are dropped inside the transport (a bound on the memory a flood holds).
    ``watch_tokens`` reports the tokens already present, then every change.
    ``advertise`` declares ahead the keys a process will put on, so that its first put of each
    is a plain send (see :meth:`~.zenoh_transport.ZenohTransport.advertise`).
    """

    def advertise(self, *keys: str) -> None: ...
    def put(self, key: str, payload: bytes) -> None: ...
    def subscribe(
        self, key_expr: str, callback: Callback, max_bytes: int | None = None, keep: int | None = None
    ) -> None: ...
    def declare_token(self, key: str) -> None: ...
    def watch_tokens(self, key_expr: str, callback: TokenCallback) -> None: ...
    def token_live(self, key: str, timeout_s: float) -> bool: ...
    def live_tokens(self, key_expr: str, timeout_s: float) -> list[str]: ...
    def serve(self, key: str, handler: Handler) -> None: ...
    def fetch(self, key_expr: str, timeout_s: float) -> list[bytes]: ...
    def close(self) -> None: ...


def oversize_marker(max_bytes: int) -> bytes:
    """What a subscription with ``max_bytes`` hands its callback for any larger payload: one shared
    buffer of ``max_bytes + 1`` zero bytes, so the receiver counts it as oversize while the large
    payload itself is never copied out of the transport (a flood of 1 MB messages stays cheap)."""
    return bytes(max_bytes + 1)


def key_matches(expr: str, key: str) -> bool:
    """Whether the concrete ``key`` matches the key expression ``expr`` (``*`` and ``**``)."""
    return _match(expr.split("/"), key.split("/"))


def _match(pat: list[str], parts: list[str]) -> bool:
    if not pat:
        return not parts
    if pat[0] == "**":
        return any(_match(pat[1:], parts[i:]) for i in range(len(parts) + 1))
    if not parts:
        return False
    return (pat[0] == "*" or pat[0] == parts[0]) and _match(pat[1:], parts[1:])


class MemoryBus:
    """The shared medium of in-memory sessions (thread-safe)."""

    def __init__(self) -> None:
        self.lock = threading.RLock()
        self.sessions: list[MemoryTransport] = []
        self.puts = 0

    def open(self) -> MemoryTransport:
        """A new session on this bus."""
        t = MemoryTransport(self)
        with self.lock:
            self.sessions.append(t)
        return t

    def _live(self) -> list[MemoryTransport]:
        with self.lock:
            return [s for s in self.sessions if not s.closed]

    def deliver(self, key: str, payload: bytes) -> None:
        with self.lock:
            self.puts += 1
        for s in self._live():
            for expr, cb in list(s.subs):
                if key_matches(expr, key):
                    cb(key, payload)

    def tokens(self) -> list[str]:
        return [k for s in self._live() for k in s.tokens]

    def token_event(self, key: str, alive: bool) -> None:
        for s in self._live():
            for expr, cb in list(s.watchers):
                if key_matches(expr, key):
                    cb(key, alive)


class MemoryTransport:
    """One in-memory session; :meth:`close` withdraws its tokens, as a dying process would."""

    def __init__(self, bus: MemoryBus) -> None:
        self.bus = bus
        self.subs: list[tuple[str, Callback]] = []
        self.watchers: list[tuple[str, TokenCallback]] = []
        self.tokens: list[str] = []
        self.queryables: list[tuple[str, Handler]] = []
        self.closed = False

    def advertise(self, *keys: str) -> None:
        """Nothing to declare on the in-process bus."""

    def put(self, key: str, payload: bytes) -> None:
        if not self.closed:
            self.bus.deliver(key, bytes(payload))

    def subscribe(
        self, key_expr: str, callback: Callback, max_bytes: int | None = None, keep: int | None = None
    ) -> None:
        """Delivery is synchronous here: nothing waits, so ``keep`` changes nothing."""
        if max_bytes is not None:
            marker, inner = oversize_marker(max_bytes), callback

            def callback(key: str, payload: bytes) -> None:
                inner(key, marker if len(payload) > max_bytes else payload)

        self.subs.append((key_expr, callback))

    def declare_token(self, key: str) -> None:
        self.tokens.append(key)
        self.bus.token_event(key, True)

    def watch_tokens(self, key_expr: str, callback: TokenCallback) -> None:
        for key in self.bus.tokens():
            if key_matches(key_expr, key):
                callback(key, True)
        self.watchers.append((key_expr, callback))

    def token_live(self, key: str, timeout_s: float = 1.0) -> bool:
        """Whether some session holds a liveliness token on ``key``."""
        return key in self.bus.tokens()

    def live_tokens(self, key_expr: str, timeout_s: float = 1.0) -> list[str]:
        """The keys of the tokens matching ``key_expr`` (one per holder)."""
        return [k for k in self.bus.tokens() if key_matches(key_expr, k)]

    def serve(self, key: str, handler: Handler) -> None:
        self.queryables.append((key, handler))

    def fetch(self, key_expr: str, timeout_s: float = 1.0) -> list[bytes]:
        out = []
        for s in self.bus._live():
            for key, handler in list(s.queryables):
                if key_matches(key_expr, key):
                    reply = handler()
                    if reply is not None:
                        out.append(reply)
        return out

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        for key in self.tokens:
            self.bus.token_event(key, False)
        self.tokens.clear()
