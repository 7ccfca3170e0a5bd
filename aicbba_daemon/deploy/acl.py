"""The router's ``access_control`` block for a swarm's identities: default deny, a rule per key family.

Subjects are certificate common names (mutual TLS): one per agent id and ``orchestrator``. Flows
are seen from the router: ``ingress`` is what a session sends to the router, ``egress`` what the
router forwards to it. Under default deny both sides of every exchange need a rule: a put is let
in from its publisher and let out to each subscriber; a query goes in from the caller and out to
the queryable, its reply the other way. An agent may:

- put only on its own ``bid/<id>``, ``beat/<id>`` and ``status/<id>`` and hold only its own
  ``alive/<id>`` token and holder tokens ``alive/<id>/<nonce>`` (which only it may ask for);
- subscribe to ``mission``, ``bid/*``, ``beat/*``, ``ask`` and ``assignment``, watch ``alive/*``
  tokens, query ``mission`` (a late joiner fetches it from the orchestrator's queryable);
- put and serve only its own ``plan/<id>`` and serve only its own ``held/<id>``; its robot, using
  the same identity files, reads only that plan and reports on ``progress/<id>`` only;
- put only its own ``join/<id>`` (a newcomer's description) and hear every ``join/*``;
- put only its own ``phase/<id>`` (its improvement-phase bids) and hear every ``phase/*``.

Only ``orchestrator`` may put ``mission``, ``assignment`` and ``ask``, serve the ``mission``
queryable, subscribe to ``status/*`` and ``beat/*``, and read every ``plan/*`` and ``held/*``
(``aicbba swarm status``). Another router holding ``router.pem``
(a router per robot group) relays everything under the prefix: each router enforces the rules on
its own clients. Anything else (a put on another agent's key, a mission from an agent, a
queryable declared by an agent, a delete) matches no rule and is dropped by the router.
"""

from __future__ import annotations

from typing import Any

from ..transport.keys import ROOT

ORCHESTRATOR = "orchestrator"
#: The routers' own identity (``router.pem``): routers relay each other's traffic unfiltered;
#: each one filters its own clients.
ROUTER = "router"
#: Every message kind a rule can name (zenoh 1.x).
ALL_MESSAGES = [
    "put",
    "delete",
    "declare_subscriber",
    "query",
    "declare_queryable",
    "reply",
    "liveliness_token",
    "declare_liveliness_subscriber",
    "liveliness_query",
]


def _rule(rid: str, flows: list[str], messages: list[str], keys: list[str]) -> dict[str, Any]:
    return {"id": rid, "permission": "allow", "flows": flows, "messages": messages, "key_exprs": keys}


def prefix(swarm: str | None) -> str:
    """The key prefix the rules cover: ``aicbba/NAME``, or ``aicbba/*`` (any swarm) without a name."""
    return f"{ROOT}/{swarm or '*'}"


def agent_rules(aid: str, p: str) -> list[dict[str, Any]]:
    """The rules of one agent identity's own keys (what it may publish). The router also tells a
    publisher who subscribes (egress ``declare_subscriber``, of the subscribers' own key
    expressions ``bid/*`` and ``status/*``): without it, zenoh's publisher-side filtering keeps
    the puts in the agent's process."""
    return [
        _rule(f"{aid}-puts-own-bid", ["ingress"], ["put"], [f"{p}/bid/{aid}"]),
        _rule(f"{aid}-learns-bid-subscribers", ["egress"], ["declare_subscriber"], [f"{p}/bid/*"]),
        _rule(f"{aid}-puts-own-status", ["ingress"], ["put"], [f"{p}/status/{aid}"]),
        _rule(f"{aid}-learns-status-subscribers", ["egress"], ["declare_subscriber"], [f"{p}/status/*"]),
        _rule(f"{aid}-puts-own-beat", ["ingress"], ["put"], [f"{p}/beat/{aid}"]),
        _rule(f"{aid}-learns-beat-subscribers", ["egress"], ["declare_subscriber"], [f"{p}/beat/*"]),
        _rule(f"{aid}-holds-own-alive-token", ["ingress"], ["liveliness_token"], [f"{p}/alive/{aid}"]),
        # its daemon's holder token and the look for a twin holding the same id ("One daemon per id")
        _rule(
            f"{aid}-holds-own-holder-token",
            ["ingress"],
            ["liveliness_token", "liveliness_query"],
            [f"{p}/alive/{aid}/*"],
        ),
        _rule(f"{aid}-sees-own-holders", ["egress"], ["liveliness_token", "reply"], [f"{p}/alive/{aid}/*"]),
        # its plan (put and queryable) and the mission it holds (queryable), docs/live.md; its
        # robot, with the same identity files, subscribes to and asks for its own plan only
        _rule(f"{aid}-puts-own-plan", ["ingress"], ["put", "declare_queryable", "reply"], [f"{p}/plan/{aid}"]),
        _rule(f"{aid}-serves-own-plan", ["egress"], ["declare_subscriber", "query"], [f"{p}/plan/*"]),
        _rule(f"{aid}-robot-reads-own-plan", ["ingress"], ["declare_subscriber", "query"], [f"{p}/plan/{aid}"]),
        _rule(f"{aid}-robot-receives-own-plan", ["egress"], ["put", "reply", "declare_queryable"], [f"{p}/plan/{aid}"]),
        _rule(f"{aid}-serves-held-mission", ["ingress"], ["declare_queryable", "reply"], [f"{p}/held/{aid}"]),
        # its robot's progress: put by the robot, heard by its daemon (both this identity)
        _rule(f"{aid}-robot-reports-progress", ["ingress"], ["put", "declare_subscriber"], [f"{p}/progress/{aid}"]),
        _rule(f"{aid}-hears-own-progress", ["egress"], ["put", "declare_subscriber"], [f"{p}/progress/{aid}"]),
        _rule(f"{aid}-answers-held-queries", ["egress"], ["query"], [f"{p}/held/*"]),
        # a newcomer's join with its own description (docs/live.md, "Agents join")
        _rule(f"{aid}-puts-own-join", ["ingress"], ["put"], [f"{p}/join/{aid}"]),
        _rule(f"{aid}-learns-join-subscribers", ["egress"], ["declare_subscriber"], [f"{p}/join/*"]),
        # its improvement-phase bids (docs/protocol.md, "phase")
        _rule(f"{aid}-puts-own-phase", ["ingress"], ["put"], [f"{p}/phase/{aid}"]),
        _rule(f"{aid}-learns-phase-subscribers", ["egress"], ["declare_subscriber"], [f"{p}/phase/*"]),
    ]


def shared_agent_rules(p: str) -> list[dict[str, Any]]:
    """What every agent identity may hear (subscriptions, token watching, mission queries)."""
    return [
        _rule("agents-hear-mission", ["ingress"], ["declare_subscriber", "query"], [f"{p}/mission"]),
        _rule("agents-receive-mission", ["egress"], ["put", "reply", "declare_queryable"], [f"{p}/mission"]),
        _rule("agents-hear-bids", ["ingress"], ["declare_subscriber"], [f"{p}/bid/*"]),
        _rule("agents-receive-bids", ["egress"], ["put"], [f"{p}/bid/*"]),
        _rule("agents-hear-beats", ["ingress"], ["declare_subscriber"], [f"{p}/beat/*"]),
        _rule("agents-receive-beats", ["egress"], ["put"], [f"{p}/beat/*"]),
        _rule("agents-hear-asks", ["ingress"], ["declare_subscriber"], [f"{p}/ask"]),
        _rule("agents-receive-asks", ["egress"], ["put"], [f"{p}/ask"]),
        _rule("agents-hear-assignment", ["ingress"], ["declare_subscriber"], [f"{p}/assignment"]),
        _rule("agents-receive-assignment", ["egress"], ["put"], [f"{p}/assignment"]),
        _rule(
            "agents-watch-alive", ["ingress"], ["declare_liveliness_subscriber", "liveliness_query"], [f"{p}/alive/*"]
        ),
        _rule("agents-see-alive", ["egress"], ["liveliness_token", "reply"], [f"{p}/alive/*"]),
        # a daemon that starts after the orchestrator exited asks a live agent for its mission
        _rule("agents-ask-held", ["ingress"], ["query"], [f"{p}/held/*"]),
        _rule("agents-receive-held", ["egress"], ["reply", "declare_queryable"], [f"{p}/held/*"]),
        _rule("agents-hear-joins", ["ingress"], ["declare_subscriber"], [f"{p}/join/*"]),
        _rule("agents-receive-joins", ["egress"], ["put"], [f"{p}/join/*"]),
        _rule("agents-hear-phase", ["ingress"], ["declare_subscriber"], [f"{p}/phase/*"]),
        _rule("agents-receive-phase", ["egress"], ["put"], [f"{p}/phase/*"]),
    ]


def orchestrator_rules(p: str) -> list[dict[str, Any]]:
    """What the orchestrator identity may do: announce missions and assignments, hear statuses."""
    return [
        _rule("orchestrator-puts-mission", ["ingress"], ["put", "declare_queryable", "reply"], [f"{p}/mission"]),
        _rule("orchestrator-serves-mission", ["egress"], ["query", "declare_subscriber"], [f"{p}/mission"]),
        _rule("orchestrator-puts-assignment", ["ingress"], ["put"], [f"{p}/assignment"]),
        _rule("orchestrator-learns-assignment-subscribers", ["egress"], ["declare_subscriber"], [f"{p}/assignment"]),
        _rule("orchestrator-hears-status", ["ingress"], ["declare_subscriber"], [f"{p}/status/*"]),
        _rule("orchestrator-receives-status", ["egress"], ["put"], [f"{p}/status/*"]),
        _rule("orchestrator-hears-beats", ["ingress"], ["declare_subscriber"], [f"{p}/beat/*"]),
        _rule("orchestrator-receives-beats", ["egress"], ["put"], [f"{p}/beat/*"]),
        _rule("orchestrator-puts-ask", ["ingress"], ["put"], [f"{p}/ask"]),
        _rule("orchestrator-learns-ask-subscribers", ["egress"], ["declare_subscriber"], [f"{p}/ask"]),
        _rule(
            "orchestrator-watches-alive",
            ["ingress"],
            ["declare_liveliness_subscriber", "liveliness_query"],
            [f"{p}/alive/*"],
        ),
        _rule("orchestrator-sees-alive", ["egress"], ["liveliness_token", "reply"], [f"{p}/alive/*"]),
        # the live view (``swarm status``): every plan, and the mission from an agent that holds it
        *[
            rule
            for fam in ("plan", "held")
            for rule in (
                _rule(f"orchestrator-reads-{fam}", ["ingress"], ["declare_subscriber", "query"], [f"{p}/{fam}/*"]),
                _rule(
                    f"orchestrator-receives-{fam}", ["egress"], ["put", "reply", "declare_queryable"], [f"{p}/{fam}/*"]
                ),
            )
        ],
    ]


def access_control(agent_ids: list[str], swarm: str | None = None) -> dict[str, Any]:
    """The ``access_control`` block: default deny, the rules above, subjects by certificate CN."""
    p = prefix(swarm)
    rules, subjects, policies = [], [], []
    for aid in agent_ids:
        own = agent_rules(aid, p)
        rules += own
        subjects.append({"id": aid, "cert_common_names": [aid]})
        policies.append({"id": f"{aid}-own-keys", "rules": [r["id"] for r in own], "subjects": [aid]})
    shared = shared_agent_rules(p)
    rules += shared
    policies.append({"id": "agents-listen", "rules": [r["id"] for r in shared], "subjects": list(agent_ids)})
    orch = orchestrator_rules(p)
    rules += orch
    subjects.append({"id": ORCHESTRATOR, "cert_common_names": [ORCHESTRATOR]})
    policies.append({"id": "orchestrator", "rules": [r["id"] for r in orch], "subjects": [ORCHESTRATOR]})
    rules.append(_rule("routers-relay", ["ingress", "egress"], ALL_MESSAGES, [f"{p}/**"]))
    subjects.append({"id": ROUTER, "cert_common_names": [ROUTER]})
    policies.append({"id": "routers", "rules": ["routers-relay"], "subjects": [ROUTER]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects, "policies": policies}
