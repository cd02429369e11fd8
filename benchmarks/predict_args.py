"""The arguments of ``warehouse-bench predict`` (:mod:`benchmarks.predict` runs them).

A module of its own so that the command's options, their defaults and their checks read at one
sitting apart from what the command does with them.
"""

from __future__ import annotations

import argparse
import math
from typing import Any

import predictors
from benchmarks.cli_args import TRAIN_LOSSES, positive_int, positive_seconds
from predictors.metrics import HORIZONS
from predictors.train import TrainConfig
from warehouse_env.flow.common import FLOWS

__all__ = [
    "DEFAULT_EPOCHS",
    "DEFAULT_MAX_WINDOWS",
    "DEFAULT_MODELS",
    "DEFAULT_PATIENCE",
    "DEFAULT_TIME_BUDGET_S",
    "OWN_FLAGS",
    "add_predict_arguments",
]

OWN_FLAGS = {
    "epochs": "--epochs",
    "batch_size": "--batch-size",
    "loss": "--loss",
    "activation_budget_mb": "--activation-budget-mb",
    "patience": "--patience",
    "time_budget_s": "--time-budget-s",
    "max_windows": "--max-windows",
    "max_val_windows": "--max-windows",
    "seed": "--seed / --train-seed",
    "device": "--device",
    "checkpoint_dir": "--out",
    "progress": "--json",
    "horizon": "--horizons",
}
"""Training settings ``predict`` sets from flags of its own, which ``--option`` may not set."""

DEFAULT_TIME_BUDGET_S = 1800.0  # per learned model: a default run is a like-for-like comparison
DEFAULT_EPOCHS = 200  # Table II's converged protocol: early stopping ends a run, not the cap
DEFAULT_PATIENCE = 8
DEFAULT_MAX_WINDOWS = 4000
DEFAULT_MODELS = ("zero", "last-value", "historical-average", "seasonal-naive", "stgcn")


def _int_list(text: str) -> tuple[int, ...]:
    try:
        values = tuple(int(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected integers separated by commas, got {text!r}"
        ) from None
    if not values or min(values) < 1:
        raise argparse.ArgumentTypeError(f"expected positive integers, got {text!r}")
    return values


def _budget_mb(text: str) -> float | None:
    """``--activation-budget-mb``: a positive number of MiB, or ``none`` (never split)."""
    if text.strip().lower() == "none":
        return None
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected a number of MiB or 'none' (never split), got {text!r}"
        ) from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(
            f"expected a positive number of MiB or 'none' (never split), got {text!r}"
        )
    return value


def _name_list(text: str) -> tuple[str, ...]:
    names = tuple(v.strip() for v in text.split(",") if v.strip())
    if not names:
        raise argparse.ArgumentTypeError("expected at least one model name")
    return names


def add_predict_arguments(subparsers: Any) -> argparse.ArgumentParser:
    """Adds the ``predict`` subcommand's parser, with its arguments, to a subparsers object.

    Args:
        subparsers: What ``argparse.ArgumentParser.add_subparsers`` returned.

    Returns:
        The ``predict`` parser; :func:`benchmarks.predict.add_predict_parser` sets what it runs.
    """
    p = subparsers.add_parser(
        "predict",
        help="train and evaluate task-flow predictors on a data set",
        description=(
            "Trains each model on the training part (70%) of a data set, early-stopped on the "
            "validation part (20%), and prints MAE, RMSE and WMAPE (unmasked) per horizon frame "
            "on the test part (10%). Writes metrics.json, flow.png and checkpoints under --out."
        ),
    )
    p.add_argument(
        "--dataset",
        required=True,
        metavar="NAME_OR_FILE",
        help="a synthetic profile (synthetic-tg, synthetic-ja, synthetic-bb) or a .npz/.csv file",
    )
    p.add_argument(
        "--interval-s",
        type=positive_seconds,
        metavar="SECONDS",
        help="the frame length of the data set file: CSV timestamps off its grid are an error "
        "naming the row; an .npz without interval_s needs it (default: the file's own, a CSV's "
        "inferred from its timestamps)",
    )
    p.add_argument(
        "--models",
        type=_name_list,
        default=DEFAULT_MODELS,
        metavar="LIST",
        help=f"comma-separated predictors (default {','.join(DEFAULT_MODELS)}); "
        f"available: {','.join(predictors.available())}",
    )
    p.add_argument(
        "--horizons",
        type=_int_list,
        default=HORIZONS,
        metavar="H,H,...",
        help="horizon frames to report (default 3,5,10,15; at most 15); the models forecast "
        "max(H) frames, and the series must hold at least 10 * (12 + max(H)) frames",
    )
    p.add_argument(
        "--epochs",
        type=int,
        default=DEFAULT_EPOCHS,
        metavar="E",
        help=f"max epochs (default {DEFAULT_EPOCHS}: early stopping ends a run first)",
    )
    p.add_argument(
        "--max-windows",
        type=int,
        default=DEFAULT_MAX_WINDOWS,
        metavar="N",
        help="training (and validation) windows an epoch, evenly spread (default "
        f"{DEFAULT_MAX_WINDOWS}, Table II's converged protocol; 0: every window)",
    )
    p.add_argument(
        "--max-eval-windows", type=positive_int, metavar="N", help="cap the scored test windows"
    )
    p.add_argument(
        "--days", type=float, metavar="D", help="days to generate for a profile (default 60)"
    )
    p.add_argument(
        "--seed", type=int, default=0, metavar="S", help="data seed, and training seed by default"
    )
    p.add_argument(
        "--train-seed",
        type=int,
        metavar="S",
        help="training seed of the learned models (default --seed): Table II's --train-seeds "
        "train on the data of seed 0",
    )
    p.add_argument(
        "--flow",
        choices=FLOWS,
        default="wave",
        help="task flow of a synthetic profile: wave (default) or poisson (legacy)",
    )
    p.add_argument("--batch-size", type=int, default=64)
    p.add_argument(
        "--loss",
        choices=TRAIN_LOSSES,
        default="mae",
        help="point loss of the learned models (default mae, the paper's, which forecasts the "
        "median; mse or poisson forecast the mean, what a decision acts on; poisson weighs "
        "errors by the count's own noise, for sparse or zero-heavy counts)",
    )
    p.add_argument(
        "--activation-budget-mb",
        type=_budget_mb,
        default=TrainConfig.activation_budget_mb,
        metavar="MB",
        help="MiB of activations one forward/backward pass may save; a batch that would save "
        "more is split into micro-batches whose gradients are summed, so the optimiser still "
        "steps once per batch (measured per model; default %(default)g, which splits only "
        "on hundreds of sectors; 'none': never split)",
    )
    p.add_argument(
        "--patience",
        type=int,
        default=DEFAULT_PATIENCE,
        help=f"early-stopping patience in epochs (default {DEFAULT_PATIENCE})",
    )
    p.add_argument(
        "--time-budget-s",
        type=positive_seconds,
        default=DEFAULT_TIME_BUDGET_S,
        metavar="SECONDS",
        help="wall seconds of training per learned model: no epoch starts after it, so every "
        f"model gets the same time (default {DEFAULT_TIME_BUDGET_S:g}: with --epochs "
        f"{DEFAULT_EPOCHS} and --patience {DEFAULT_PATIENCE}, each model trains until it stops "
        "improving or 30 minutes have passed)",
    )
    p.add_argument("--device", default="auto", help="auto (CUDA when present), cpu, cuda[:N]")
    p.add_argument(
        "--threads", type=positive_int, metavar="T", help="torch CPU threads (default: torch's)"
    )
    p.add_argument("--resume", action="store_true", help="resume learned models from last.pt")
    p.add_argument(
        "--embed",
        action="store_true",
        help="also run each learned backbone behind the Gaussian-kernel embedding "
        "(stgcn+embed, graph-wavenet+embed, ddstgcn+embed, stsgcn+embed, d2stgnn+embed)",
    )
    p.add_argument(
        "--option",
        action="append",
        metavar="KEY=VALUE",
        help="a predictors.make keyword for every model named, repeatable: a model setting "
        "(mixture_components=1, dropout=0.1, input_frames=24) or a training one that has no "
        "flag of its own (aux_weight=0, std_weight=0, lr=0.001); a model that does not take it "
        "is skipped with the reason",
    )
    p.add_argument("--out", default="results/predict", help="output folder")
    p.add_argument("--json", action="store_true", help="print one JSON object only on stdout")
    return p
