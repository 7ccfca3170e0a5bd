"""Zenoh's errors as one clean line, and what a failed TLS connection was refused for.

Zenoh's messages carry Rust source paths (``at /root/.cargo/.../endpoint.rs:615.``), debug
wrappers (``Json5Err(Message { msg: "...", location: ... })``) and multi-line parser reports;
:func:`one_line` keeps the reason. Before a session opens, :func:`missing_files` names a TLS
key or certificate that a config file points to but that does not exist (zenoh would retry
until its connect timeout and then say only ``Timeout!``). After a TLS connection failed,
:func:`tls_refusal` repeats the handshake with Python's ``ssl`` and the same files to say which
side refused whom (another CA, a certificate the router does not accept, a name mismatch).
"""

from __future__ import annotations

import json
import os
import re
import socket
import ssl
from collections.abc import Callable, Iterable

_SOURCE = re.compile(r"\s+at\s+\S+\.rs:\d+(:\d+)?\.?")
_JSON5_MSG = re.compile(
    r'Json5Err\(Message \{ msg: "(.*?)", location: (?:None|Some\(Location \{[^}]*\}\))\s*\}\)', re.S
)
_PEST = re.compile(r"-->\s*(\d+):(\d+).*?=\s*([^\n]*)", re.S)
_TLS_ENDPOINT = re.compile(r"^tls/(\[[0-9A-Fa-f:.]+\]|[^:/?#\[\]]+):(\d+)")
PROBE_TIMEOUT_S = 3.0


def one_line(message: object) -> str:
    """``message`` without Rust source paths, debug wrappers or parser art, on one line."""
    text = str(message)
    text = _JSON5_MSG.sub(lambda m: m.group(1), text)
    pest = _PEST.search(text)
    if pest:
        head = text[: text.find("-->")].rstrip(" (:")
        text = (head + ": " if head else "") + f"line {pest.group(1)} column {pest.group(2)}: {pest.group(3)}"
    text = _SOURCE.sub("", text)
    return re.sub(r"\s+", " ", text).strip().rstrip(".")


def missing_files(get: Callable[[str], object], keys: Iterable[str], config: str) -> str | None:
    """The first file that key ``k`` of the config (``get(k)``: a JSON text or None) names but
    that is not a readable file, as ``config: <key> names FILE (in CONFIG): problem``."""
    for key in keys:
        try:
            value = json.loads(str(get(key)))
        except Exception:  # unset, or a key this zenoh version does not know
            continue
        if not isinstance(value, str) or not value:
            continue
        if not os.path.isfile(value):
            problem = "is a directory" if os.path.isdir(value) else "no such file"
            return f"config: {key.rsplit('/', 1)[-1]} {value} (in {config}): {problem}"
        if not os.access(value, os.R_OK):
            return f"config: {key.rsplit('/', 1)[-1]} {value} (in {config}): not readable by this user"
    return None


def tls_refusal(endpoint: str, ca: str | None, cert: str | None, key: str | None) -> str | None:
    """Why a TLS handshake with ``endpoint`` (``tls/HOST:PORT``) fails with these files, or None
    when it succeeds or cannot be tried (no such endpoint, nothing listening, files unusable)."""
    m = _TLS_ENDPOINT.match(endpoint)
    if not m or not ca:
        return None
    host, port = m.group(1).strip("[]"), int(m.group(2))
    ctx = ssl.SSLContext(ssl.PROTOCOL_TLS_CLIENT)
    try:
        ctx.load_verify_locations(ca)
        if cert and key:
            ctx.load_cert_chain(cert, key)
    except (OSError, ssl.SSLError) as exc:
        return f"the TLS files do not load ({getattr(exc, 'reason', None) or exc})"
    try:
        with socket.create_connection((host, port), timeout=PROBE_TIMEOUT_S) as raw:
            with ctx.wrap_socket(raw, server_hostname=host) as tls:
                tls.settimeout(PROBE_TIMEOUT_S)
                try:  # TLS 1.3: the router judges our certificate after the handshake
                    tls.recv(1)
                except TimeoutError:
                    return None
    except ssl.SSLCertVerificationError as exc:
        return f"the router's certificate is refused by {os.path.basename(ca)}: {exc.verify_message}"
    except ssl.SSLError as exc:
        reason = (exc.reason or str(exc)).lower().replace("_", " ")
        return f"the router refused this identity's certificate ({reason})"
    except OSError:
        return None
    return None
