"""``aicbba dataset generate --improve``: each heuristic's score after the improvement phase."""

from __future__ import annotations

import gzip
import json
from pathlib import Path

from cli_runs import one_line, run

from aicbba_daemon.learned import HEURISTICS
from aicbba_daemon.learned.dataset import DESCRIPTION, build_scenario, describe, specs
from aicbba_daemon.solve import solve


def test_dataset_generate_improve_scores_after_the_phase(tmp_path: Path) -> None:
    out = tmp_path / "d.jsonl.gz"
    res = run("dataset", "generate", "--improve", "-n", "2", "-j", "1", "-o", str(out), "--json")
    assert res.exit_code == 0, res.stderr
    with gzip.open(out, "rt") as fh:
        header, *recs = [json.loads(line) for line in fh]
    assert header["improve"] is True and len(recs) == 2
    for spec, rec in zip(specs(2, 0), recs):
        scn = build_scenario(spec)
        assert rec["scores"] == [solve(scn, "cbba", h, improve=True).score for h in HEURISTICS]


def test_dataset_generate_improve_bad_count_names_the_flag(tmp_path: Path) -> None:
    res = run("dataset", "generate", "--improve", "-n", "0", "-o", str(tmp_path / "d.jsonl.gz"))
    assert res.exit_code == 2 and one_line(res.stderr).startswith("error: --count:")
    assert not any(tmp_path.iterdir())


def test_the_data_description_says_which_scores_it_holds() -> None:
    assert describe(False) == DESCRIPTION and DESCRIPTION.startswith("CBBA (full topology")
    assert describe(True).startswith("CBBA then the improvement phase") and describe(True) != DESCRIPTION
