"""CLI of the learned selector: ``aicbba dataset generate``, ``aicbba train``, ``aicbba model info``,
``aicbba experiment fig3|fig4|fig5|optimality``. Registered by ``aicbba_cli.main``.

Bad input exits with code 2 and one line on stderr naming the field; long work shows a rich
progress bar on stderr; every reporting command takes ``--json``.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, NoReturn

import typer

dataset_app = typer.Typer(help="Training data for the heuristic selector.", no_args_is_help=True)
model_app = typer.Typer(help="The shipped heuristic-selector model.", no_args_is_help=True)
experiment_app = typer.Typer(help="The paper's figures 3-5, Table II and an optimality table.", no_args_is_help=True)

DEFAULT_COUNT = 12000
DEFAULT_SEED = 0
EXPERIMENT_SEED = 1


def fail(field: str, problem: str) -> NoReturn:
    """Exit 2 with one line naming the bad option (``--field``)."""
    typer.echo(f"error: {field if field.startswith('-') else '--' + field}: {problem}", err=True)
    raise typer.Exit(2)


def _out_file(path: Path, option: str = "--out", suffix: str | None = None) -> None:
    """Exit 2 unless ``path`` can be written as a file (its folder is created); ``suffix`` required."""
    if path.is_dir():
        fail(option, f"{path} is a directory (expected a file name)")
    if suffix and path.suffix != suffix:
        fail(option, f"must end in {suffix} (got {path.name}); the metrics sidecar goes beside it as .json")
    if path.parent.exists() and not path.parent.is_dir():
        fail(option, f"{path.parent} is not a directory")


def _out_dir(path: Path, option: str = "--out") -> None:
    """Exit 2 when ``path`` exists and is not a directory; else create it."""
    from .common import make_out_dir

    make_out_dir(path, option)


def _positive(value: int, field: str, least: int = 1) -> int:
    if value < least:
        fail(field, f"must be >= {least} (got {value})")
    return value


@contextmanager
def progress_bar(label: str, total: int, quiet: bool) -> Iterator[Any]:
    """A rich progress bar on stderr; yields ``advance(n)``."""
    if quiet or total <= 0:
        yield lambda n=1: None
        return
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    with Progress(
        TextColumn(label),
        BarColumn(),
        MofNCompleteColumn(),
        TimeRemainingColumn(),
        console=Console(stderr=True),
        transient=True,
    ) as bar:
        task = bar.add_task(label, total=total)
        yield lambda n=1: bar.advance(task, n)


def _emit(payload: dict[str, Any], as_json: bool, text: str) -> None:
    typer.echo(json.dumps(payload, indent=2, default=str) if as_json else text)


def _fmt_stats(stats: dict[str, Any]) -> str:
    wins = ", ".join(f"{h} {v:.1%}" for h, v in stats["win_rate"].items())
    sole = ", ".join(f"{h} {v:.1%}" for h, v in stats["sole_win_rate"].items())
    return (
        f"scenarios: {stats['n']}\nbest (ties count): {wins}\nsole best: {sole}\n"
        f"all four tied: {stats['all_tied']:.1%}\nbest fixed: {stats['best_fixed']}; oracle gap "
        f"{stats['oracle_gap']:.2f} ({stats['oracle_gap_rel']:.2%} of the oracle's mean score)"
    )


@dataset_app.command("generate")
def dataset_generate(
    out: Path = typer.Option(Path("out/dataset.jsonl.gz"), "--out", "-o", help="Dataset file (.jsonl.gz)."),
    count: int = typer.Option(DEFAULT_COUNT, "--count", "-n", help="Number of scenarios."),
    seed: int = typer.Option(DEFAULT_SEED, "--seed", help="Seed of the scenario distribution."),
    workers: int = typer.Option(0, "--workers", "-j", help="Processes (0 = all cores)."),
    improve: bool = typer.Option(
        False, "--improve", help="Score each heuristic after the improvement phase (what solve runs by default)."
    ),
    as_json: bool = typer.Option(False, "--json", help="Print the distribution statistics as JSON."),
) -> None:
    """Run CBBA with each heuristic on seeded scenarios; write the real scores to a file."""
    from functools import partial

    from aicbba_daemon.learned.dataset import (
        distribution_stats,
        generate_records,
        read_dataset,
        scores_of,
        write_dataset,
    )
    from aicbba_daemon.solve import solve

    _positive(count, "count")
    _positive(seed, "seed", 0)
    _positive(workers, "workers", 0)
    _out_file(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    try:
        with progress_bar("dataset", count, as_json) as advance:
            write_dataset(
                out,
                generate_records(
                    count, seed, workers or None, advance, solver=partial(solve, improve=True) if improve else solve
                ),
                {"seed": seed, "count": count, "improve": improve},
            )
    except KeyboardInterrupt:
        typer.echo(f"interrupted: {out} not written (no partial file left)", err=True)
        raise typer.Exit(130) from None
    _, recs = read_dataset(out)
    stats = distribution_stats(scores_of(recs))
    _emit({"out": str(out), **stats}, as_json, f"wrote {out}\n{_fmt_stats(stats)}")


def _read_data(data: Path) -> tuple[dict, list]:
    """The dataset's header and records, or exit 2 naming ``--data``."""
    from aicbba_daemon.learned.dataset import read_dataset

    try:
        return read_dataset(data)
    except ValueError as exc:
        fail("data", str(exc).split(": ", 1)[-1])
        raise  # not reached: fail exits


def train_command(
    ctx: typer.Context,
    data: Path | None = typer.Option(None, "--data", "-d", help="Dataset file (default: generate one)."),
    out: Path = typer.Option(Path("out/gcn.npz"), "--out", "-o", help="Weights file (.npz; .json beside it)."),
    count: int = typer.Option(DEFAULT_COUNT, "--count", "-n", help="Scenarios when generating the dataset."),
    seed: int = typer.Option(DEFAULT_SEED, "--seed", help="Seed of the split, the init and the batches."),
    epochs: int = typer.Option(300, "--epochs", help="Most epochs (early stopping on validation)."),
    patience: int = typer.Option(40, "--patience", help="Epochs without validation gain before stopping."),
    install: bool = typer.Option(False, "--install", help="Write into the package's shipped weights."),
    as_json: bool = typer.Option(False, "--json", help="Print the test metrics as JSON."),
) -> None:
    """Train the heuristic-score GCN (torch) and write weights plus their metrics."""
    import importlib.util

    from aicbba_daemon.learned.dataset import distribution_stats, scores_of

    _positive(epochs, "epochs")
    _positive(patience, "patience")
    source = ctx.get_parameter_source("out")
    if install and source is not None and source.name not in ("DEFAULT", "DEFAULT_MAP"):
        fail("--install", "writes the shipped weights: give --install or --out, not both")
    _out_file(out, suffix=".npz")
    if data is not None and data.is_dir():
        fail("data", f"{data} is a directory (expected a dataset .jsonl.gz file)")
    if data is not None and not data.is_file():
        fail("data", f"no such file {data}")
    if data is not None:
        header, recs = _read_data(data)
    if importlib.util.find_spec("torch") is None:  # after the flags, before any dataset is generated
        typer.echo('error: train: needs torch (pip install ".[train]" in the aicbba checkout)', err=True)
        raise typer.Exit(2)
    if data is None:
        data = Path("out/dataset.jsonl.gz")
        if not data.is_file():
            if not as_json:
                typer.echo(f"generating {count} scenarios into {data}", err=True)
            _generate_quiet(data, count, as_json)
        header, recs = _read_data(data)
    from aicbba_daemon.learned.gcn import DEFAULT_WEIGHTS
    from aicbba_daemon.learned.train import TrainConfig, train_and_save

    target = DEFAULT_WEIGHTS if install else out
    cfg = TrainConfig(seed=seed, epochs=epochs, patience=patience)
    from aicbba_daemon.learned.dataset import describe

    meta = {
        "description": describe(bool(header.get("improve"))),
        "improve": bool(header.get("improve")),
        "file": data.name,
        "seed": header.get("seed"),
        "count": len(recs),
        "distribution": distribution_stats(scores_of(recs)),
    }
    from aicbba_daemon.learned.features import mission_graphs

    with progress_bar("features", len(recs), as_json) as advance:
        graphs = mission_graphs([r.scenario for r in recs], progress=advance)
    with progress_bar("train", epochs, as_json) as advance:
        res = train_and_save(recs, str(target), cfg, meta, lambda e, tl, vl: advance(1), graphs=graphs)
    _emit({"out": str(target), **res["metrics"]}, as_json, f"wrote {target}\n{_fmt_metrics(res['metrics'])}")


def _generate_quiet(data: Path, count: int, quiet: bool) -> None:
    from aicbba_daemon.learned.dataset import generate_records, write_dataset
    from aicbba_daemon.solve import solve

    data.parent.mkdir(parents=True, exist_ok=True)
    with progress_bar("dataset", count, quiet) as advance:
        write_dataset(
            data,
            generate_records(count, DEFAULT_SEED, None, advance, solver=solve),
            {"seed": DEFAULT_SEED, "count": count},
        )


def _fmt_metrics(m: dict[str, Any]) -> str:
    pear = ", ".join(f"{h} {v:.4f}" for h, v in m["pearson"].items())
    lines = [
        f"Pearson (predicted vs real): {pear}",
        f"selection accuracy (picks a best heuristic): {m['selection_accuracy']:.1%}"
        + (f"; within 1% of the oracle: {m['within_1pct_of_oracle']:.1%}" if "within_1pct_of_oracle" in m else ""),
        f"AI-CBBA / oracle mean score: {m['ai_over_oracle']:.4f}",
        f"AI-CBBA - best fixed ({m['best_fixed']}): {m['ai_minus_best_fixed']:+.3f}",
    ]
    if "epochs" in m:
        lines.append(f"epochs {m['epochs']}, train {m['train_s']} s, split {m['n_train']}/{m['n_val']}/{m['n_test']}")
    return "\n".join(lines)


@model_app.command("info")
def model_info(
    weights: Path | None = typer.Option(None, "--weights", "-w", help="Weights file (default: shipped)."),
    as_json: bool = typer.Option(False, "--json", help="Print as JSON."),
) -> None:
    """What model ships: feature version, architecture, data description, test metrics, and which
    kernel runs the SGA rollouts (C, or numpy where no C compiler was there at install)."""
    from aicbba_daemon.algorithms.sga import kernel_name
    from aicbba_daemon.learned.features import FEATURE_VERSION, GRAPH_FEATURES, NODE_FEATURES
    from aicbba_daemon.learned.gcn import CONV_SIZES, DEFAULT_WEIGHTS, DENSE_SIZES, WeightsError, load_weights

    path = weights or DEFAULT_WEIGHTS
    try:
        w = load_weights(path)
    except WeightsError as exc:
        fail("weights", str(exc).split(": ", 1)[-1])
    n_params = sum(int(v.size) for k, v in w.arrays.items() if not k.endswith(("_mean", "_std")))
    info = {
        "weights": str(path),
        "bytes": os.path.getsize(path),
        "feature_version": FEATURE_VERSION,
        "architecture": {
            "conv": list(CONV_SIZES),
            "pool": "mean",
            "dense": list(DENSE_SIZES),
            "outputs": 4,
            "output_residual": "sga_H1..sga_H4 (SGA rollout scores)",
            "node_features": list(NODE_FEATURES),
            "graph_features": list(GRAPH_FEATURES),
            "parameters": n_params,
        },
        **w.meta,
        "rollout_kernel": kernel_name(),
    }
    m = w.meta.get("test_metrics")
    kernel = (
        "SGA rollouts on the C kernel"
        if info["rollout_kernel"] == "c"
        else "SGA rollouts on the numpy kernel (same results, slower: no C compiler when aicbba was installed)"
    )
    text = (
        f"weights {path} ({info['bytes']} bytes, {n_params} parameters, feature version {FEATURE_VERSION})\n"
        f"GCN {CONV_SIZES} -> mean pool (+{len(GRAPH_FEATURES)} graph features) -> dense {DENSE_SIZES} -> 4, "
        f"added to the SGA rollout scores\n"
        f"data: {json.dumps({k: v for k, v in w.meta.get('data', {}).items() if k != 'distribution'})}\n"
        f"{kernel}\n" + (_fmt_metrics(m) if m else "no test metrics recorded")
    )
    _emit(info, as_json, text)


def _experiment(name: str, out: Path, as_json: bool, data: dict[str, Any], plot: Any) -> None:
    """Write NAME.csv, NAME.json and the PNG plots (each atomically), then print a table or the JSON."""
    from aicbba_daemon.experiments.figures import write_csv
    from aicbba_daemon.files.atomic import write_text

    from .common import out as console
    from .experiment_view import experiment_table

    csv_path = write_csv(out / f"{name}.csv", data["rows"])
    json_path = write_text(out / f"{name}.json", json.dumps(data["metrics"], indent=2) + "\n")
    pngs = plot(data, out)
    note = "" if pngs else ' (matplotlib absent: no PNG; pip install ".[plot]" in the aicbba checkout)'
    files = [str(csv_path), str(json_path)] + [str(p) for p in pngs]
    if as_json:
        _emit({"files": files, "metrics": data["metrics"]}, True, "")
        return
    console.print(experiment_table(name, data))
    console.print(f"wrote {', '.join(files)}{note}", soft_wrap=True, markup=False, highlight=False)


@experiment_app.command("fig3")
def fig3(
    out: Path = typer.Option(..., "--out", "-o", help="Output directory (created): the CSV, JSON and PNG go there."),
    count: int = typer.Option(200, "--count", "-n", help="Unseen test scenarios."),
    seed: int = typer.Option(EXPERIMENT_SEED, "--seed", help="Scenario seed (training uses 0)."),
    as_json: bool = typer.Option(False, "--json", help="Print the results as JSON."),
) -> None:
    """Real vs predicted score per heuristic (the paper's Figure 3) with scatter and R^2."""
    from aicbba_daemon.experiments import figures as ex

    _positive(count, "count", 2)
    _positive(seed, "seed", 0)
    _out_dir(out)
    with progress_bar("fig3", count, as_json) as advance:
        data = ex.fig3_data(count, seed, progress=advance)
    _experiment("fig3", out, as_json, data, ex.plot_fig3)


@experiment_app.command("fig4")
def fig4(
    out: Path = typer.Option(..., "--out", "-o", help="Output directory (created): the CSV, JSON and PNG go there."),
    count: int = typer.Option(30, "--count", "-n", help="Scenarios in the series."),
    seed: int = typer.Option(EXPERIMENT_SEED + 1, "--seed", help="Scenario seed."),
    as_json: bool = typer.Option(False, "--json", help="Print the results as JSON."),
) -> None:
    """AI-CBBA vs CBBA with H1 vs the real best score (the paper's Figure 4)."""
    from aicbba_daemon.experiments import figures as ex

    _positive(count, "count")
    _positive(seed, "seed", 0)
    _out_dir(out)
    with progress_bar("fig4", count, as_json) as advance:
        data = ex.fig4_data(count, seed, progress=advance)
    _experiment("fig4", out, as_json, data, ex.plot_fig4)


@experiment_app.command("fig5")
def fig5(
    out: Path = typer.Option(..., "--out", "-o", help="Output directory (created): the CSV, JSON and PNG go there."),
    agents: int = typer.Option(4, "--agents", help="Agents per scenario."),
    seeds: int = typer.Option(5, "--seeds", help="Scenarios per task count."),
    max_tasks: int = typer.Option(50, "--max-tasks", help="Largest task count (step 5 from 5)."),
    as_json: bool = typer.Option(False, "--json", help="Print the results as JSON."),
) -> None:
    """Average distance vs number of tasks for cbba, icba, prim, ai-cbba (the paper's Figure 5)."""
    from aicbba_daemon.experiments import figures as ex

    _positive(agents, "agents")
    _positive(seeds, "seeds")
    _positive(max_tasks, "max-tasks", 5)
    tasks = list(range(5, max_tasks + 1, 5))
    _out_dir(out)
    with progress_bar("fig5", len(tasks) * seeds, as_json) as advance:
        data = ex.fig5_data(tasks, seeds, agents, progress=advance)
    _experiment("fig5", out, as_json, data, ex.plot_fig5)


@experiment_app.command("optimality")
def optimality(
    out: Path = typer.Option(..., "--out", "-o", help="Output directory (created): the CSV, JSON and PNG go there."),
    per_family: int = typer.Option(10, "--per-family", help="Small scenarios per family."),
    seed: int = typer.Option(EXPERIMENT_SEED, "--seed", help="Scenario seed."),
    as_json: bool = typer.Option(False, "--json", help="Print the results as JSON."),
) -> None:
    """AI-CBBA's mean optimality ratio against ``exact`` on small scenarios, per family."""
    from aicbba_daemon.experiments import figures as ex

    _positive(per_family, "per-family")
    _positive(seed, "seed", 0)
    _out_dir(out)
    with progress_bar("optimality", per_family * 6, as_json) as advance:
        data = ex.optimality_data(per_family, seed, progress=advance)
    _experiment("optimality", out, as_json, data, ex.plot_optimality)
