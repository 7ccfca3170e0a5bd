"""The deployment files are real: compose commands parse, zenoh samples load, user/password works."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
import yaml
import zenoh

from aicbba_daemon.daemon import entry
from aicbba_daemon.daemon.router import free_port
from aicbba_daemon.transport.zenoh_transport import ZenohOptions, ZenohTransport

DEPLOY = Path(__file__).resolve().parents[2] / "deploy"


def test_compose_agents_parse_with_the_daemon_flags():
    """Every agent service's command is a valid agent config; the ids are the default scenario's."""
    from aicbba_daemon.core.generate import default_scenario_path
    from aicbba_daemon.core.model import load_scenario

    services = yaml.safe_load((DEPLOY / "docker-compose.yml").read_text())["services"]
    agents = {name: s for name, s in services.items() if s.get("entrypoint", [None])[-1:] == ["aicbba_daemon.daemon.entry"]}
    ids = {entry.build_config(entry.parser().parse_args(s["command"])).id for s in agents.values()}
    assert ids == set(load_scenario(default_scenario_path()).agent_ids)
    assert "--no-spawn" in services["orchestrator"]["command"]


@pytest.mark.parametrize("name", ["router-usrpwd", "agent-usrpwd", "router-tls", "agent-tls"])
def test_zenoh_samples_load(name):
    """The sample zenoh config files are valid JSON5 zenoh configs."""
    zenoh.Config.from_file(str(DEPLOY / "zenoh" / f"{name}.json5"))


@pytest.mark.zenoh
def test_usrpwd_sample_admits_the_right_password_only(tmp_path, monkeypatch):
    """Router and agent samples on loopback: the listed password connects, a wrong one is refused."""
    for f in (DEPLOY / "zenoh").iterdir():
        shutil.copy(f, tmp_path)
    monkeypatch.chdir(tmp_path)
    ep = f"tcp/127.0.0.1:{free_port()}"
    router = ZenohTransport.open(ZenohOptions(config="router-usrpwd.json5", listen=(ep,)), default_mode="router")
    try:
        ok = ZenohTransport.open(ZenohOptions(config="agent-usrpwd.json5", connect=(ep,),
                                              cfg=("connect/timeout_ms:3000",)))
        assert ok.session.info.routers_zid()
        ok.close()
        with pytest.raises(ConnectionError):
            ZenohTransport.open(ZenohOptions(config="agent-usrpwd.json5", connect=(ep,),
                                             cfg=("connect/timeout_ms:1000", 'transport/auth/usrpwd/password:"wrong"')))
    finally:
        router.close()
