"""The verdict object and its exit codes (docs/formats.md, Verdict and exit codes)."""

import pytest

from aicbba_daemon.core.verdict import EXIT_DEGRADED, EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK, exit_code, make_verdict


def test_clean_run_is_ok_with_exit_0():
    v = make_verdict(converged=True, conflicts=0, feasible=True, departed=["a3"])
    assert v["ok"] and v["exit_code"] == EXIT_OK and v["reasons"] == [] and v["departed"] == ["a3"]
    assert set(v) >= {"ok", "reasons", "silent", "departed", "revision"}


@pytest.mark.parametrize(
    "kw, reason",
    [
        ({"converged": False}, "not converged"),
        ({"conflicts": 2}, "conflicts"),
        ({"feasible": False}, "infeasible"),
        ({"missing": ["a1"]}, "missing: a1"),
        ({"reasons": ["paths rejected: a1 (3)"]}, "paths rejected"),
    ],
)
def test_failures_exit_1_and_say_why(kw, reason):
    base = {"converged": True, "conflicts": 0, "feasible": True}
    v = make_verdict(**{**base, **kw})
    assert not v["ok"] and v["exit_code"] == EXIT_FAILED
    assert any(r.startswith(reason) for r in v["reasons"]), v["reasons"]


def test_silent_agent_gives_exit_3_and_names_it():
    v = make_verdict(converged=True, conflicts=0, feasible=True, silent=["a2", "a1"])
    assert not v["ok"] and v["exit_code"] == EXIT_DEGRADED and v["silent"] == ["a1", "a2"]
    assert "silent: a1, a2" in v["reasons"]


def test_partition_agreed_per_component_gives_exit_3_even_with_cross_component_conflicts():
    v = make_verdict(converged=False, agreed_per_component=True, components=2, conflicts=4, feasible=True)
    assert not v["ok"] and v["exit_code"] == EXIT_DEGRADED
    assert any("partitioned" in r for r in v["reasons"])


def test_partition_not_agreed_within_a_component_gives_exit_1():
    v = make_verdict(converged=False, agreed_per_component=False, components=2, conflicts=0, feasible=True)
    assert v["exit_code"] == EXIT_FAILED


def test_conflicts_within_one_component_are_never_degraded():
    v = make_verdict(converged=True, conflicts=1, feasible=True, silent=["a1"])
    assert v["exit_code"] == EXIT_FAILED


def test_exit_code_of_a_result():
    ok = {"verdict": make_verdict(converged=True, conflicts=0, feasible=True)}
    assert exit_code(ok) == EXIT_OK
    assert exit_code({**ok, "interrupted": True}) == EXIT_INTERRUPTED
    assert exit_code({}) == EXIT_FAILED
