"""The deployment samples parse: the systemd unit's command is a valid agent daemon command using
an identity's config, with a restart policy and limits; the netns demo script is valid bash."""

from __future__ import annotations

import configparser
import shlex
import subprocess
from pathlib import Path

from aicbba_daemon.daemon import entry

DEPLOY = Path(__file__).resolve().parents[2] / "deploy"


def unit() -> configparser.ConfigParser:
    cp = configparser.ConfigParser(strict=False, interpolation=None, comment_prefixes=("#", ";"))
    cp.optionxform = str
    cp.read_string((DEPLOY / "systemd" / "aicbba-agent@.service").read_text())
    return cp


def test_systemd_unit_runs_the_agent_with_its_identity():
    svc = unit()["Service"]
    argv = shlex.split(svc["ExecStart"].replace("%i", "a0"))
    assert argv[1:3] == ["-m", "aicbba_daemon.daemon.entry"]
    conf = entry.build_config(entry.parser().parse_args(argv[3:]))
    assert conf.id == "a0" and conf.zenoh.config == "/etc/aicbba/a0.json5"
    assert svc["Restart"] == "on-failure" and svc["KillSignal"] == "SIGTERM"
    assert svc["MemoryMax"] and svc["CPUQuota"] and svc["User"] == "aicbba"
    assert "/etc/aicbba" in svc["ReadOnlyPaths"]


def test_netns_demo_script_is_valid_bash():
    assert subprocess.run(["bash", "-n", str(DEPLOY / "netns-demo.sh")], timeout=10).returncode == 0
