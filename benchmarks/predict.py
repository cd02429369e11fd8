"""``warehouse-bench predict``: train and evaluate task-flow predictors on one data set.

For each model of ``--models``: build it with ``predictors.make``, fit it on the chronological
7:2:1 split (training part; early stopping on the validation part), and score MAE, RMSE and
WMAPE (unmasked, on the count scale) at each horizon frame of ``--horizons`` on the test part.
Every model forecasts ``H = max(--horizons)`` frames (15 with the default horizons 3,5,10,15),
so the series a data set must hold follows the horizons asked for: each part of the split holds
a window of 12 input + ``H`` frames, at least ``10 * (12 + H)`` frames in all (270 for the
default, 130 for ``--horizons 1``). Every model is scored on the same forecast frames (those
whose 12 input frames and ``H`` target frames lie in the test part).

``--interval-s SECONDS`` states the frame length of a data set file: a CSV timestamp off the grid
``start + k * SECONDS`` is an error naming its line, an ``.npz`` must carry the same
``interval_s`` or none (an ``.npz`` without one needs ``--interval-s``).

A model that cannot be fitted on the data set (``seasonal-naive`` on frames longer than a day,
say) is reported and skipped, with its reason, and the others are fitted, scored and written;
when every model fails the command fails with all the reasons. Models that have something to say
about the data (the calendar bins of ``historical-average``, chosen from the frame length) print
it, and it is saved as their ``description``.

Outputs:

* stdout: with ``--json`` one JSON object ``{model: {horizon: {mae, rmse, wmape}}}`` (a skipped
  model: ``{model: {"skipped": reason}}``) and nothing else (the table then goes to stderr);
  without it, the table.
* ``--out`` (default ``results/predict/``): ``metrics.json`` (the metrics of the fitted models;
  per model the parameter count, seconds per epoch, epochs, best epoch, whether early stopping
  or the time budget ended training, the training's wall and CPU seconds (every epoch's, those
  before a resume included; the CPU figure None after a resume from a checkpoint that lacks it)
  and the description, or
  ``{"skipped": reason}``; and the run's settings), rewritten after each model, ``flow.png``
  (predicted against true flow at the first horizon for the busiest sectors of the test part)
  and ``checkpoints/<model>/`` (``last.pt``, ``best.pt``) for the learned models.

**Training budget**, the same for every learned model (unless ``--option`` changes a training
setting) and Table II's converged protocol, so that a default run gives a converged,
like-for-like comparison: Adam at the paper's learning
rate (5e-4) and weight decay (1e-4), 4,000 training and 4,000 validation windows an epoch
(``--max-windows``, evenly spread), early stopping after ``--patience`` 8 epochs without a better
validation loss (the best epoch's weights are kept), at most ``--epochs`` 200, and at most
``--time-budget-s`` 1,800 s of training wall time per model (no epoch starts after it). On the
6-sector ``synthetic-bb`` every model measured so far stopped early, within 26 minutes (21-104
epochs); on the 24-sector ``synthetic-tg`` the larger models would need more (estimated from
their seconds per epoch). The epochs each model reached, and whether early stopping or the
budget ended it, are printed and saved. Each model trains from its own registered training
settings, changed only by these flags and ``--option KEY=VALUE`` (a ``predictors.make`` keyword
for every model named: a model setting, or a training one without a flag of its own; a model
that does not take it is skipped with the reason).

Interrupted learned runs resume from ``checkpoints/<model>/last.pt`` with ``--resume``.

``--embed`` also runs, right after each learned baseline that has one, its variant behind
TDTGCN's Gaussian-kernel embedding (``stgcn+embed``, ``graph-wavenet+embed``, ``ddstgcn+embed``,
``stsgcn+embed``, ``d2stgnn+embed``; the paper's "for fairness"); those names can also be given
in ``--models`` directly.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

import predictors
from benchmarks.cli_args import parse_options
from benchmarks.plots import plot_forecast
from benchmarks.predict_args import DEFAULT_MODELS, OWN_FLAGS, add_predict_arguments
from benchmarks.tables.store import package_version
from predictors.base import FitReport, forecast_split
from predictors.data import HORIZON, load_dataset
from predictors.metrics import format_table, horizon_metrics
from predictors.neural import NeuralPredictor
from predictors.train import TrainConfig

__all__ = [
    "DEFAULT_MODELS",
    "Scored",
    "add_predict_parser",
    "fit_and_score",
    "own_training",
    "run_predict",
    "with_embedded",
]


def add_predict_parser(subparsers: Any) -> None:
    """Register the ``predict`` subcommand on an ``argparse`` subparsers object (its arguments:
    :mod:`benchmarks.predict_args`)."""
    add_predict_arguments(subparsers).set_defaults(func=run_predict)


def with_embedded(models: tuple[str, ...] | list[str]) -> tuple[str, ...]:
    """``models`` with each baseline's ``+embed`` variant right after it (no duplicates)."""
    from predictors.registry import EMBEDDED

    out: list[str] = []
    for name in models:
        for m in (name, EMBEDDED.get(name)):
            if m is not None and m not in out:
                out.append(m)
    return tuple(out)


def _finite(value: float) -> float | None:
    return value if math.isfinite(value) else None


@dataclass(frozen=True)
class Scored:
    """A fitted predictor's forecasts on the test part and their scores.

    Attributes:
        report: What ``fit`` did.
        fit_seconds: Wall time of ``fit``.
        frames: Forecast frames. # (windows,)
        y_true: True counts. # (windows, horizon, sectors)
        y_pred: Forecast counts. # (windows, horizon, sectors)
        metrics: MAE, RMSE and WMAPE by horizon frame.
    """

    report: FitReport
    fit_seconds: float
    frames: np.ndarray
    y_true: np.ndarray
    y_pred: np.ndarray
    metrics: dict[int, dict[str, float]]


def fit_and_score(
    model: predictors.Predictor,
    dataset: Any,
    config: TrainConfig,
    horizons: tuple[int, ...],
    *,
    max_eval_windows: int | None = None,
    resume: bool = False,
) -> Scored:
    """Fits ``model`` on the training part (a learned one resumes from its ``last.pt`` when
    ``resume``) and scores its forecasts on the test part: what ``predict`` and Table II do."""
    start = time.perf_counter()
    if isinstance(model, NeuralPredictor):
        report = model.fit(dataset, config, resume=resume)
    else:
        report = model.fit(dataset, config)
    fit_seconds = time.perf_counter() - start
    frames, y_true, y_pred = forecast_split(model, dataset, "test", max_windows=max_eval_windows)
    metrics = horizon_metrics(y_true, y_pred, horizons)
    return Scored(report, fit_seconds, frames, y_true, y_pred, metrics)


def flag_training(args: argparse.Namespace, checkpoint_dir: Path, progress: bool) -> dict[str, Any]:
    """The training settings ``predict``'s own flags set, over a model's registered ones; the
    keys ``--option`` may not set (:data:`~benchmarks.predict_args.OWN_FLAGS`)."""
    return {
        "epochs": args.epochs,
        "batch_size": args.batch_size,
        "loss": args.loss,
        "activation_budget_mb": args.activation_budget_mb,
        "patience": args.patience,
        "time_budget_s": args.time_budget_s,
        "max_windows": args.max_windows or None,  # 0: every window
        "max_val_windows": args.max_windows or None,
        "seed": _train_seed(args),
        "device": args.device,
        "checkpoint_dir": str(checkpoint_dir),
        "progress": progress,
    }


def own_training(model: object, **fields: Any) -> TrainConfig:
    """A model's own training settings with some replaced.

    ``predict`` and Table II's cells both train from them, so a model trains alike in either.

    Args:
        model: A predictor; its ``train_config`` (the registry's, or a plug-in's) is the start.
        **fields: :class:`TrainConfig` fields to set (the caller's protocol).

    Returns:
        The settings; from a fresh :class:`TrainConfig` for a model without any.
    """
    own = getattr(model, "train_config", None)
    return dataclasses.replace(own if isinstance(own, TrainConfig) else TrainConfig(), **fields)


def _train_seed(args: argparse.Namespace) -> int:
    """``--train-seed``, or ``--seed`` when it is not given."""
    train_seed = getattr(args, "train_seed", None)
    return int(args.seed if train_seed is None else train_seed)


def _reason(name: str, err: Exception) -> str:
    """Why model ``name`` was skipped: the message, less a leading ``"<name>: "``, with the
    exception type unless it is a ValueError (the package's error for data it cannot use)."""
    text = (str(err) or type(err).__name__).removeprefix(f"{name}: ")
    return text if isinstance(err, ValueError) else f"{type(err).__name__}: {text}"


def run_predict(args: argparse.Namespace) -> int:
    """Run the ``predict`` subcommand; returns the exit status (0 on success).

    A model that fails to build, fit or score is skipped with its reason (printed, and saved as
    ``{"skipped": reason}``); the others are still fitted, scored and written.

    Raises:
        ValueError: Unknown data set or model, bad option value, or every model failed (the
            message lists each reason; the CLI prints it and exits with status 2).
    """
    if args.threads is not None:
        import torch

        torch.set_num_threads(args.threads)
    horizons = tuple(args.horizons)
    models = with_embedded(args.models) if getattr(args, "embed", False) else tuple(args.models)
    if max(horizons) > 15:
        raise ValueError(f"--horizons {horizons}: the predictors forecast at most 15 frames")
    horizon = max(horizons)
    # The default horizon builds every model exactly as before (and plug-ins without a horizon).
    make_options: dict[str, Any] = {} if horizon == HORIZON else {"horizon": horizon}
    options = parse_options(getattr(args, "option", None))
    for key in options:
        if key in OWN_FLAGS:
            raise ValueError(f"--option {key}: predict sets it with {OWN_FLAGS[key]}")
    unknown = [m for m in models if m not in predictors.available()]
    if unknown:
        raise ValueError(
            f"--models: unknown {', '.join(unknown)}; "
            f"available: {', '.join(predictors.available())}"
        )
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    interval_s = getattr(args, "interval_s", None)
    dataset = load_dataset(
        args.dataset, days=args.days, seed=args.seed, interval_s=interval_s, flow=args.flow
    )
    log = sys.stderr if args.json else sys.stdout
    progress = (not args.json) and sys.stderr.isatty()
    print(
        f"data set {dataset.name}: {dataset.num_frames} frames x {dataset.num_sectors} sectors, "
        f"{dataset.interval_s:g} s frames, zero share {float((dataset.counts == 0).mean()):.3f}; "
        f"forecasting {horizon} frames",
        file=log,
    )
    results: dict[str, dict[int, dict[str, float]]] = {}
    details: dict[str, dict[str, Any]] = {}
    skipped: dict[str, str] = {}
    curves: dict[str, np.ndarray] = {}
    frames = np.zeros(0, dtype=np.int64)
    y_true = np.zeros((0, horizon, dataset.num_sectors))
    settings = {
        "dataset": args.dataset,
        "name": dataset.name,
        "frames": dataset.num_frames,
        "sectors": dataset.num_sectors,
        "interval_s": dataset.interval_s,
        "days": args.days,
        "flow": args.flow,
        "seed": args.seed,
        "train_seed": _train_seed(args),
        "epochs": args.epochs,
        "loss": args.loss,
        "max_windows": args.max_windows,
        "max_eval_windows": args.max_eval_windows,
        "models": list(models),
        "options": options,
        "horizons": list(horizons),
        "horizon_frames": horizon,
        "version": package_version(),
    }

    def payload() -> dict[str, Any]:
        scored = {
            name: {str(h): {k: _finite(v) for k, v in per.items()} for h, per in m.items()}
            for name, m in results.items()
        }
        return {name: scored.get(name, {"skipped": skipped.get(name)}) for name in details}

    def write() -> None:
        metrics = {name: m for name, m in payload().items() if name in results}
        (out / "metrics.json").write_text(
            json.dumps({"metrics": metrics, "models": details, "settings": settings}, indent=2)
        )

    def skip(name: str, err: Exception) -> None:
        skipped[name] = _reason(name, err)
        details[name] = {"skipped": skipped[name]}
        print(f"{name}: skipped: {skipped[name]}", file=log)
        write()

    for name in models:
        try:
            model = predictors.make(name, **make_options, **options)
        except Exception as err:  # an option this model does not take: report it, go on
            skip(name, err)
            continue
        # From the model's own training settings (the registry's, and --option's), so that
        # only what predict's flags set changes.
        config = own_training(model, **flag_training(args, out / "checkpoints" / name, progress))
        try:
            scored = fit_and_score(
                model,
                dataset,
                config,
                horizons,
                max_eval_windows=args.max_eval_windows,
                resume=args.resume,
            )
        except Exception as err:  # any failure of one model: report it, keep the others
            skip(name, err)
            continue
        report, frames, y_true = scored.report, scored.frames, scored.y_true
        fit_s = scored.fit_seconds
        results[name] = scored.metrics
        curves[name] = scored.y_pred
        describe = getattr(model, "describe", None)  # a plug-in may predate describe()
        description = describe() if callable(describe) else None
        details[name] = {
            "num_parameters": report.num_parameters,
            "seconds_per_epoch": report.mean_epoch_seconds,
            "epochs": report.epochs,
            "best_epoch": report.best_epoch,
            "stopped_early": report.stopped_early,
            "out_of_time": report.out_of_time,
            "micro_batch_size": report.micro_batch_size,
            "fit_seconds": fit_s,
            "train_seconds": report.train_seconds,
            "train_cpu_seconds": report.train_cpu_seconds,
            "test_windows": len(frames),
            "description": description,
        }
        print(
            f"{name}: {report.num_parameters:,} parameters, {report.epochs} epochs "
            f"({report.mean_epoch_seconds:.2f} s/epoch, best {report.best_epoch}"
            + (", early-stopped" if report.stopped_early else "")
            + (", time budget reached" if report.out_of_time else "")
            + (
                f", micro-batches of {report.micro_batch_size}"
                if 0 < report.micro_batch_size < args.batch_size
                else ""
            )
            + f"), fit {fit_s:.1f} s"
            + (
                f" ({report.train_cpu_seconds:.1f} CPU s of training)"
                if report.train_cpu_seconds is not None and report.epochs
                else ""
            )
            + f", {len(frames)} test windows",
            file=log,
        )
        if description:
            print(f"{name}: {description}", file=log)
        write()
    if not results:
        reasons = "; ".join(f"{name}: {why}" for name, why in skipped.items())
        raise ValueError(f"no model could be fitted on {dataset.name!r}: {reasons}")
    if len(frames):
        plot_forecast(dataset.name, frames, y_true, curves, horizons[0], out / "flow.png")
    print(format_table(results), file=log)
    if skipped:
        print(f"skipped {len(skipped)} of {len(models)} models: {', '.join(skipped)}", file=log)
    print(f"wrote {out / 'metrics.json'} and {out / 'flow.png'}", file=log)
    if args.json:
        print(json.dumps(payload(), indent=2))
    return 0
