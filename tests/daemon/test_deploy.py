"""The deployment files are real: compose commands parse, zenoh samples load, user/password works."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import pytest
import yaml
import zenoh
from listening import on_free_port, router_process  # tests/daemon is on sys.path (pytest prepend)

from aicbba_daemon.daemon import entry
from aicbba_daemon.daemon.config import tomllib  # tomli on Python 3.10
from aicbba_daemon.transport.zenoh_transport import ZenohOptions, ZenohTransport, build_config

DEPLOY = Path(__file__).resolve().parents[2] / "deploy"
USRPWD_ROUTER = "deploy/zenoh/router-usrpwd.json5"  # relative to the repository root


def test_compose_agents_parse_with_the_daemon_flags():
    """Every agent service's command is a valid agent config; the ids are the default scenario's."""
    from aicbba_daemon.core.generate import default_scenario_path
    from aicbba_daemon.core.validate import load_scenario

    services = yaml.safe_load((DEPLOY / "docker-compose.yml").read_text())["services"]
    agents = {
        name: s for name, s in services.items() if s.get("entrypoint", [None])[-1:] == ["aicbba_daemon.daemon.entry"]
    }
    ids = {entry.build_config(entry.parser().parse_args(s["command"])).id for s in agents.values()}
    assert ids == set(load_scenario(default_scenario_path()).agent_ids)
    assert "--no-spawn" in services["orchestrator"]["command"]


def test_compose_mounts_each_container_only_its_own_identity(tmp_path):
    """The compose file's mounts are files ``deploy init --endpoint tls/router:7447`` writes; each
    container gets ca.pem and its own certificate, key and config, and its -c names that config."""
    from aicbba_daemon.deploy import init

    services = yaml.safe_load((DEPLOY / "docker-compose.yml").read_text())["services"]
    written = set(
        init([s for s in services if s not in ("router", "orchestrator")], "tls/router:7447", tmp_path, swarm="fleet")[
            "files"
        ]
    )
    for name, svc in services.items():
        mounts = {v.split(":")[0].removeprefix("./identities/"): v.split(":")[1] for v in svc["volumes"]}
        assert set(mounts) == {"ca.pem", f"{name}.pem", f"{name}.key", f"{name}.json5"} and set(mounts) <= written
        cmd = svc["command"]
        assert mounts[f"{name}.json5"] == cmd[cmd.index("-c") + 1]
        assert "--swarm" not in cmd or cmd[cmd.index("--swarm") + 1] == "fleet"
    assert json.loads((tmp_path / "a0.json5").read_text().split("\n", 2)[2])["connect"]["endpoints"] == [
        "tls/router:7447"
    ]


@pytest.mark.parametrize("name", ["router-usrpwd", "agent-usrpwd", "router-tls", "agent-tls"])
def test_zenoh_samples_load(name):
    """The sample zenoh config files are valid JSON5 zenoh configs."""
    zenoh.Config.from_file(str(DEPLOY / "zenoh" / f"{name}.json5"))


@pytest.mark.zenoh
def test_usrpwd_sample_admits_the_right_password_only(tmp_path, monkeypatch):
    """Router and agent samples on loopback, run from another folder (the dictionary file resolves
    against the config file's folder): the listed password connects, a wrong one is refused."""
    monkeypatch.chdir(tmp_path)
    router, ep = on_free_port(
        lambda ep: ZenohTransport.open(
            ZenohOptions(config=str(DEPLOY / "zenoh" / "router-usrpwd.json5"), listen=(ep,)), default_mode="router"
        )
    )
    agent_conf = str(DEPLOY / "zenoh" / "agent-usrpwd.json5")
    try:
        ok = ZenohTransport.open(ZenohOptions(config=agent_conf, connect=(ep,), cfg=("connect/timeout_ms:3000",)))
        assert ok.session.info.routers_zid()
        ok.close()
        with pytest.raises(ConnectionError):
            ZenohTransport.open(
                ZenohOptions(
                    config=agent_conf,
                    connect=(ep,),
                    cfg=("connect/timeout_ms:1000", 'transport/auth/usrpwd/password:"wrong"'),
                )
            )
    finally:
        router.close()


def test_relative_paths_resolve_against_the_config_folder(tmp_path, monkeypatch):
    """Every relative file path of a config is made absolute under the file's folder; absolute
    ones, and paths given by --cfg, stay as they are."""
    conf_dir = tmp_path / "conf"
    conf_dir.mkdir()
    (conf_dir / "c.json5").write_text("""{ transport: { auth: { usrpwd: { dictionary_file: "creds.txt" } },
        link: { tls: { root_ca_certificate: "sub/ca.pem", connect_certificate: "/abs/a.pem" } } } }""")
    monkeypatch.chdir(tmp_path)
    conf = build_config(ZenohOptions(config="conf/c.json5"))
    get = lambda key: json.loads(conf.get_json(key))  # noqa: E731
    assert get("transport/auth/usrpwd/dictionary_file") == str(conf_dir / "creds.txt")
    assert get("transport/link/tls/root_ca_certificate") == str(conf_dir / "sub" / "ca.pem")
    assert get("transport/link/tls/connect_certificate") == "/abs/a.pem"
    conf = build_config(ZenohOptions(config="conf/c.json5", cfg=('transport/link/tls/root_ca_certificate:"x.pem"',)))
    assert get("transport/link/tls/root_ca_certificate") == "x.pem"


def test_flags_override_the_file_and_cfg_overrides_flags(tmp_path):
    """zenoh's precedence: file, then -m/-e/-l/--no-multicast-scouting, then --cfg."""
    f = tmp_path / "z.json5"
    f.write_text("""{ mode: "peer", connect: { endpoints: ["tcp/10.0.0.1:7447"] },
        listen: { endpoints: ["tcp/10.0.0.1:7448"] }, scouting: { multicast: { enabled: true } } }""")
    get = lambda conf, key: json.loads(conf.get_json(key))  # noqa: E731
    plain = build_config(ZenohOptions(config=str(f)))
    assert get(plain, "mode") == "peer" and get(plain, "connect/endpoints") == ["tcp/10.0.0.1:7447"]
    assert get(plain, "scouting/multicast/enabled") is True
    flagged = build_config(
        ZenohOptions(
            config=str(f),
            mode="client",
            connect=("tcp/127.0.0.1:1",),
            listen=("tcp/127.0.0.1:2",),
            no_multicast_scouting=True,
            cfg=('connect/endpoints:["tcp/127.0.0.1:3"]',),
        )
    )
    assert get(flagged, "mode") == "client" and get(flagged, "listen/endpoints") == ["tcp/127.0.0.1:2"]
    assert get(flagged, "connect/endpoints") == ["tcp/127.0.0.1:3"]
    assert get(flagged, "scouting/multicast/enabled") is False
    assert get(flagged, "connect/timeout_ms") == 10_000  # our client default, when neither sets it


def test_links_queue_16_data_batches_unless_a_file_or_cfg_says_otherwise(tmp_path):
    """zenoh's default of 2 batches collapsed 50-agent swarms (half of all bids dropped): every
    session we build queues 16; a config file's own non-default value and ``--cfg`` win."""
    key = "transport/link/tx/queue/size/data"
    get = lambda conf: json.loads(conf.get_json(key))  # noqa: E731
    assert get(build_config(ZenohOptions())) == 16
    assert get(build_config(ZenohOptions(mode="router"), default_mode="router")) == 16
    plain, own = tmp_path / "plain.json5", tmp_path / "own.json5"
    plain.write_text('{ mode: "client" }')
    own.write_text("{ transport: { link: { tx: { queue: { size: { data: 8 } } } } } }")
    assert get(build_config(ZenohOptions(config=str(plain)))) == 16
    assert get(build_config(ZenohOptions(config=str(own)))) == 8
    assert get(build_config(ZenohOptions(config=str(own), cfg=(f"{key}:4",)))) == 4


def test_the_rx_bound_is_twice_the_largest_wire_message():
    """Zenoh's bound on reassembled messages leaves room for every message of the wire (docs/protocol.md)."""
    from aicbba_daemon.transport.wirebase import MAX_ASSIGNMENT_BYTES, MAX_MESSAGE_BYTES, MAX_MISSION_BYTES
    from aicbba_daemon.transport.zenoh_transport import RX_MAX_MESSAGE_BYTES

    assert RX_MAX_MESSAGE_BYTES == 2 * max(MAX_ASSIGNMENT_BYTES, MAX_MESSAGE_BYTES, MAX_MISSION_BYTES)


@pytest.mark.parametrize(
    ("key", "zenohs", "ours", "own"),
    [
        ("transport/shared_memory/enabled", True, False, True),
        ("transport/link/rx/max_message_size", 1 << 30, 2 * 1024 * 1024, 8 * 1024 * 1024),
    ],
)
def test_memory_settings_replace_zenohs_defaults_unless_cfg_says_otherwise(tmp_path, key, zenohs, ours, own):
    """Shared memory off and reassembled messages bounded, with or without a config file (one that
    leaves the key unset or at zenoh's value); ``--cfg`` wins; a file's other value is kept."""
    get = lambda conf: json.loads(conf.get_json(key))  # noqa: E731
    assert json.loads(zenoh.Config().get_json(key)) == zenohs  # the default we replace
    plain, at_default, other = tmp_path / "plain.json5", tmp_path / "default.json5", tmp_path / "other.json5"
    plain.write_text('{ mode: "client" }')
    nested = lambda v: "{ " + ": { ".join(key.split("/")) + f": {json.dumps(v)} " + "}" * key.count("/") + " }"  # noqa: E731
    at_default.write_text(nested(zenohs))
    assert get(build_config(ZenohOptions())) == ours
    assert get(build_config(ZenohOptions(mode="router"), default_mode="router")) == ours
    assert get(build_config(ZenohOptions(config=str(plain)))) == ours
    assert get(build_config(ZenohOptions(config=str(at_default)))) == ours
    assert get(build_config(ZenohOptions(cfg=(f"{key}:{json.dumps(zenohs)}",)))) == zenohs
    if own != zenohs:
        other.write_text(nested(own))
        assert get(build_config(ZenohOptions(config=str(other)))) == own


@pytest.mark.zenoh
def test_router_command_loads_the_usrpwd_sample_from_the_repository_root(tmp_path):
    """``aicbba router -c deploy/zenoh/router-usrpwd.json5`` from the repository root stays up (it
    used to exit 1: credentials.txt was looked up in the working directory)."""
    log = tmp_path / "router.log"
    proc, ep = router_process(
        lambda ep: [
            sys.executable,
            "-m",
            "aicbba_cli.main",
            "router",
            "-c",
            "deploy/zenoh/router-usrpwd.json5",
            "-l",
            ep,
        ],
        log,
        cwd=DEPLOY.parent,
    )
    try:
        client = None
        deadline = time.monotonic() + 20
        while client is None and proc.poll() is None and time.monotonic() < deadline:
            try:
                client = ZenohTransport.open(
                    ZenohOptions(
                        config=str(DEPLOY / "zenoh" / "agent-usrpwd.json5"),
                        connect=(ep,),
                        cfg=("connect/timeout_ms:1000",),
                    )
                )
            except ConnectionError:
                time.sleep(0.2)
        assert proc.poll() is None, log.read_text()
        assert client is not None and client.session.info.routers_zid()
        client.close()
    finally:
        proc.terminate()
        assert proc.wait(timeout=10) == 0


def test_image_installs_runtime_dependencies_only():
    """The Dockerfile installs the package with the deploy extra and nothing that pulls torch; it
    builds the C kernel (setup.py and a compiler are there, and the RUN fails if the kernel does
    not import) from sources the .dockerignore keeps free of a host's build."""
    text = (DEPLOY / "Dockerfile").read_text().replace("\\\n", " ")
    runs = [line for line in text.splitlines() if line.startswith("RUN")]
    assert any('pip install ".[deploy]"' in line for line in runs)
    assert any("setup.py" in line for line in text.splitlines() if line.startswith("COPY"))
    build = next(line for line in runs if "pip install" in line)
    assert "gcc" in build and "import aicbba_daemon.algorithms._sga" in build
    ignored = (DEPLOY.parent / ".dockerignore").read_text().split()
    assert "**/*.so" in ignored and "build" in ignored
    extras = tomllib.loads((DEPLOY.parent / "pyproject.toml").read_text())["project"]["optional-dependencies"]
    assert not any("torch" in dep for dep in extras["deploy"]) and not any("torch" in line for line in runs)
