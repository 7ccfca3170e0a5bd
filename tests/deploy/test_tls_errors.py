"""Issue 22.5: TLS and zenoh failures as one clean line. A missing key file is named at once
(exit 2); a certificate of another CA names the refused handshake; a port in use, a bad ``-l``
and a malformed JSON5 file give one line without zenoh's Rust source paths."""

from __future__ import annotations

import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from aicbba_daemon.daemon.router import free_port
from aicbba_daemon.deploy import init
from aicbba_daemon.transport.zenoh_errors import one_line

from .driver import ENV, ROOT, Processes, router_cmd

FAIL_FAST = ("--cfg", "connect/timeout_ms:1500")


def _aicbba(*args: str, timeout: float = 60) -> tuple[int, str, float]:
    t0 = time.monotonic()
    res = subprocess.run(
        [sys.executable, "-m", "aicbba_cli.main", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=ENV,
        cwd=ROOT,
    )
    return res.returncode, res.stderr, time.monotonic() - t0


def _line(stderr: str) -> str:
    lines = [ln for ln in stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, stderr
    assert ".rs:" not in lines[0] and "Json5Err" not in lines[0], lines[0]
    return lines[0]


def test_one_line_keeps_the_reason_of_zenohs_messages() -> None:
    raw = (
        'Json5Err(Message { msg: "Endpoints must be of the form <protocol>/<address>: foo at '
        '/root/.cargo/git/checkouts/zenoh/commons/zenoh-protocol/src/core/endpoint.rs:615.", '
        "location: Some(Location { line: 1, column: 1 }) }) at /root/.cargo/zenoh/src/api/config.rs:86."
    )
    assert one_line(raw) == "Endpoints must be of the form <protocol>/<address>: foo"
    pest = " --> 1:42\n  |\n1 | { mode: [ }\n  |  ^---\n  |\n  = expected array, or string at /x/lib.rs:1486."
    assert one_line(pest) == "line 1 column 42: expected array, or string"
    assert one_line("Unable to connect to any of [x]. Timeout! at /r/orchestrator.rs:388.") == (
        "Unable to connect to any of [x]. Timeout!"
    )


@pytest.fixture(scope="module")
def tls_router(tmp_path_factory):
    """A router with deploy init's identities (set ``ids``), and a second set from another CA."""
    d = tmp_path_factory.mktemp("tls")
    ep = f"tls/127.0.0.1:{free_port()}"
    init(["a0", "a1"], ep, d / "ids")
    init(["a0", "a1"], ep, d / "other")
    procs = Processes(d)
    try:
        procs.start("router", router_cmd(["-c", str(d / "ids" / "router.json5")]))
        host, port = ep[4:].rsplit(":", 1)
        deadline = time.monotonic() + 30
        while True:  # listening: a TCP connect succeeds
            try:
                socket.create_connection((host, int(port)), timeout=1).close()
                break
            except OSError:
                assert time.monotonic() < deadline, procs.log("router")
                time.sleep(0.1)
        yield d
    finally:
        procs.stop_all()


@pytest.mark.zenoh
def test_a_missing_key_file_is_named_at_once(tls_router: Path, tmp_path: Path) -> None:
    ids = tmp_path / "ids"
    shutil.copytree(tls_router / "ids", ids)
    (ids / "a0.key").unlink()
    code, err, took = _aicbba("agent", "--id", "a0", "-c", str(ids / "a0.json5"))
    assert code == 2 and took < 8
    line = _line(err)
    assert line.startswith("error: config: connect_private_key ") and str(ids / "a0.key") in line
    assert "no such file" in line


@pytest.mark.zenoh
@pytest.mark.parametrize("which", ["ca", "identity"])
def test_a_certificate_of_another_ca_names_the_refused_handshake(tls_router: Path, which: str) -> None:
    config = tls_router / "other" / "a0.json5"
    if which == "identity":  # the right CA, but a0's own certificate and key come from another CA
        config = tls_router / "other" / "mixed.json5"
        config.write_text((tls_router / "other" / "a0.json5").read_text().replace('"ca.pem"', '"../ids/ca.pem"'))
    code, err, _ = _aicbba("agent", "--id", "a0", "-c", str(config), *FAIL_FAST)
    assert code == 1
    line = _line(err)
    assert line.startswith("error: connect: TLS handshake with tls/127.0.0.1:") and " refused: " in line
    says = "the router's certificate is refused by ca.pem" if which == "ca" else "the router refused this identity"
    assert says in line, line


def test_a_port_in_use_a_bad_listen_and_malformed_json5_are_one_clean_line(tmp_path: Path) -> None:
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        code, err, _ = _aicbba("router", "-l", f"tcp/127.0.0.1:{port}", "--no-multicast-scouting")
    assert code == 1 and _line(err) == (
        f"error: listen: tcp/127.0.0.1:{port}: address already in use (another router on that port?)"
    )
    code, err, _ = _aicbba("router", "-l", "foo")
    assert code == 2 and _line(err).startswith("error: listen: ") and "foo" in err
    bad = tmp_path / "bad.json5"
    bad.write_text('{ mode: "router", listen: { endpoints: [ }')
    for cmd in (("router",), ("agent", "--id", "a0")):
        code, err, _ = _aicbba(*cmd, "-c", str(bad))
        assert code == 2 and _line(err).startswith(f"error: config: cannot load '{bad}': line 1 column 42: ")
