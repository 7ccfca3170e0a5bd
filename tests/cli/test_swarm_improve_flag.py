"""``swarm run --improve/--no-improve``: the phase is on by default and the flag reaches the
mission's options; the text output prints the phase's line as ``solve`` does."""

from __future__ import annotations

from pathlib import Path

import pytest
from cli_runs import one_line, run  # tests/cli is on sys.path (pytest prepend)

from aicbba_daemon.core.generate import generate


@pytest.fixture
def scenario(tmp_path: Path) -> Path:
    f = tmp_path / "s.json"
    f.write_text(generate("uniform", 2, 4, seed=1).dumps())
    return f


@pytest.mark.parametrize(("flags", "improve"), [((), True), (("--no-improve",), False), (("--improve",), True)])
def test_the_flag_reaches_the_swarm_options(scenario: Path, monkeypatch: pytest.MonkeyPatch, flags, improve) -> None:
    seen = []

    def capture(scn, opts, on_tick=None):
        seen.append(opts.improve)
        raise ValueError("captured")  # no swarm is started

    monkeypatch.setattr("aicbba_daemon.daemon.orchestrator.run_swarm", capture)
    res = run("swarm", "run", str(scenario), *flags)
    assert res.exit_code == 2 and one_line(res.stderr) == "error: captured" and seen == [improve]


def test_the_phase_line_of_a_swarm_result(capsys: pytest.CaptureFixture[str]) -> None:
    from aicbba_cli.solve import improve_line

    moves = dict.fromkeys(("resequence", "release", "relocate"), 0) | {"relocate": 2}
    improve_line(
        {
            "metrics": {
                "improve": {"score_before": 1.0, "score_after": 2.5, "rounds": 3, "messages_sent": 40, "moves": moves}
            }
        }
    )
    improve_line({"metrics": {"improve": {"skipped": "a live mission keeps CBBA's allocation"}}})
    improve_line({"metrics": {}})
    out = capsys.readouterr().out.splitlines()
    assert out == [
        "improvement phase: score 1.00 -> 2.50 (2 relocate; 3 rounds, 40 messages)",
        "improvement phase skipped: a live mission keeps CBBA's allocation",
    ]
