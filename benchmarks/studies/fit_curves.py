"""Learning curves of Table II's fits: a model that trains slowly, or one that cannot fit?

``python -m benchmarks.studies.fit_curves --results results/table2-converged --dataset
synthetic-ja [--predictors tdtgcn tdtgcn-no-hypergraph] [--at-epochs 12 20] [--out F.json]
[--plot F.png]`` reads every learned Table II cell of one data set in a ``tables`` output
folder. Its curves (mean training and validation loss per epoch) come from the cell itself
(stored since the cells record them) or, for an older cell, from the ``last.pt`` of the same run
under ``checkpoints/table2/``. Per predictor, over its training seeds, it prints the best
validation loss reached **by** each epoch of ``--at-epochs``: the same epochs for every model,
so a gap there is what the models reach with equal training, not how long early stopping let
each run. Beside it: the training loss at that epoch (a model that cannot fit the training data
either is short of capacity, not overfitting), and the best validation loss of the whole run.
A fit that stopped before an epoch has no figure there (its seeds are counted). The curves go
to a JSON file, the validation curves to a plot (one line per fit, a colour per predictor).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from benchmarks.tables.cells import predict_checkpoint_folder
from benchmarks.tables.formatting import mean_ci, plus_minus
from benchmarks.tables.predictor_ranks import train_seed
from benchmarks.tables.store import ResultsStore

__all__ = ["best_by_epoch", "cell_curves", "fit_curves", "main", "summarise"]


def best_by_epoch(val_loss: Sequence[float], epoch: int) -> float | None:
    """The lowest validation loss of epochs 1..``epoch`` (what early stopping would have kept
    had the run ended there); None when the run ended before ``epoch``."""
    if epoch < 1:
        raise ValueError(f"epoch must be >= 1; got {epoch}")
    if len(val_loss) < epoch:
        return None
    return float(min(val_loss[:epoch]))


def cell_curves(row: dict[str, Any], results: Path) -> dict[str, Any] | None:
    """One learned cell's curves: ``train_loss`` and ``val_loss`` (per epoch) and their
    ``source`` (``"cell"`` or the checkpoint's path); None for a statistical predictor's cell or
    an older cell whose checkpoint is not under ``results`` (moved, or a store copied alone).

    Raises:
        ValueError: The checkpoint is there but unreadable (the message names the file).
    """
    metrics = row["metrics"]
    if not metrics.get("epochs_run"):
        return None  # nothing trained
    if "val_loss" in metrics:
        return {
            "train_loss": [float(v) for v in metrics.get("train_loss", [])],
            "val_loss": [float(v) for v in metrics["val_loss"]],
            "source": "cell",
        }
    path = predict_checkpoint_folder(results, row["config"]) / "last.pt"
    if not path.is_file():
        return None
    from predictors.base import read_checkpoint

    saved = read_checkpoint(path, kind="train-state")
    try:
        train = [float(v) for v in saved["train_loss"]]
        val = [float(v) for v in saved["val_loss"]]
    except (KeyError, TypeError, ValueError) as err:
        raise ValueError(f"checkpoint {str(path)!r} has no loss curves ({err})") from err
    return {"train_loss": train, "val_loss": val, "source": str(path)}


def fit_curves(
    rows: Sequence[dict[str, Any]],
    results: Path,
    dataset: str,
    predictors: Sequence[str] | None = None,
) -> tuple[list[dict[str, Any]], list[str]]:
    """The curves of every learned cell of ``dataset`` (of ``predictors`` only, when given).

    Returns:
        One record per fit (``predictor``, ``train_seed``, ``best_epoch``, ``stopped``, the
        curves and their source), sorted by predictor then seed; and the cells without curves,
        as ``predictor seed N``.
    """
    fits: dict[tuple[str, int], dict[str, Any]] = {}
    missing = []
    for row in rows:
        config = row["config"]
        if config.get("kind") != "predict" or config.get("dataset") != dataset:
            continue
        if predictors is not None and config["predictor"] not in predictors:
            continue
        if not row["metrics"].get("epochs_run"):
            continue
        seed = train_seed(config)
        curves = cell_curves(row, results)
        if curves is None:
            missing.append(f"{config['predictor']} seed {seed}")
            continue
        fits[(config["predictor"], seed)] = {  # a seed stored twice: the later row
            "predictor": config["predictor"],
            "train_seed": seed,
            "best_epoch": int(row["metrics"].get("best_epoch", 0)),
            "stopped": row["metrics"].get("stopped"),
            **curves,
        }
    return [fits[k] for k in sorted(fits)], missing


def summarise(fits: Sequence[dict[str, Any]], at_epochs: Sequence[int]) -> list[dict[str, Any]]:
    """Per predictor, over its fits: ``best_val_at`` and ``train_at`` each epoch of
    ``at_epochs`` (``(mean, 95 % half-width, n)`` over the fits that reached it; None where
    none did), ``best_val`` over the whole runs and the ``best_epochs`` (min, max); sorted by
    the best validation loss at the first of ``at_epochs``, then by name."""
    by_name: dict[str, list[dict[str, Any]]] = {}
    for fit in fits:
        by_name.setdefault(fit["predictor"], []).append(fit)

    def stat(values: list[float]) -> tuple[float, float, int] | None:
        return (*mean_ci(values), len(values)) if values else None

    entries = []
    for name, group in by_name.items():
        entry: dict[str, Any] = {"predictor": name, "seeds": sorted(f["train_seed"] for f in group)}
        for epoch in at_epochs:
            best = [b for f in group if (b := best_by_epoch(f["val_loss"], epoch)) is not None]
            train = [f["train_loss"][epoch - 1] for f in group if len(f["train_loss"]) >= epoch]
            entry[f"best_val_at_{epoch}"] = stat(best)
            entry[f"train_at_{epoch}"] = stat(train)
        entry["best_val"] = stat([min(f["val_loss"]) for f in group if f["val_loss"]])
        epochs = [f["best_epoch"] for f in group]
        entry["best_epochs"] = (min(epochs), max(epochs))
        entries.append(entry)
    first = f"best_val_at_{at_epochs[0]}" if at_epochs else "best_val"

    def order(e: dict[str, Any]) -> tuple[float, str]:
        value = e[first]
        return (float("inf") if value is None else value[0], e["predictor"])

    return sorted(entries, key=order)


def summary_table(entries: Sequence[dict[str, Any]], at_epochs: Sequence[int]) -> str:
    """The summary as a Markdown table (4 decimals: the gaps are in the third)."""
    from benchmarks.tables.formatting import markdown_table

    header = ["predictor", "seeds"]
    for epoch in at_epochs:
        header += [f"best val by epoch {epoch}", f"train loss at {epoch}"]
    header += ["best val", "best epoch"]
    body: list[list[Any]] = []
    for e in entries:
        line = [e["predictor"], ",".join(map(str, e["seeds"]))]
        for epoch in at_epochs:
            line += [
                _stat(e[f"best_val_at_{epoch}"], len(e["seeds"])),
                _stat(e[f"train_at_{epoch}"], len(e["seeds"])),
            ]
        low, high = e["best_epochs"]
        line += [plus_minus(e["best_val"], digits=4), str(low) if low == high else f"{low}-{high}"]
        body.append(line)
    return markdown_table(header, body, left=1)


def _stat(value: tuple[float, float, int] | None, seeds: int) -> str:
    """``mean ± half`` with ``(n of N)`` where only some fits reached the epoch."""
    if value is None:
        return "- (stopped before)"
    text = plus_minus(value, digits=4)
    return text if value[2] == seeds else f"{text} ({value[2]} of {seeds})"


def plot_curves(fits: Sequence[dict[str, Any]], title: str, path: Path) -> None:
    """Validation loss per epoch, one line per fit, one colour per predictor."""
    from benchmarks.plots import pyplot, save_figure

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 4.5))
    names = sorted({f["predictor"] for f in fits})
    colours = {n: plt.get_cmap("tab10")(i % 10) for i, n in enumerate(names)}
    for fit in fits:
        name = fit["predictor"]
        first = fit is next(f for f in fits if f["predictor"] == name)
        epochs = range(1, len(fit["val_loss"]) + 1)
        ax.plot(
            epochs,
            fit["val_loss"],
            color=colours[name],
            lw=1.2,
            alpha=0.85,
            label=name if first else None,
        )
    losses = [v for f in fits for v in f["val_loss"]]
    if losses:  # the first epochs' losses would flatten the part that matters
        low = min(losses)
        ax.set_ylim(low - 0.005, low + 4 * (sorted(losses)[len(losses) // 2] - low) + 0.01)
    ax.set_xlabel("epoch")
    ax.set_ylabel("validation loss")
    ax.set_title(title)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    save_figure(fig, path)


def _positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1; got {value}")
    return value


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--results",
        type=Path,
        required=True,
        help="a tables output folder (results.jsonl, checkpoints/table2/)",
    )
    parser.add_argument("--dataset", required=True, help="the data set, e.g. synthetic-ja")
    parser.add_argument("--predictors", nargs="+", help="only these (default: every learned one)")
    parser.add_argument(
        "--at-epochs",
        nargs="+",
        type=_positive,
        default=[10, 20],
        help="epochs at which to compare the best validation loss so far",
    )
    parser.add_argument("--out", type=Path, help="write the curves and the summary (JSON)")
    parser.add_argument("--plot", type=Path, help="write the validation curves (PNG)")
    args = parser.parse_args(argv)
    store_path = args.results / "results.jsonl"
    if not store_path.is_file():
        parser.error(f"no results store at {str(store_path)!r} (--results is a tables folder)")
    fits, missing = fit_curves(
        ResultsStore(store_path).rows(), args.results, args.dataset, args.predictors
    )
    if not fits:
        parser.error(f"no learned cell of {args.dataset!r} with curves in {str(store_path)!r}")
    at_epochs = sorted(set(args.at_epochs))
    entries = summarise(fits, at_epochs)
    print(summary_table(entries, at_epochs))
    if missing:
        print(
            f"\nno curves (older cell, no checkpoint under {args.results}): " + ", ".join(missing),
            file=sys.stderr,
        )
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        payload = {
            "dataset": args.dataset,
            "at_epochs": at_epochs,
            "summary": entries,
            "fits": [
                {
                    **{k: v for k, v in f.items() if k not in ("source", "train_loss", "val_loss")},
                    # Six decimals: the curves' gaps are in the third.
                    "train_loss": [round(v, 6) for v in f["train_loss"]],
                    "val_loss": [round(v, 6) for v in f["val_loss"]],
                }
                for f in fits
            ],
        }
        args.out.write_text(json.dumps(payload) + "\n")  # one line: about 2 KB a fit
        print(f"wrote {args.out}")
    if args.plot:
        plot_curves(fits, f"{args.dataset}: validation loss per epoch", args.plot)
        print(f"wrote {args.plot}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
