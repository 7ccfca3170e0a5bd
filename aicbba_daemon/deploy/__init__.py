"""Deployment identities and configs: ``aicbba deploy init`` (a CA, per-agent certificates, a
router config with mutual TLS and access control, one client config per identity).

Needs the optional ``cryptography`` package (``pip install ".[deploy]"`` in the aicbba checkout); imports only
:mod:`aicbba_daemon.transport` below it, never the daemons or the CLI.
"""

from .acl import ORCHESTRATOR, access_control
from .init import init, parse_agents, parse_endpoint, plan, write

__all__ = ["ORCHESTRATOR", "access_control", "init", "parse_agents", "parse_endpoint", "plan", "write"]
