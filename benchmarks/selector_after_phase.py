"""Does the improvement phase change which heuristic is best, and does the shipped selector still pick well?

Draws scenarios from the training distribution (``learned.dataset.specs``, a seed the shipped data
did not use) and solves each with CBBA under H1..H4, once plain and once with the improvement
phase (``solve(..., improve=True)``, what ``solve`` and ``swarm run`` do by default). Per scenario:
the best heuristic of each (ties count as winners) and the shipped selector's pick. Printed:
how often a plain winner is also a winner after the phase; the selector's score as a fraction of
the best heuristic's, plain and after the phase (mean and 5th percentile); how often it picks a
winner; each heuristic's win rate plain and after the phase, and its total score after the
phase over before. If the selector's fraction after the phase is
as high as before, retraining it on improved scores would not change what it gains.
``--weights FILE`` (repeatable) adds the same figures for the pick of each other weights file
(e.g. ones trained on ``aicbba dataset generate --improve`` data) on the same scenarios.

Run: ``python benchmarks/selector_after_phase.py [--count 200] [-j 0] [--weights FILE] [--json]``.
"""

from __future__ import annotations

import argparse
import json
from functools import partial
from typing import Any

import numpy as np

from aicbba_daemon.learned import HEURISTICS, WeightsError, select_heuristic, shipped_weights
from aicbba_daemon.learned.dataset import build_scenario, specs, ties
from aicbba_daemon.learned.parallel import imap
from aicbba_daemon.solve import solve


def _one(spec: dict[str, Any], weights: tuple[str, ...] = ()) -> dict[str, Any]:
    scn = build_scenario(spec)
    plain = np.array([solve(scn, "cbba", h).score for h in HEURISTICS])
    improved = np.array([solve(scn, "cbba", h, improve=True).score for h in HEURISTICS])
    pick = HEURISTICS.index(select_heuristic(scn)[0])
    others = [HEURISTICS.index(select_heuristic(scn, shipped_weights(w))[0]) for w in weights]
    return {"plain": plain.tolist(), "improved": improved.tolist(), "pick": pick, "others": others}


def _pick_figures(plain: np.ndarray, improved: np.ndarray, picks: np.ndarray) -> dict[str, Any]:
    """A selector's score as a fraction of the best heuristic's, and how often it picks a winner."""
    f_p, f_i = _frac(plain, picks), _frac(improved, picks)
    idx = np.arange(len(picks))
    return {
        "selector_vs_best_plain": {"mean": float(f_p.mean()), "p5": float(np.percentile(f_p, 5))},
        "selector_vs_best_improved": {"mean": float(f_i.mean()), "p5": float(np.percentile(f_i, 5))},
        "selector_picks_a_winner": {
            "plain": float(ties(plain)[idx, picks].mean()),
            "improved": float(ties(improved)[idx, picks].mean()),
        },
        "picked": {h: int((picks == k).sum()) for k, h in enumerate(HEURISTICS)},
    }


def _frac(scores: np.ndarray, picks: np.ndarray) -> np.ndarray:
    best = scores.max(axis=1)
    got = scores[np.arange(len(scores)), picks]
    return np.where(best > 0, got / np.where(best > 0, best, 1.0), 1.0)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=200, help="scenarios")
    ap.add_argument("--seed", type=int, default=5151, help="spec seed (the shipped data used 0)")
    ap.add_argument("-j", "--workers", type=int, default=0, help="processes (0 = all cores)")
    ap.add_argument("--weights", action="append", default=[], help="another weights file to compare (repeatable)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    weights = tuple(str(w) for w in args.weights)
    for w in weights:
        try:
            shipped_weights(w)  # fail here, naming the file, not in a worker
        except WeightsError as exc:
            ap.error(f"--weights: {str(exc).split(': ', 1)[-1]}")
    work = partial(_one, weights=weights)
    rows = list(imap(work, specs(args.count, args.seed), args.workers or None, chunksize=1))
    plain = np.array([r["plain"] for r in rows])
    improved = np.array([r["improved"] for r in rows])
    picks = np.array([r["pick"] for r in rows])
    win_p, win_i = ties(plain), ties(improved)
    idx = np.arange(len(rows))
    out = {
        "count": len(rows),
        "seed": args.seed,
        "plain_winner_stays": float(np.mean([bool((win_p[k] & win_i[k]).any()) for k in idx])),
        **_pick_figures(plain, improved, picks),
        "win_rate_plain": {h: float(win_p[:, k].mean()) for k, h in enumerate(HEURISTICS)},
        "win_rate_improved": {h: float(win_i[:, k].mean()) for k, h in enumerate(HEURISTICS)},
        "phase_gain": {
            h: float(improved[:, k].sum() / max(plain[:, k].sum(), 1e-12)) for k, h in enumerate(HEURISTICS)
        },
    }
    for k, w in enumerate(weights):
        out[f"weights {w}"] = _pick_figures(plain, improved, np.array([r["others"][k] for r in rows]))
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        for key, val in out.items():
            print(f"{key:>28}: {val}")
    return out


if __name__ == "__main__":
    main()
