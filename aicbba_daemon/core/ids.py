"""The one rule for names that become key chunks and file names: agent ids and swarm names.

An agent id is the last chunk of its keys (``aicbba/<swarm>/bid/<id>``, docs/protocol.md) and
the stem of its identity files (``<id>.pem``, ``<id>.json5``), so it must be a plain chunk:
1-128 characters of ``A-Z a-z 0-9 _ . - @``, starting with a letter, a digit or ``_``. That
keeps out what Zenoh reads specially (``*``, ``$*``, ``#``, ``?``, ``/``, and chunks starting
with ``@``, which are verbatim and never match ``alive/*``), whitespace, and file names such
as ``.``, ``..`` or ``-x``. The scenario validator, the agent daemon, ``swarm run`` and
``deploy init`` all apply this rule (pure: the standard library only).
"""

from __future__ import annotations

import re

MAX_CHUNK = 128
_CHUNK = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.\-@]{0,127}")
RULE = "1-128 characters of A-Z a-z 0-9 _ . - @, starting with a letter, a digit or _"


def chunk_problem(value: object) -> str | None:
    """Why ``value`` cannot be an id or swarm name (None when it can)."""
    if not isinstance(value, str) or not _CHUNK.fullmatch(value):
        return f"{value!r} must be {RULE}"
    return None
