"""Zenoh sessions from zenoh's own flags, and the :class:`Transport` over a Zenoh session.

Configuration follows the precedence of zenoh's programs: the ``-c`` config file first, then the
flags (``-m``, ``-e``, ``-l``, ``--no-multicast-scouting``), then each ``--cfg KEY:VALUE``
(VALUE is JSON5). Relative file paths inside a config file (certificates, keys, the user/password
dictionary) resolve against the config file's folder, so ``aicbba router -c DIR/router.json5``
works from any working directory (``$ZENOH_CONFIG`` is not read: pass ``-c``). A client waits for its router
(``connect/timeout_ms`` and a fast
``connect/retry``) unless the config file or ``--cfg`` says otherwise. :data:`OUR_DEFAULTS` replace
three of zenoh's defaults wherever a config file holds zenoh's value (or none): shared memory off,
a bound on reassembled messages, and :data:`TX_QUEUE_DATA` batches queued per link (see each
constant and docs/daemon.md, "Memory"); ``--cfg`` overrides everything.
"""

from __future__ import annotations

import json
import logging
import os
import threading
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from .memory import Callback, Handler, TokenCallback, oversize_marker
from .zenoh_errors import missing_files, one_line, tls_refusal

log = logging.getLogger("aicbba.transport")
#: How long :meth:`ZenohTransport.close` waits for each subscription thread to end (seconds).
DRAIN_JOIN_S = 2.0

if TYPE_CHECKING:
    import zenoh

MODES = ("client", "peer", "router")
#: How long a client waits for its router when opening (ms), and the retry schedule.
DEFAULT_CONNECT_TIMEOUT_MS = 10_000
DEFAULT_RETRY = {"period_init_ms": 100, "period_max_ms": 1000, "period_increase_factor": 2}
#: Zenoh's shared-memory transport is off: with it on, every session maps the 16 MB pool of each
#: local peer it exchanges data with (``/dev/shm/*.zenoh``, resident and never returned): hand-started
#: agents behind ``deploy init``'s configs went from 54 to 224 MB in one 6 x 700 mission, and bids
#: are a few KB (``benchmarks/bench_memory.py``).
SHM_KEY = "transport/shared_memory/enabled"
#: The largest message zenoh reassembles from fragments (zenoh's default is 1 GiB, which a junk
#: put could make every subscriber allocate): twice the largest message of the wire (an assignment,
#: 1 MiB: docs/protocol.md); bigger ones are dropped inside zenoh. Not imported from the wire module,
#: which loads numpy (``aicbba --help`` imports this one).
RX_MAX_MESSAGE_KEY = "transport/link/rx/max_message_size"
RX_MAX_MESSAGE_BYTES = 2 * 1024 * 1024
#: Batches each link may queue at the data priority before zenoh drops (zenoh's default is 2).
#: Bid broadcasts are data: when 50 agents share 2 cores, a receiver descheduled for a few tens
#: of milliseconds let the router's 2 batches to it fill, zenoh dropped about half of all bids,
#: heartbeats went missing, agents released each other, and the churn fed itself (a 50 x 200
#: ``swarm run`` converged in 1 run of 3). With 16 batches it converged in every run.
TX_QUEUE_DATA = 16
TX_QUEUE_KEY = "transport/link/tx/queue/size/data"
ZENOH_TX_QUEUE_DEFAULT = 2
#: key -> (zenoh's default, ours). Ours applies where the config file leaves the key unset or at
#: zenoh's default (zenoh cannot tell the two apart); a file's other value is kept; ``--cfg`` wins.
OUR_DEFAULTS: dict[str, tuple[Any, Any]] = {
    SHM_KEY: (True, False),
    RX_MAX_MESSAGE_KEY: (1 << 30, RX_MAX_MESSAGE_BYTES),
    TX_QUEUE_KEY: (ZENOH_TX_QUEUE_DEFAULT, TX_QUEUE_DATA),
}
#: Config keys that hold file paths (zenoh 1.x); relative ones resolve against the file's folder.
PATH_KEYS = (
    "transport/auth/usrpwd/dictionary_file",
    "transport/auth/pubkey/public_key_file",
    "transport/auth/pubkey/private_key_file",
    "transport/auth/pubkey/known_keys_file",
    "transport/link/tls/root_ca_certificate",
    "transport/link/tls/listen_private_key",
    "transport/link/tls/listen_certificate",
    "transport/link/tls/connect_private_key",
    "transport/link/tls/connect_certificate",
)


@dataclass(frozen=True)
class ZenohOptions:
    """Zenoh's common flags. ``mode`` None = the config file's mode, else the program's default."""

    mode: str | None = None
    connect: tuple[str, ...] = ()
    listen: tuple[str, ...] = ()
    config: str | None = None
    no_multicast_scouting: bool = False
    cfg: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.mode is not None and self.mode not in MODES:
            raise ValueError(f"mode: must be one of {', '.join(MODES)} (got '{self.mode}')")
        for item in self.cfg:
            key, sep, _ = item.partition(":")
            if not sep or not key:
                raise ValueError(f"cfg: expected KEY:VALUE (got '{item}')")

    def with_defaults(self, **kw: Any) -> ZenohOptions:
        """A copy with unset fields filled from ``kw``."""
        vals = {k: (getattr(self, k) or v) for k, v in kw.items()}
        return ZenohOptions(**{**self.__dict__, **vals})


def _insert(conf: zenoh.Config, key: str, value: Any, field: str, *, raw: bool = False) -> None:
    """Set ``key``: ``value`` JSON-encoded, or as given JSON5 text when ``raw``."""
    try:
        conf.insert_json5(key, value if raw else json.dumps(value))
    except Exception as exc:  # zenoh raises ZError with the reason
        raise ValueError(f"{field}: cannot set '{key}' ({one_line(exc)})") from None


def _unset(conf: zenoh.Config, key: str) -> bool:
    """Whether ``key`` is unset (zenoh's ``get_json`` gives the text ``null`` for an unset key)."""
    value = conf.get_json(key)
    return value is None or value == "null"


def resolve_paths(conf: zenoh.Config, folder: str) -> None:
    """Rewrite the relative paths of :data:`PATH_KEYS` in ``conf`` to absolute ones under ``folder``."""
    for key in PATH_KEYS:
        try:
            value = json.loads(conf.get_json(key))
        except Exception:  # a key this zenoh version does not know
            continue
        if isinstance(value, str) and value and not os.path.isabs(value):
            _insert(conf, key, os.path.normpath(os.path.join(folder, value)), "config")


def build_config(opts: ZenohOptions, default_mode: str = "client") -> zenoh.Config:
    """The session config: file, then flags, then ``--cfg`` (zenoh's precedence)."""
    import zenoh  # imported when a session is built, so that ``aicbba --help`` stays light

    path = opts.config
    if path:
        try:
            conf = zenoh.Config.from_file(path)
        except Exception as exc:
            raise ValueError(f"config: cannot load '{path}': {one_line(exc)}") from None
        resolve_paths(conf, os.path.dirname(os.path.abspath(path)))
    else:
        conf = zenoh.Config()
    for key, (theirs, ours) in OUR_DEFAULTS.items():
        if _unset(conf, key) or json.loads(conf.get_json(key)) == theirs:
            _insert(conf, key, ours, "config")
    if opts.mode or not path or _unset(conf, "mode"):
        _insert(conf, "mode", opts.mode or default_mode, "mode")
    if _unset(conf, "connect/timeout_ms"):
        _insert(conf, "connect/timeout_ms", DEFAULT_CONNECT_TIMEOUT_MS, "connect")
    if _unset(conf, "connect/retry"):
        _insert(conf, "connect/retry", DEFAULT_RETRY, "connect")
    if opts.connect:
        _insert(conf, "connect/endpoints", list(opts.connect), "connect")
    if opts.listen:
        _insert(conf, "listen/endpoints", list(opts.listen), "listen")
    if opts.no_multicast_scouting:
        _insert(conf, "scouting/multicast/enabled", False, "no-multicast-scouting")
    for item in opts.cfg:
        key, _, text = item.partition(":")
        _insert(conf, key, text, "cfg", raw=True)
    return conf


def open_session(opts: ZenohOptions, default_mode: str = "client") -> zenoh.Session:
    """Open a session; a TLS file the config names but that is missing is a ValueError naming
    it, a failure to open a ConnectionError naming the endpoints (or the refused handshake)."""
    import zenoh

    conf = build_config(opts, default_mode)
    missing = missing_files(conf.get_json, PATH_KEYS, opts.config) if opts.config else None
    if missing:  # zenoh would retry until its connect timeout, then say only "Timeout!"
        raise ValueError(missing)
    try:
        return zenoh.open(conf)
    except Exception as exc:
        raise ConnectionError(_open_error(conf, one_line(exc))) from None


def _endpoints(conf: zenoh.Config, key: str) -> list[str]:
    try:
        value = json.loads(conf.get_json(key))
    except Exception:
        return []
    return [v for v in value if isinstance(v, str)] if isinstance(value, list) else []


def _open_error(conf: zenoh.Config, reason: str) -> str:
    """One line for a session that did not open: the listener in use, or the refused TLS
    handshake (tried again with Python's ssl to say why), or zenoh's reason."""
    listen, connect = _endpoints(conf, "listen/endpoints"), _endpoints(conf, "connect/endpoints")
    if "already in use" in reason.lower():
        return f"listen: {', '.join(listen) or 'an endpoint'}: address already in use (another router on that port?)"
    tls = [e for e in connect if e.startswith("tls/")]
    if tls:

        def path(key: str) -> str | None:
            found = json.loads(conf.get_json(f"transport/link/tls/{key}"))
            return found if isinstance(found, str) and found else None

        refusal = tls_refusal(
            tls[0], path("root_ca_certificate"), path("connect_certificate"), path("connect_private_key")
        )
        if refusal:
            return f"connect: TLS handshake with {tls[0]} refused: {refusal}"
    return f"connect: cannot open a zenoh session ({', '.join(connect or listen) or 'scouting'}): {reason}"


class ZenohTransport:
    """:class:`~aicbba_daemon.transport.memory.Transport` over one Zenoh session (owned: closed by us)."""

    def __init__(self, session: zenoh.Session) -> None:
        import zenoh

        self._zenoh = zenoh
        self.session = session
        self._entities: list[Any] = []
        self._publishers: dict[str, Any] = {}
        self._drains: list[threading.Thread] = []  # the ring subscriptions' threads, joined at close
        self.closed = False

    @classmethod
    def open(cls, opts: ZenohOptions, default_mode: str = "client") -> ZenohTransport:
        return cls(open_session(opts, default_mode))

    def advertise(self, *keys: str) -> None:
        """Declare the publishers of ``keys`` now (:meth:`put` declares one on a key's first put).

        A publisher declared in the middle of a burst stalls its session's link for seconds: at a
        mission's first beat, bid and status on a loaded machine, the beats put meanwhile reached
        the router together, late, and the others released the agent as silent (docs/protocol.md,
        "Where the time goes"; ``benchmarks/bench_scale.py --hogs 1`` measures it).
        """
        for key in keys:
            if key not in self._publishers:
                self._publishers[key] = self.session.declare_publisher(key)

    def put(self, key: str, payload: bytes) -> None:
        pub = self._publishers.get(key)
        if pub is None:
            self.advertise(key)
            pub = self._publishers[key]
        pub.put(payload)

    def subscribe(
        self, key_expr: str, callback: Callback, max_bytes: int | None = None, keep: int | None = None
    ) -> None:
        """Deliver each sample's payload; one over ``max_bytes`` is never copied out of zenoh: the
        callback gets the shared :func:`~.memory.oversize_marker` instead. Without ``keep``, zenoh
        queues the samples for the callback's thread without a bound (a flood that arrives faster
        than the callback takes it stays resident meanwhile); with it, they wait in zenoh's
        ``RingChannel(keep)`` (the oldest dropped when full) and a thread of ours drains it."""
        marker = None if max_bytes is None else oversize_marker(max_bytes)

        def on_sample(sample: Any) -> None:
            payload = sample.payload
            if marker is not None and len(payload) > len(marker) - 1:
                callback(str(sample.key_expr), marker)
            else:
                callback(str(sample.key_expr), payload.to_bytes())

        if keep is None:
            self._entities.append(self.session.declare_subscriber(key_expr, on_sample))
            return
        sub = self.session.declare_subscriber(key_expr, self._zenoh.handlers.RingChannel(keep))

        def drain() -> None:  # ends when the subscriber is undeclared or the session closed
            for sample in sub:
                try:
                    on_sample(sample)
                except Exception:  # one bad sample must not end the subscription
                    log.exception("subscriber %s: callback failed", key_expr)

        thread = threading.Thread(target=drain, name=f"ring {key_expr}", daemon=True)
        thread.start()
        self._drains.append(thread)
        self._entities.append(sub)

    def declare_token(self, key: str) -> None:
        self._entities.append(self.session.liveliness().declare_token(key))

    def watch_tokens(self, key_expr: str, callback: TokenCallback) -> None:
        put = self._zenoh.SampleKind.PUT

        def on_sample(sample: Any) -> None:
            callback(str(sample.key_expr), sample.kind == put)

        sub = self.session.liveliness().declare_subscriber(key_expr, on_sample, history=True)
        self._entities.append(sub)

    def token_live(self, key: str, timeout_s: float = 1.0) -> bool:
        """Whether some session holds a liveliness token on ``key`` (a liveliness query; ask before
        declaring one of this session's own, which would answer too)."""
        return any(reply.ok is not None for reply in self.session.liveliness().get(key, timeout=timeout_s))

    def live_tokens(self, key_expr: str, timeout_s: float = 1.0) -> list[str]:
        """The keys of the liveliness tokens matching ``key_expr`` now (a liveliness query)."""
        keys = []
        for reply in self.session.liveliness().get(key_expr, timeout=timeout_s):
            if reply.ok is not None:
                keys.append(str(reply.ok.key_expr))
        return keys

    def serve(self, key: str, handler: Handler) -> None:
        def on_query(query: Any) -> None:
            reply = handler()
            if reply is not None:
                query.reply(key, reply)

        self._entities.append(self.session.declare_queryable(key, on_query))

    def fetch(self, key_expr: str, timeout_s: float = 1.0) -> list[bytes]:
        out = []
        for reply in self.session.get(key_expr, timeout=timeout_s):
            if reply.ok is not None:
                out.append(reply.ok.payload.to_bytes())
        return out

    def close(self) -> None:
        """Undeclare everything, close the session (a live subscriber would block exit), and wait
        (up to :data:`DRAIN_JOIN_S` each) for the ring subscriptions' threads to end. Their
        receive wakes in zenoh's code with the GIL released; one still waking while the
        interpreter finalizes is ended inside that code, and the process aborts ("FATAL:
        exception not rethrown", SIGABRT) instead of exiting with its code."""
        if self.closed:
            return
        self.closed = True
        for ent in [*self._entities, *self._publishers.values()]:
            try:
                ent.undeclare()
            except Exception:  # already gone with the session
                pass
        self._entities.clear()
        self._publishers.clear()
        self.session.close()
        for thread in self._drains:
            if thread is not threading.current_thread():
                thread.join(DRAIN_JOIN_S)
        self._drains.clear()
