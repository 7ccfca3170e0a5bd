"""The daemon commands' input checks (one line naming the field, exit 2) and their processes."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import typer
from listening import router_process  # tests/daemon is on sys.path (pytest prepend)
from typer.testing import CliRunner

from aicbba_cli.daemon import agent_command, router_command, swarm_app, table2_command

ROOT = Path(__file__).resolve().parents[2]
app = typer.Typer()
app.command("agent")(agent_command)
app.command("router")(router_command)
app.add_typer(swarm_app, name="swarm")
app.command("table2")(table2_command)
runner = CliRunner()


@pytest.mark.parametrize(
    "args, field",
    [
        (["swarm", "run", "--drop", "1.5"], "drop"),
        (["swarm", "run", "--latency-ms", "-1"], "--latency-ms"),
        (["swarm", "run", "--topology", "mesh"], "topology"),
        (["swarm", "run", "--topology", "geometric:x"], "topology"),
        (["swarm", "run", "--heuristic", "H9"], "heuristic"),
        (["swarm", "run", "--algorithm", "sga"], "algorithm"),
        (["swarm", "run", "--kill", "a1"], "kill"),
        (["swarm", "run", "--kill", "zz@1"], "kill"),
        (["swarm", "run", "--agents", "0"], "--agents"),
        (["swarm", "run", "/nonexistent.json"], "/nonexistent.json"),
        (["agent"], "id"),
        (["agent", "--id", "a/b"], "id"),
        (["agent", "--id", "a0", "--drop", "2"], "faults.drop"),
        (["agent", "--id", "a0", "--mode", "satellite"], "mode"),
        (["agent", "--id", "a0", "--cfg", "novalue"], "cfg"),
        (["agent", "--id", "a0", "--settings", "/nonexistent.toml"], "settings"),
        (["router", "--cfg", "bogus/key:1"], "cfg"),
    ],
)
def test_bad_input_exits_2_naming_the_field(args, field):
    """Every bad flag is one line on stderr naming the field, and exit code 2; nothing is spawned."""
    res = runner.invoke(app, args)
    assert res.exit_code == 2, res.output
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and field in lines[0], res.output


def test_agent_settings_file_and_flag_precedence(tmp_path):
    """The TOML file is read, unknown keys are refused, and flags override the file."""
    from aicbba_daemon.daemon.config import load_agent_settings, merge_agent_config

    f = tmp_path / "agent.toml"
    f.write_text(
        'id = "a0"\nswarm = "s1"\n[zenoh]\nmode = "peer"\nconnect = ["tcp/127.0.0.1:1"]\n[faults]\ndrop = 0.1\n'
    )
    conf = merge_agent_config(load_agent_settings(f), {"swarm": "s2", "zenoh": {"mode": None}, "faults": {}})
    assert (conf.id, conf.swarm, conf.zenoh.mode, conf.zenoh.connect) == ("a0", "s2", "peer", ("tcp/127.0.0.1:1",))
    assert conf.faults == {"drop": 0.1}
    f.write_text('id = "a0"\ncolour = "red"\n')
    with pytest.raises(ValueError, match="settings.colour"):
        load_agent_settings(f)


def test_zenoh_config_precedence(tmp_path):
    """Config file first, then flags, then --cfg (zenoh's order)."""
    from aicbba_daemon.transport.zenoh_transport import ZenohOptions, build_config

    f = tmp_path / "z.json5"
    f.write_text('{ mode: "peer", connect: { endpoints: ["tcp/127.0.0.1:1"] } }')
    conf = build_config(ZenohOptions(config=str(f)))
    assert json.loads(conf.get_json("mode")) == "peer"
    conf = build_config(
        ZenohOptions(
            config=str(f),
            mode="client",
            connect=("tcp/127.0.0.1:2",),
            cfg=('connect/endpoints:["tcp/127.0.0.1:3"]',),
            no_multicast_scouting=True,
        )
    )
    assert json.loads(conf.get_json("mode")) == "client"
    assert json.loads(conf.get_json("connect/endpoints")) == ["tcp/127.0.0.1:3"]
    assert json.loads(conf.get_json("scouting/multicast/enabled")) is False


def _py(*args: str, **kw) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.Popen(
        [sys.executable, "-m", "aicbba_cli.daemon", *args],
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        **kw,
    )


@pytest.mark.zenoh
def test_router_command_serves_a_swarm_and_stops_on_sigint(tmp_path):
    """``router`` on a loopback port carries a ``swarm run --connect``; SIGINT stops it with exit 0."""
    router, endpoint = router_process(
        lambda ep: [sys.executable, "-m", "aicbba_cli.daemon", "router", "-l", ep, "--no-multicast-scouting"],
        tmp_path / "router.log",
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    try:
        run = _py(
            "swarm",
            "run",
            "--agents",
            "3",
            "--tasks",
            "6",
            "--heuristic",
            "H2",
            "--json",
            "--timeout",
            "30",
            "-e",
            endpoint,
        )
        out, err = run.communicate(timeout=90)
        assert run.returncode == 0, err.decode()
        result = json.loads(out)
        assert result["converged"] and set(result["assignment"]) == {"a0", "a1", "a2"}
        for key in ("score", "total_distance", "average_distance", "tasks_assigned", "conflicts"):
            assert key in result
        router.send_signal(signal.SIGINT)
        assert router.wait(timeout=15) == 0
    finally:
        if router.poll() is None:
            router.kill()
            router.wait(10)


@pytest.mark.zenoh
def test_ctrl_c_stops_every_process(tmp_path):
    """SIGINT to ``swarm run`` mid-mission (every agent has logged that it took the mission; a bid
    takes 3 s to arrive): it stops its agents and router and exits 130, with a partial result
    whose verdict has the same code and says interrupted (text and file alike)."""
    import re
    import secrets

    name = f"ctrlc-{secrets.token_hex(4)}"
    log = tmp_path / "run.log"
    result_file = tmp_path / "r.json"
    args = ["--agents", "3", "--tasks", "8", "--latency-ms", "3000", "--timeout", "60", "--swarm", name]
    with open(log, "wb") as err:
        run = subprocess.Popen(
            [sys.executable, "-m", "aicbba_cli.daemon", "swarm", "run", *args, "-o", str(result_file), "--verbose"],
            cwd=ROOT,
            env={**os.environ, "PYTHONPATH": str(ROOT)},
            stdout=subprocess.PIPE,
            stderr=err,
        )
    try:
        deadline = time.monotonic() + 60
        while len(re.findall(r"mission \S+: agent \d+ of 3", log.read_text(errors="replace"))) < 3:
            assert run.poll() is None and time.monotonic() < deadline, log.read_text()[-2000:]
            time.sleep(0.05)
        assert len(_agents_of(name)) >= 3  # the agents (with swarm run and its launcher)
        run.send_signal(signal.SIGINT)
        out, _ = run.communicate(timeout=30)
        assert run.returncode == 130
        assert _agents_of(name) == []
        verdict = json.loads(result_file.read_text())["verdict"]
        assert verdict["exit_code"] == 130 and verdict["reasons"][-1] == "interrupted by SIGINT", verdict
        assert "timeout" not in " ".join(verdict["reasons"])
        assert "INTERRUPTED" in out.decode() and "interrupted by SIGINT" in log.read_text()
    finally:
        if run.poll() is None:
            run.kill()
            run.wait(10)


def _agents_of(swarm: str) -> list[int]:
    from test_swarm_zenoh import processes_of

    return processes_of(swarm)


def test_lean_entry_parses_like_the_typer_command(tmp_path, monkeypatch):
    """``python -m aicbba_daemon.daemon.entry`` and ``aicbba agent`` build the same config."""
    from aicbba_daemon.daemon import entry

    argv = [
        "--id",
        "a3",
        "--swarm",
        "s",
        "-m",
        "peer",
        "-e",
        "tcp/127.0.0.1:1",
        "-e",
        "tcp/127.0.0.1:2",
        "-l",
        "tcp/127.0.0.1:3",
        "--no-multicast-scouting",
        "--cfg",
        "a/b:1",
        "--drop",
        "0.2",
        "--latency-ms",
        "5",
        "--once",
        "--start",
        "1,2",
        "--energy",
        "50",
        "--capability",
        "lift",
        "--capability",
        "scan",
    ]
    seen = {}
    monkeypatch.setattr(entry, "run_agent", lambda conf, json_out=False: seen.setdefault("conf", conf) and 0)
    res = runner.invoke(app, ["agent", *argv])
    assert res.exit_code == 0, res.output
    assert entry.build_config(entry.parser().parse_args(argv)) == seen["conf"]
    assert seen["conf"].describe == {"id": "a3", "start": [1.0, 2.0], "energy": 50.0, "capabilities": ["lift", "scan"]}
    assert entry.main(["--id", "a/b"]) == 2


@pytest.mark.zenoh
def test_table2_outputs(tmp_path):
    """Table II from real swarms (one small size here): rows with the paper's figures, CSV and JSON."""
    from aicbba_daemon.experiments.table2 import PAPER_TABLE2, run_table2, write_outputs

    rows = run_table2(runs=2, tasks=6, heuristic="H2", sizes=(2,))
    assert rows[0]["converged"] == 2 and 0 < rows[0]["min"] <= rows[0]["avg"] <= rows[0]["max"]
    assert tuple(rows[0]["paper"].values()) == PAPER_TABLE2[2]
    files = write_outputs(rows, tmp_path)
    assert (tmp_path / "table2.csv").read_text().startswith("agents,tasks,runs,converged,min")
    assert {f.name for f in files} >= {"table2.csv", "table2.json"}
