"""``aicbba deploy init``: what it writes (v3 certificates, configs, access control) and what it refuses."""

from __future__ import annotations

import json
import stat
import subprocess
import sys

import pytest
import zenoh
from cryptography import x509
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from aicbba_daemon.deploy import access_control, init, parse_agents, parse_endpoint

IDS = ["a0", "a1", "a2"]


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    out = tmp_path_factory.mktemp("ids")
    return out, init(IDS, "tls/127.0.0.1:7447", out, swarm="fleet")


def load(path) -> x509.Certificate:
    return x509.load_pem_x509_certificate(path.read_bytes())


def test_every_identity_has_a_v3_certificate_signed_by_the_ca(made):
    """CN = id, subjectAltName set, client and server use, signature by the CA's key; keys 0600."""
    out, summary = made
    ca = load(out / "ca.pem")
    assert ca.extensions.get_extension_for_class(x509.BasicConstraints).value.ca
    assert summary["identities"] == [*IDS, "orchestrator"]
    for ident in [*IDS, "orchestrator", "router"]:
        cert = load(out / f"{ident}.pem")
        assert cert.version == x509.Version.v3
        assert cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value == ident
        san = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
        assert ident in san.get_values_for_type(x509.DNSName)
        eku = cert.extensions.get_extension_for_class(x509.ExtendedKeyUsage).value
        assert ExtendedKeyUsageOID.CLIENT_AUTH in eku and ExtendedKeyUsageOID.SERVER_AUTH in eku
        assert not cert.extensions.get_extension_for_class(x509.BasicConstraints).value.ca
        cert.verify_directly_issued_by(ca)
        assert stat.S_IMODE((out / f"{ident}.key").stat().st_mode) == 0o600
    router_san = load(out / "router.pem").extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert [str(ip) for ip in router_san.get_values_for_type(x509.IPAddress)] == ["127.0.0.1"]


def test_router_names_join_the_router_certificate(tmp_path):
    init(["a0"], "tls/r0.lan:7447", tmp_path, router_names=("r1.lan", "10.0.0.2"))
    san = load(tmp_path / "router.pem").extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert san.get_values_for_type(x509.DNSName) == ["r0.lan", "r1.lan", "router"]
    assert [str(ip) for ip in san.get_values_for_type(x509.IPAddress)] == ["10.0.0.2"]


def test_configs_are_zenoh_configs_with_mtls_and_default_deny(made):
    """router.json5 listens on the endpoint with mutual TLS and default-deny access control; each
    identity's config connects to it with its own certificate."""
    out, _ = made
    router = json.loads((out / "router.json5").read_text().split("\n", 2)[2])
    assert router["listen"]["endpoints"] == ["tls/127.0.0.1:7447"]
    assert router["transport"]["link"]["tls"]["enable_mtls"] is True
    acl = router["access_control"]
    assert acl["enabled"] and acl["default_permission"] == "deny"
    zenoh.Config.from_file(str(out / "router.json5"))
    for ident in [*IDS, "orchestrator"]:
        conf = zenoh.Config.from_file(str(out / f"{ident}.json5"))
        assert json.loads(conf.get_json("mode")) == "client"
        assert json.loads(conf.get_json("connect/endpoints")) == ["tls/127.0.0.1:7447"]
        assert json.loads(conf.get_json("transport/link/tls/connect_certificate")) == f"{ident}.pem"


def test_configs_carry_the_memory_settings(made):
    """Every file says itself what our sessions apply anyway (docs/daemon.md, "Memory"), for zenoh
    programs other than ours: no shared memory (its pools took an agent from 54 to 224 MB over TLS),
    reassembled messages bounded to 2 MiB, 16 data batches per link."""
    out, _ = made
    for name in ["router", *IDS, "orchestrator"]:
        conf = zenoh.Config.from_file(str(out / f"{name}.json5"))
        assert json.loads(conf.get_json("transport/shared_memory/enabled")) is False, name
        assert json.loads(conf.get_json("transport/link/rx/max_message_size")) == 2 * 1024 * 1024, name
        assert json.loads(conf.get_json("transport/link/tx/queue/size/data")) == 16, name


def test_rules_give_each_agent_only_its_own_keys():
    """One rule per key family; agent a1's puts cover bid/a1, beat/a1, status/a1, plan/a1, progress/a1,
    join/a1 and phase/a1 only (a1's identity cannot put phase/a2); only the orchestrator's rules name
    mission, assignment and ask puts; only the routers' identity relays all."""
    acl = access_control(IDS, "fleet")
    rules = {r["id"]: r for r in acl["rules"]}
    policy = {p["id"]: p for p in acl["policies"]}
    a1_puts = [
        k
        for rid in policy["a1-own-keys"]["rules"]
        for k in rules[rid]["key_exprs"]
        if "put" in rules[rid]["messages"] and "ingress" in rules[rid]["flows"]
    ]
    assert sorted(a1_puts) == [
        f"aicbba/fleet/{f}/a1" for f in ("beat", "bid", "join", "phase", "plan", "progress", "status")
    ]
    assert "aicbba/fleet/phase/a2" not in a1_puts
    assert policy["routers"]["subjects"] == ["router"] and policy["routers"]["rules"] == ["routers-relay"]
    ingress_puts = {
        k
        for r in acl["rules"]
        if "put" in r["messages"] and "ingress" in r["flows"] and r["id"] != "routers-relay"
        for k in r["key_exprs"]
    }
    orch = {
        k
        for rid in policy["orchestrator"]["rules"]
        for k in rules[rid]["key_exprs"]
        if "put" in rules[rid]["messages"] and "ingress" in rules[rid]["flows"]
    }
    assert orch == {"aicbba/fleet/mission", "aicbba/fleet/assignment", "aicbba/fleet/ask"}
    own = ("bid", "beat", "status", "plan", "progress", "join", "phase")
    assert ingress_puts - orch == {f"aicbba/fleet/{f}/{a}" for a in IDS for f in own}
    replies = {k for r in acl["rules"] if "reply" in r["messages"] and "ingress" in r["flows"] for k in r["key_exprs"]}
    assert replies - {"aicbba/fleet/**", "aicbba/fleet/mission"} == {
        f"aicbba/fleet/{f}/{a}" for a in IDS for f in ("plan", "held")
    }  # an agent answers queries on its own plan and held mission only
    assert all(len(r["key_exprs"]) == 1 for r in acl["rules"])
    assert access_control(IDS)["rules"][0]["key_exprs"] == ["aicbba/*/bid/a0"]


@pytest.mark.parametrize("endpoint", ["tcp/h:7447", "tls/h", "tls/h:0", "tls/h:70000", "tls/:1", "h:7447"])
def test_bad_endpoints_are_refused(endpoint):
    with pytest.raises(ValueError, match="^endpoint: "):
        parse_endpoint(endpoint)


def test_endpoints_parse():
    assert parse_endpoint("tls/[::1]:7447") == ("::1", 7447)
    assert parse_endpoint("tls/router.lan:1") == ("router.lan", 1)


@pytest.mark.parametrize(
    "agents, problem",
    [
        ("", "at least one"),
        ("a0,a0", "twice"),
        ("a0,router", "reserved"),
        ("a0,a/1", "must be"),
        ("orchestrator", "reserved"),
    ],
)
def test_bad_agent_lists_are_refused(agents, problem):
    with pytest.raises(ValueError, match=problem):
        parse_agents(agents)


def run_cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "aicbba_cli.main", "deploy", "init", *args], capture_output=True, text=True, timeout=60
    )


def test_cli_refuses_to_overwrite_without_force(tmp_path):
    """A second init into the same folder exits 2 with one line and leaves the files; --force rewrites."""
    args = ["--agents", "a0,a1", "--endpoint", "tls/127.0.0.1:7447", "--out", str(tmp_path), "--json"]
    first = run_cli(*args)
    assert first.returncode == 0, first.stderr
    summary = json.loads(first.stdout)
    assert sorted(p.name for p in tmp_path.iterdir()) == summary["files"]
    before = (tmp_path / "a0.pem").read_bytes()
    again = run_cli(*args)
    assert again.returncode == 2 and again.stderr.count("\n") == 1
    assert again.stderr.startswith("error: --out: ") and "--force" in again.stderr
    assert (tmp_path / "a0.pem").read_bytes() == before
    forced = run_cli(*args, "--force")
    assert forced.returncode == 0 and (tmp_path / "a0.pem").read_bytes() != before


@pytest.mark.parametrize(
    "args, option",
    [
        (["--agents", "a0", "--endpoint", "tcp/h:1"], "--endpoint"),
        (["--agents", "a0,a0", "--endpoint", "tls/h:1"], "--agents"),
        (["--agents", "a0", "--endpoint", "tls/h:1", "--swarm", "a b"], "--swarm"),
    ],
)
def test_cli_errors_are_one_line(tmp_path, args, option):
    res = run_cli(*args, "--out", str(tmp_path / "x"))
    assert res.returncode == 2 and res.stderr.count("\n") == 1 and res.stderr.startswith(f"error: {option}: ")
    assert not (tmp_path / "x").exists()


def test_keys_are_ecdsa_p256(made):
    from cryptography.hazmat.primitives.serialization import load_pem_private_key

    out, _ = made
    key = load_pem_private_key((out / "a0.key").read_bytes(), None)
    assert isinstance(key, ec.EllipticCurvePrivateKey) and key.curve.name == "secp256r1"
    assert key.public_key() == load(out / "a0.pem").public_key()


def test_deploy_package_sits_below_the_daemons_and_the_cli():
    """aicbba_daemon.deploy imports only transport/ of the project (static check), and importing it
    loads neither the daemons, the CLI, zenoh nor torch."""
    import ast
    from pathlib import Path

    pkg = Path(__file__).resolve().parents[2] / "aicbba_daemon" / "deploy"
    for f in pkg.glob("*.py"):
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level >= 2:
                assert (node.module or "").startswith("transport"), f"{f.name}: from {'.' * node.level}{node.module}"
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                names = [a.name for a in node.names] if isinstance(node, ast.Import) else [node.module or ""]
                assert not any(
                    n.split(".")[0] in ("aicbba_cli", "torch") or n.startswith("aicbba_daemon.daemon") for n in names
                ), f.name
    code = (
        "import sys, aicbba_daemon.deploy; bad = [m for m in sys.modules if m.split('.')[0] in "
        "('zenoh', 'torch', 'aicbba_cli') or m.startswith('aicbba_daemon.daemon')]; print(bad); sys.exit(bool(bad))"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stdout + res.stderr
