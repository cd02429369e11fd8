"""Learning curves of Table II's fits: a model that trains slowly, or one that cannot fit?

``python -m benchmarks.studies.fit_curves --results results/table2-converged --dataset
synthetic-ja [--predictors tdtgcn tdtgcn-no-hypergraph] [--at-epochs 12 20] [--budget TEXT]
[--out F.json] [--plot F.png] [--curves-from F.json]`` reads every learned Table II cell of one
data set and training budget in a ``tables`` output folder (``--budget`` picks one where the
folder holds several). Its curves (mean training and validation loss per epoch) come from the
cell itself (stored since the cells record them) or, for an older cell, from the ``last.pt`` of
the same run under ``checkpoints/table2/``, or else from an earlier ``--out`` of this command
(``--curves-from``, which keeps each fit's curves under its cell's key): so the committed JSON
keeps the older cells' curves for a store copied without its checkpoints. Per predictor, over
its training seeds, it prints the best validation loss reached **by** each epoch of
``--at-epochs``: the same epochs for every model, so a gap there is what the models reach with
equal training, not how long early stopping let each run. Beside it: the training loss of that
epoch (the mean over its batches, dropout on), and the best validation loss of the whole run. A
fit that stopped before an epoch has no figure there (the table says over how many fits each
figure is). The curves go to a JSON file, the validation curves to a plot (one line per fit, a
colour per predictor).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from benchmarks.cli_args import positive_int
from benchmarks.tables.cells import predict_checkpoint_folder
from benchmarks.tables.formatting import (
    markdown_table,
    mean_ci,
    natural_key,
    plus_minus,
    plus_minus_of,
)
from benchmarks.tables.predictor_ranks import budget_groups, train_seed
from benchmarks.tables.store import ResultsStore, json_safe
from warehouse_env.files import write_text_atomically

__all__ = [
    "best_by_epoch",
    "cell_curves",
    "curves_archive",
    "draw_curves",
    "fit_curves",
    "main",
    "plot_curves",
    "summarise",
    "summary_table",
]

STOPPED = "- (stopped before)"
"""A figure no fit reached: every run ended before that epoch (or was NaN there)."""


def best_by_epoch(val_loss: Sequence[float], epoch: int) -> float | None:
    """The lowest validation loss of epochs 1..``epoch``: what early stopping would have kept
    had the run ended there.

    Args:
        val_loss: Validation loss per epoch; a non-finite epoch (NaN) is never the best, as in
            the training loop.
        epoch: 1-based.

    Returns:
        The loss; None when the run ended before ``epoch`` or no epoch up to it is finite.
    """
    if epoch < 1:
        raise ValueError(f"epoch must be >= 1; got {epoch}")
    if len(val_loss) < epoch:
        return None
    finite = [v for v in val_loss[:epoch] if math.isfinite(v)]
    return float(min(finite)) if finite else None


def _losses(values: Any, where: str) -> list[float]:
    """A stored curve as floats; a null (how the store writes NaN) reads as NaN."""
    try:
        return [math.nan if v is None else float(v) for v in values]
    except (TypeError, ValueError) as err:
        raise ValueError(f"{where}: a loss curve is not a list of numbers ({err})") from err


def curves_archive(path: Path) -> dict[str, dict[str, Any]]:
    """The curves an earlier ``--out`` of this command kept, by cell key.

    Args:
        path: That JSON file.

    Returns:
        Per cell key: ``train_loss``, ``val_loss`` and their ``source`` (the file's path).

    Raises:
        ValueError: The file is unreadable, not this command's JSON, or a fit without its
            cell's key (written before the keys were kept) or without its curves; the message
            names the file and the fit.
    """
    where = str(path)
    try:
        payload = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ValueError(f"curves file {where!r} is unreadable: {err}") from err
    if not isinstance(payload, dict) or not isinstance(payload.get("fits"), list):
        raise ValueError(f"curves file {where!r} is not an --out of this command (no 'fits')")
    archive = {}
    for i, fit in enumerate(payload["fits"]):
        if not isinstance(fit, dict) or not isinstance(fit.get("key"), str):
            raise ValueError(f"curves file {where!r}: fit {i} has no cell key")
        if "val_loss" not in fit:
            raise ValueError(f"curves file {where!r}: fit {i} has no val_loss")
        at = f"curves file {where!r}, fit {i}"
        archive[fit["key"]] = {
            "train_loss": _losses(fit.get("train_loss", []), at),
            "val_loss": _losses(fit["val_loss"], at),
            "source": where,
        }
    return archive


def cell_curves(
    row: dict[str, Any], results: Path, archive: dict[str, dict[str, Any]] | None = None
) -> dict[str, Any] | None:
    """One learned cell's curves: from the cell, else from the checkpoint of its run, else from
    an archive of earlier curves.

    Args:
        row: A stored Table II cell.
        results: The ``tables`` output folder the cell was run in (its ``checkpoints/``).
        archive: :func:`curves_archive`'s curves by cell key (none when None).

    Returns:
        ``train_loss`` and ``val_loss`` (per epoch) and their ``source`` (``"cell"``, the
        checkpoint's path or the archive's); None for a statistical predictor's cell, or for
        an older cell (stored before the cells recorded curves) whose checkpoint is not under
        ``results`` (moved, or a store copied alone) and which the archive lacks.

    Raises:
        ValueError: The checkpoint is there but unreadable, or a curve is not numbers (the
            message names the file or the cell).
    """
    metrics = row["metrics"]
    if not metrics.get("epochs_run"):
        return None  # nothing trained
    if "val_loss" in metrics:
        where = f"cell {row['config'].get('predictor')!r} seed {train_seed(row['config'])}"
        return {
            "train_loss": _losses(metrics.get("train_loss", []), where),
            "val_loss": _losses(metrics["val_loss"], where),
            "source": "cell",
        }
    path = predict_checkpoint_folder(results, row["config"]) / "last.pt"
    if not path.is_file():
        curves = None if archive is None else archive.get(row["key"])
        if curves is not None:
            _check_length(curves, row, f"curves file {curves['source']!r}")
        return curves
    from predictors.base import read_checkpoint

    saved = read_checkpoint(path, kind="train-state")
    if "train_loss" not in saved or "val_loss" not in saved:
        raise ValueError(f"checkpoint {str(path)!r} has no loss curves")
    curves = {
        "train_loss": _losses(saved["train_loss"], f"checkpoint {str(path)!r}"),
        "val_loss": _losses(saved["val_loss"], f"checkpoint {str(path)!r}"),
        "source": str(path),
    }
    _check_length(curves, row, f"checkpoint {str(path)!r}")
    return curves


def _check_length(curves: dict[str, Any], row: dict[str, Any], where: str) -> None:
    """Curves read from elsewhere than the cell must be the cell's run: one loss per epoch it
    ran (a stale file, or a later run under the same key, would have another count)."""
    ran = int(row["metrics"]["epochs_run"])
    if len(curves["val_loss"]) != ran:
        raise ValueError(
            f"{where}: the curve for cell {row['key']} has {len(curves['val_loss'])} epochs, "
            f"the cell ran {ran}; it is not this cell's run"
        )


def fit_curves(
    rows: Sequence[dict[str, Any]],
    results: Path,
    dataset: str,
    predictors: Sequence[str] | None = None,
    budget: str | None = None,
    archive: dict[str, dict[str, Any]] | None = None,
) -> tuple[list[dict[str, Any]], list[str], str]:
    """The curves of every learned cell of ``dataset`` in one training budget.

    Args:
        rows: The store's rows.
        results: The ``tables`` output folder (for older cells' checkpoints).
        dataset: The data set, e.g. ``synthetic-ja``.
        predictors: Only these (all learned ones when None).
        budget: A part of the budget's title (:func:`~benchmarks.tables.predictor_ranks.
            budget_groups`); needed when the store holds learned cells of ``dataset`` under
            more than one budget, so that fits of different runs are never mixed.
        archive: Curves of older cells by cell key (:func:`cell_curves`).

    Returns:
        One record per fit (``key``, ``predictor``, ``train_seed``, ``best_epoch``,
        ``stopped``, the curves and their source), sorted by predictor then seed; the cells
        without curves, as ``predictor seed N``; and the budget's title.

    Raises:
        ValueError: No learned cell of ``dataset``, several budgets and no ``budget`` that
            picks one (the message lists them), or an unreadable curve.
    """

    def learned(row: dict[str, Any]) -> bool:
        config = row["config"]
        return (
            config.get("dataset") == dataset
            and bool(row["metrics"].get("epochs_run"))
            and (predictors is None or config["predictor"] in predictors)
        )

    groups = {t: [r for r in g if learned(r)] for t, g in budget_groups(rows).items()}
    titles = sorted((t for t, g in groups.items() if g), key=natural_key)
    if budget is not None:
        titles = [t for t in titles if budget in t]
    if not titles:
        raise ValueError(
            f"no learned cell of {dataset!r}"
            + (f" under a budget titled like {budget!r}" if budget is not None else "")
        )
    if len(titles) > 1:
        raise ValueError(
            f"learned cells of {dataset!r} under {len(titles)} training budgets; pick one with "
            "--budget (a part of its title): " + "; ".join(titles)
        )
    (title,) = titles
    fits: dict[tuple[str, int], dict[str, Any]] = {}
    missing = []
    for row in groups[title]:
        config = row["config"]
        seed = train_seed(config)
        curves = cell_curves(row, results, archive)
        if curves is None:
            missing.append((config["predictor"], seed))
            continue
        fits[(config["predictor"], seed)] = {  # a seed stored twice: the later row
            "key": row["key"],
            "predictor": config["predictor"],
            "train_seed": seed,
            "best_epoch": int(row["metrics"].get("best_epoch", 0)),
            "stopped": row["metrics"].get("stopped"),
            **curves,
        }
    named = [f"{name} seed {seed}" for name, seed in sorted(set(missing))]
    return [fits[k] for k in sorted(fits)], named, title


def summarise(fits: Sequence[dict[str, Any]], at_epochs: Sequence[int]) -> list[dict[str, Any]]:
    """Per predictor, the fits' curves read at equal epochs, over its training seeds.

    A fit that stopped before an epoch is left out there rather than carried forward with its
    final best (that would credit it with epochs it did not train); the table says how many
    fits each figure is over.

    Args:
        fits: :func:`fit_curves`' records.
        at_epochs: The epochs to read (1-based).

    Returns:
        One entry per predictor: ``seeds``; per epoch E of ``at_epochs``, ``best_val_at_E``
        (the best validation loss by E) and ``train_at_E`` (the training loss of epoch E: the
        mean over its batches, dropout on, not a loss of the weights at its end), each
        ``(mean, 95 % half-width, n)`` over the fits that reached E with a finite value, or
        None; ``best_val`` over the whole runs and ``best_epochs`` (min, max). Sorted by the
        best validation loss by the first of ``at_epochs``, then by name.
    """
    by_name: dict[str, list[dict[str, Any]]] = {}
    for fit in fits:
        by_name.setdefault(fit["predictor"], []).append(fit)

    def stat(values: list[float]) -> tuple[float, float, int] | None:
        finite = [v for v in values if math.isfinite(v)]
        return (*mean_ci(finite), len(finite)) if finite else None

    entries = []
    for name, group in by_name.items():
        entry: dict[str, Any] = {"predictor": name, "seeds": sorted(f["train_seed"] for f in group)}
        for epoch in at_epochs:
            best = [b for f in group if (b := best_by_epoch(f["val_loss"], epoch)) is not None]
            train = [f["train_loss"][epoch - 1] for f in group if len(f["train_loss"]) >= epoch]
            entry[f"best_val_at_{epoch}"] = stat(best)
            entry[f"train_at_{epoch}"] = stat(train)
        ends = [best_by_epoch(f["val_loss"], len(f["val_loss"])) for f in group if f["val_loss"]]
        entry["best_val"] = stat([v for v in ends if v is not None])
        epochs = [f["best_epoch"] for f in group]
        entry["best_epochs"] = (min(epochs), max(epochs))
        entries.append(entry)
    first = f"best_val_at_{at_epochs[0]}" if at_epochs else "best_val"

    def order(e: dict[str, Any]) -> tuple[float, str]:
        value = e[first]
        return (math.inf if value is None else value[0], e["predictor"])

    return sorted(entries, key=order)


def summary_table(entries: Sequence[dict[str, Any]], at_epochs: Sequence[int]) -> str:
    """:func:`summarise`'s entries as a Markdown table (4 decimals: the gaps are in the third).

    Args:
        entries: :func:`summarise`'s output.
        at_epochs: The epochs it read.
    """
    header = ["predictor", "seeds"]
    for epoch in at_epochs:
        header += [f"best val by epoch {epoch}", f"train loss at {epoch}"]
    header += ["best val", "best epoch"]
    body: list[list[Any]] = []
    for e in entries:
        line = [e["predictor"], ",".join(map(str, e["seeds"]))]
        for epoch in at_epochs:
            line += [
                plus_minus_of(e[f"best_val_at_{epoch}"], len(e["seeds"]), missing=STOPPED),
                plus_minus_of(e[f"train_at_{epoch}"], len(e["seeds"]), missing=STOPPED),
            ]
        low, high = e["best_epochs"]
        line += [plus_minus(e["best_val"], digits=4), str(low) if low == high else f"{low}-{high}"]
        body.append(line)
    return markdown_table(header, body, left=1)


def draw_curves(ax: Any, fits: Sequence[dict[str, Any]], title: str) -> None:
    """Draws the validation loss per epoch on ``ax``: one line per fit, one colour and one
    legend entry per predictor, the y range cut to where the fits diverge (the first epochs'
    losses would flatten it).

    Args:
        ax: A matplotlib Axes.
        fits: :func:`fit_curves`' records.
        title: The plot's title.
    """
    from matplotlib import colormaps

    names = sorted({f["predictor"] for f in fits})
    colours = {n: colormaps["tab10"](i % 10) for i, n in enumerate(names)}
    labelled: set[str] = set()  # one legend entry per predictor
    for fit in fits:
        name = fit["predictor"]
        first = name not in labelled
        labelled.add(name)
        epochs = range(1, len(fit["val_loss"]) + 1)
        ax.plot(
            epochs,
            fit["val_loss"],
            color=colours[name],
            lw=1.2,
            alpha=0.85,
            label=name if first else None,
        )
    losses = [v for f in fits for v in f["val_loss"] if math.isfinite(v)]
    if losses:  # from just under the lowest loss to four times the median's height above it
        low = min(losses)
        ax.set_ylim(low - 0.005, low + 4 * (sorted(losses)[len(losses) // 2] - low) + 0.01)
    ax.set_xlabel("epoch")
    ax.set_ylabel("validation loss")
    ax.set_title(title)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)


def plot_curves(fits: Sequence[dict[str, Any]], title: str, path: Path) -> None:
    """Writes :func:`draw_curves`' picture to ``path`` (a PNG; its folder is created)."""
    from benchmarks.plots import pyplot, save_figure

    fig, ax = pyplot().subplots(figsize=(8, 4.5))
    draw_curves(ax, fits, title)
    save_figure(fig, path)


def main(argv: Sequence[str] | None = None) -> int:
    """The command line (module docstring); returns the exit status."""
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.studies.fit_curves", description=__doc__.splitlines()[0]
    )
    parser.add_argument(
        "--results",
        type=Path,
        required=True,
        help="a tables output folder (results.jsonl, checkpoints/table2/)",
    )
    parser.add_argument("--dataset", required=True, help="the data set, e.g. synthetic-ja")
    parser.add_argument("--predictors", nargs="+", help="only these (default: every learned one)")
    parser.add_argument(
        "--budget",
        help="a part of the training budget's title, where the store holds several (e.g. "
        "'200 epochs')",
    )
    parser.add_argument(
        "--at-epochs",
        nargs="+",
        type=positive_int,
        default=[10, 20],
        help="epochs at which to compare the best validation loss so far",
    )
    parser.add_argument(
        "--out", type=Path, metavar="F.json", help="write the curves and the summary (JSON)"
    )
    parser.add_argument(
        "--plot", type=Path, metavar="F.png", help="write the validation curves (PNG)"
    )
    parser.add_argument(
        "--curves-from",
        type=Path,
        metavar="F.json",
        help="an earlier --out of this command: the curves of older cells, used only for a cell "
        "with neither curves of its own nor a checkpoint under --results (a store copied alone)",
    )
    args = parser.parse_args(argv)
    store_path = args.results / "results.jsonl"
    if not store_path.is_file():
        parser.error(f"no results store at {str(store_path)!r} (--results is a tables folder)")
    try:
        archive = None if args.curves_from is None else curves_archive(args.curves_from)
    except ValueError as err:
        parser.error(str(err))
    try:
        fits, missing, title = fit_curves(
            ResultsStore(store_path).rows(),
            args.results,
            args.dataset,
            args.predictors,
            args.budget,
            archive,
        )
    except ValueError as err:
        parser.error(f"{err} (in {str(store_path)!r})")
    where = (
        f"no checkpoint of their run under {str(args.results)!r}"
        if archive is None
        else f"neither a checkpoint of their run under {str(args.results)!r} nor a fit in "
        f"{str(args.curves_from)!r}"
    )
    without = (
        f"no curves for {', '.join(missing)}: stored before the cells recorded them, and {where}"
    )
    if not fits:
        parser.error(without)
    if args.out and archive is not None and args.out.resolve() == args.curves_from.resolve():
        kept = {f["key"] for f in fits}
        dropped = [key for key in archive if key not in kept]
        if dropped:  # the file may be the only copy of those cells' curves
            parser.error(
                f"--out is the --curves-from file, and {len(dropped)} of its fits are not among "
                "the fits read now (another --predictors, --budget or --dataset): writing it "
                "would lose their curves; write to another file"
            )
    at_epochs = sorted(set(args.at_epochs))
    entries = summarise(fits, at_epochs)
    print(f"{title}\n\n{summary_table(entries, at_epochs)}")
    if missing:
        print(f"\n{without}", file=sys.stderr)
    if args.out:
        payload = {
            "dataset": args.dataset,
            "budget": title,
            "at_epochs": at_epochs,
            "summary": entries,
            # At full precision, as the cells store them: a --curves-from of this file gives
            # the same figures as the checkpoints it was read from.
            "fits": [{k: v for k, v in f.items() if k != "source"} for f in fits],
        }
        # One line, about 3 KB a fit; NaN as null, as the store writes it. Whole or not at all:
        # the file may be the only copy of older cells' curves (and this run's --curves-from).
        write_text_atomically(args.out, json.dumps(json_safe(payload), allow_nan=False) + "\n")
        print(f"wrote {args.out}")
    if args.plot:
        plot_curves(fits, f"{args.dataset}: validation loss per epoch", args.plot)
        print(f"wrote {args.plot}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
