"""Hosts as network namespaces: ``deploy/netns-demo.sh`` on this machine, its figures checked.

Router 0 (and the orchestrator), router 1 (connected to router 0) and four agents, each in a
namespace of its own on a private veth subnet behind one bridge: a mission converges; with 20 %
packet loss on a1's link it still converges; a2's link cut is detected and its tasks taken by
others, and a2 rejoins when the link is back; a partition of the two router groups heals to one
agreement. Needs root, ``ip netns`` and iptables; skipped elsewhere with the reason.
"""

from __future__ import annotations

import json
import os
import secrets
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "deploy" / "netns-demo.sh"


def _unavailable() -> str | None:
    """Why namespaces cannot be used here (None when they can)."""
    if not sys.platform.startswith("linux") or os.geteuid() != 0:
        return "needs root on Linux: the test adds network namespaces, veth pairs and iptables rules"
    if shutil.which("ip") is None:
        return "ip (iproute2) is not installed"
    if shutil.which("iptables") is None:
        return "iptables is not installed (apt-get install -y iptables)"
    probe = f"aicbbaprobe{os.getpid()}"
    res = subprocess.run(["ip", "netns", "add", probe], capture_output=True, text=True, timeout=10)
    if res.returncode != 0:
        return f"ip netns add failed: {res.stderr.strip()}"
    subprocess.run(["ip", "netns", "del", probe], capture_output=True, timeout=10)
    return None


REASON = _unavailable()
pytestmark = [pytest.mark.netns, pytest.mark.zenoh, pytest.mark.skipif(REASON is not None, reason=REASON or "")]


def namespaces(prefix: str) -> list[str]:
    out = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True, timeout=10).stdout
    return [line.split()[0] for line in out.splitlines() if line.startswith(prefix + "-")]


@pytest.fixture(scope="module")
def demo():
    """The demo's JSON figures; afterwards none of its namespaces is left."""
    prefix = f"aicbbat{secrets.token_hex(2)}"
    proc = subprocess.Popen(
        ["bash", str(SCRIPT), "--json", "--prefix", prefix],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHON": sys.executable},
    )
    try:
        out, err = proc.communicate(timeout=400)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGTERM)  # its trap stops what it started and deletes its namespaces
        try:
            out, err = proc.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            out, err = proc.communicate(timeout=10)
        pytest.fail(f"netns demo timed out: {err[-2000:]}")
    finally:
        left = namespaces(prefix)
        for ns in left:
            subprocess.run(["ip", "netns", "del", ns], capture_output=True, timeout=10)
    assert proc.returncode == 0, err[-3000:]
    assert left == [], f"namespaces left behind: {left}"
    return json.loads(out)


def test_mission_converges_across_namespaces(demo, record_property):
    assert demo["mission"]["converged"] and demo["mission"]["live"] == ["a0", "a1", "a2", "a3"]
    record_property("mission_time_s", demo["mission"]["time_s"])


def test_mission_converges_with_20_percent_loss_on_one_link(demo, record_property):
    loss = demo["loss"]
    assert loss["loss"] == 0.2 and loss["converged"]
    assert loss["assignment"] == demo["mission"]["assignment"]  # H2: the same assignment despite loss
    record_property("loss_time_s", loss["time_s"])
    record_property("loss_dropped_packets", loss["dropped_packets"])


def test_link_cut_is_detected_reallocated_and_rejoined(demo, record_property):
    cut = demo["cut"]
    assert cut["before"]["converged"] and cut["before"]["assignment"].get("a2")
    assert cut["down"]["converged"] and cut["down"]["live"] == ["a0", "a1", "a3"]
    assert "a2" not in cut["down"]["assignment"]
    assert cut["down"]["reallocated"] == cut["down"]["had"]
    assert cut["up"]["converged"] and cut["up"]["live"] == ["a0", "a1", "a2", "a3"]
    assert cut["up"]["assignment"] == cut["before"]["assignment"]
    record_property("cut_detected_s", cut["down"]["time_s"])
    record_property("rejoined_s", cut["up"]["time_s"])


def test_partition_of_the_router_groups_heals_to_one_agreement(demo, record_property):
    part = demo["partition"]
    assert part["split"]["converged"] and part["split"]["live"] == ["a0", "a1"]
    healed = part["healed"]
    assert healed["converged"] and healed["live"] == ["a0", "a1", "a2", "a3"] and healed["digests"] == 1
    assert healed["assignment"] == part["before"]["assignment"]
    record_property("partition_split_s", part["split"]["time_s"])
    record_property("healed_s", healed["time_s"])
