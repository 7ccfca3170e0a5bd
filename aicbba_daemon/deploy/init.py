"""``aicbba deploy init``: a CA, one identity per agent and for the orchestrator, zenoh configs.

``DIR/ca.pem`` (and ``ca.key``, to issue more identities later: keep it off the robots),
``DIR/router.pem``/``router.key`` (subjectAltName = the endpoint's host and any
``--router-name``: every router of the deployment may share it), and for every agent id
and ``orchestrator``: ``DIR/<id>.pem``, ``DIR/<id>.key`` (v3, CN = id, subjectAltName = id) and
``DIR/<id>.json5`` (client mode, connects to the endpoint, mutual TLS with its own certificate);
``DIR/router.json5`` listens on the endpoint with mutual TLS and the access control of
:mod:`.acl`. Every config also carries the memory settings of our sessions (docs/daemon.md,
"Memory"). Paths inside the configs are relative: aicbba resolves them against the config
file's folder, so the folder can be moved or mounted anywhere whole.
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..transport.keys import check_chunk
from ..transport.zenoh_transport import RX_MAX_MESSAGE_BYTES, TX_QUEUE_DATA
from .acl import ORCHESTRATOR, ROUTER, access_control
from .certs import issue, make_ca

RESERVED = (ORCHESTRATOR, ROUTER, "ca")
_ENDPOINT = re.compile(r"^tls/(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9.\-_]+):(\d{1,5})$")


def parse_endpoint(endpoint: str) -> tuple[str, int]:
    """``tls/HOST:PORT`` -> (HOST, PORT); a ValueError naming ``endpoint`` otherwise."""
    m = _ENDPOINT.match(endpoint or "")
    if not m or not 0 < int(m.group(2)) < 65536:
        raise ValueError(f"endpoint: expected tls/HOST:PORT with a port in 1..65535 (got '{endpoint}')")
    return m.group(1).strip("[]"), int(m.group(2))


def parse_agents(text: str) -> list[str]:
    """``a0,a1,...`` -> the ids, each a valid key chunk, distinct, none reserved."""
    ids = [a.strip() for a in (text or "").split(",") if a.strip()]
    if not ids:
        raise ValueError("agents: give at least one agent id (a0,a1,...)")
    for aid in ids:
        check_chunk(aid, "agents")
        if aid in RESERVED:
            raise ValueError(f"agents: '{aid}' is reserved (names used: {', '.join(RESERVED)})")
    dup = sorted({a for a in ids if ids.count(a) > 1})
    if dup:
        raise ValueError(f"agents: '{dup[0]}' is given twice")
    return ids


def _tls(role: str, ident: str) -> dict[str, Any]:
    """TLS settings; a router also connects with its own certificate (to another router)."""
    sides = ("listen", "connect") if role == "router" else ("connect",)
    out: dict[str, Any] = {"root_ca_certificate": "ca.pem"}
    for side in sides:
        out.update({f"{side}_private_key": f"{ident}.key", f"{side}_certificate": f"{ident}.pem"})
    return {**out, "enable_mtls": True}


def _transport(role: str, ident: str) -> dict[str, Any]:
    """The ``transport`` block: TLS, and the memory settings our sessions apply anyway (written out
    for a zenohd or another zenoh program reading the file; docs/daemon.md, "Memory"): no shared
    memory, reassembled messages bounded, 16 data batches queued per link."""
    link = {
        "tls": _tls(role, ident),
        "rx": {"max_message_size": RX_MAX_MESSAGE_BYTES},
        "tx": {"queue": {"size": {"data": TX_QUEUE_DATA}}},
    }
    return {"link": link, "shared_memory": {"enabled": False}}


def router_config(endpoint: str, agent_ids: list[str], swarm: str | None) -> dict[str, Any]:
    """The router's zenoh config: listen on ``endpoint``, mutual TLS, access control."""
    return {
        "mode": "router",
        "listen": {"endpoints": [endpoint]},
        "scouting": {"multicast": {"enabled": False}},
        "transport": _transport("router", ROUTER),
        "access_control": access_control(agent_ids, swarm),
    }


def client_config(endpoint: str, ident: str) -> dict[str, Any]:
    """A client's zenoh config: connect to ``endpoint`` with identity ``ident``'s certificate."""
    return {
        "mode": "client",
        "connect": {"endpoints": [endpoint]},
        "scouting": {"multicast": {"enabled": False}},
        "transport": _transport("client", ident),
    }


@dataclass(frozen=True)
class Plan:
    """What ``deploy init`` writes: file name -> (bytes, private?)."""

    out: Path
    files: dict[str, tuple[bytes, bool]]


def _json5(header: str, conf: dict[str, Any]) -> bytes:
    return (
        f"// {header}\n// Written by `aicbba deploy init`; paths are relative to this file's folder.\n"
        + json.dumps(conf, indent=2)
        + "\n"
    ).encode()


def plan(
    agent_ids: list[str],
    endpoint: str,
    out: Path | str,
    swarm: str | None = None,
    days: int = 365,
    router_names: tuple[str, ...] = (),
) -> Plan:
    """Generate every key, certificate and config in memory (nothing written yet).
    ``router_names``: more host names or addresses of routers sharing ``router.pem``."""
    host, _ = parse_endpoint(endpoint)
    for name in router_names:
        if not re.match(r"^[A-Za-z0-9.\-_:]{1,253}$", name):
            raise ValueError(f"router-name: '{name}' is not a host name or address")
    if swarm is not None:
        check_chunk(swarm, "swarm")
    if not 1 <= days <= 36500:
        raise ValueError(f"days: must be in 1..36500 (got {days})")
    ca = make_ca(days=max(days, 3650))
    files: dict[str, tuple[bytes, bool]] = {"ca.pem": (ca.cert_pem, False), "ca.key": (ca.key_pem, True)}
    router = issue(ca, ROUTER, list(dict.fromkeys([host, *router_names, ROUTER])), days)
    files.update({"router.pem": (router.cert_pem, False), "router.key": (router.key_pem, True)})
    where = f"swarm {swarm}" if swarm else "any swarm"
    files["router.json5"] = (
        _json5(
            f"aicbba router -c router.json5: mutual TLS on {endpoint}, access control for {where}",
            router_config(endpoint, agent_ids, swarm),
        ),
        False,
    )
    for ident in [*agent_ids, ORCHESTRATOR]:
        leaf = issue(ca, ident, [ident], days)
        files[f"{ident}.pem"] = (leaf.cert_pem, False)
        files[f"{ident}.key"] = (leaf.key_pem, True)
        files[f"{ident}.json5"] = (
            _json5(f"identity {ident}: client of {endpoint}", client_config(endpoint, ident)),
            False,
        )
    return Plan(Path(out), files)


def existing(p: Plan) -> list[str]:
    """The planned files that already exist in the output folder."""
    return sorted(name for name in p.files if (p.out / name).exists())


def write(p: Plan, force: bool = False) -> list[Path]:
    """Write the plan; refuse (ValueError naming a file) if any exists unless ``force``.
    Keys are written mode 0600, the rest 0644."""
    if p.out.exists() and not p.out.is_dir():
        raise ValueError(f"out: '{p.out}' exists and is not a directory")
    clash = existing(p) if p.out.exists() else []
    if clash and not force:
        more = f" (and {len(clash) - 1} more of its files)" if len(clash) > 1 else ""
        raise ValueError(f"out: {p.out / clash[0]} already exists{more}; use --force to overwrite")
    p.out.mkdir(parents=True, exist_ok=True)
    written = []
    for name, (data, private) in p.files.items():
        path = p.out / name
        tmp = path.with_name(f".{name}.tmp")
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600 if private else 0o644)
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.chmod(tmp, 0o600 if private else 0o644)
        os.replace(tmp, path)
        written.append(path)
    return written


def init(
    agent_ids: list[str],
    endpoint: str,
    out: Path | str,
    swarm: str | None = None,
    days: int = 365,
    force: bool = False,
    router_names: tuple[str, ...] = (),
) -> dict[str, Any]:
    """Plan and write; the summary (identities, files, the commands that use them)."""
    p = plan(agent_ids, endpoint, out, swarm, days, router_names)
    write(p, force)
    d = str(p.out)
    sw = f" --swarm {swarm}" if swarm else " --swarm NAME"
    return {
        "out": d,
        "endpoint": endpoint,
        "swarm": swarm,
        "identities": [*agent_ids, ORCHESTRATOR],
        "files": sorted(p.files),
        "commands": {
            "router": f"aicbba router -c {d}/router.json5",
            "agent": f"aicbba agent --id ID -c {d}/ID.json5{sw}",
            "orchestrator": f"aicbba swarm run FILE --no-spawn -c {d}/orchestrator.json5{sw}",
        },
    }
