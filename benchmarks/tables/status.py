"""Where a sweep stands: ``warehouse-bench tables --status``.

A converged Table II cell trains for minutes to hours in a worker that prints nothing until it
is stored, and a sweep interrupted mid-fit resumes from the cell's last checkpoint. This module
answers "how far is it?" without running anything: every cell of the sweep not yet in its
store is listed with what its files say, a learned model's training progress read from its
``last.pt`` (written after every epoch, :mod:`predictors.train`): the epochs run, the best one
and its validation loss, the epochs since the best against the patience, the minutes trained
and how long ago the last epoch ended (a fit whose last epoch ended long ago is not running).
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from benchmarks.tables.cells import predict_checkpoint_folder
from benchmarks.tables.store import ResultsStore, cell_key

__all__ = ["TrainingProgress", "cell_label", "read_progress", "status_lines", "sweep_status"]

# The fields that tell one cell of a table from another, in the order a label shows them.
_LABEL_FIELDS = ("predictor", "policy", "dataset", "map", "load", "horizon", "seed", "run")


@dataclass(frozen=True)
class TrainingProgress:
    """What a training checkpoint (``last.pt``) says about a fit in progress.

    Attributes:
        epochs: Epochs finished.
        best_epoch: The epoch of the lowest validation loss (1-based).
        best_val: That validation loss.
        bad_epochs: Epochs since the best (early stopping ends the fit at the patience).
        train_seconds: Wall seconds of all its epochs, those before a resume included.
        stopped: Training ended (early stopping, the budget or the cap); the cell still has to
            be scored and stored.
        age_s: Seconds since the checkpoint was written (since the last epoch ended).
    """

    epochs: int
    best_epoch: int
    best_val: float
    bad_epochs: int
    train_seconds: float
    stopped: bool
    age_s: float


def read_progress(path: Path, now: float | None = None) -> TrainingProgress:
    """The progress a training checkpoint records.

    Args:
        path: A ``last.pt`` written by :func:`predictors.train.train_model`.
        now: The time to measure the checkpoint's age from (``time.time()`` when None).

    Raises:
        ValueError: The file is missing, corrupt or not a training checkpoint (its path named).
    """
    from predictors.base import read_checkpoint  # torch: only for a sweep with checkpoints

    payload = read_checkpoint(path, kind="train-state")
    try:
        progress = TrainingProgress(
            epochs=int(payload["epoch"]),
            best_epoch=int(payload["best_epoch"]),
            best_val=float(payload["best_val"]),
            bad_epochs=int(payload["bad_epochs"]),
            train_seconds=float(payload.get("train_seconds", 0.0)),
            stopped=bool(payload.get("stopped", False)),
            age_s=(time.time() if now is None else now) - path.stat().st_mtime,
        )
    except (KeyError, TypeError, ValueError) as err:
        raise ValueError(f"checkpoint {str(path)!r} lacks its training progress ({err!r})") from err
    return progress


def cell_label(cell: dict[str, Any]) -> str:
    """A short description of a cell: the fields that tell it from the other cells of its
    table (``tdtgcn synthetic-ja seed 0 train seed 1``)."""
    parts = []
    for name in _LABEL_FIELDS:
        value = cell.get(name)
        if value is not None:
            named = name in ("predictor", "policy", "dataset", "map")
            parts.append(str(value) if named else f"{name} {value}")
    if "train_seed" in cell:
        parts.append(f"train seed {cell['train_seed']}")
    return " ".join(parts) or cell_key(cell)


def _minutes(seconds: float) -> str:
    return f"{seconds / 60:.0f} min" if seconds >= 59.5 else f"{seconds:.0f} s"


def describe_progress(progress: TrainingProgress, cell: dict[str, Any]) -> str:
    """One line on a fit in progress, against the cell's patience, epoch cap and budget."""
    p = progress
    patience, cap, budget = cell.get("patience"), cell.get("epochs"), cell.get("time_budget_s")
    if p.stopped:
        state = "trained (early stopping), not scored yet"
    elif cap is not None and p.epochs >= cap:
        state = "trained (epoch cap), not scored yet"
    elif budget is not None and p.train_seconds >= budget:
        state = "trained (time budget), not scored yet"
    else:
        state = "training"
    used = f"{p.bad_epochs} of {patience}" if patience else f"{p.bad_epochs}"
    trained = _minutes(p.train_seconds) + (f" of {_minutes(budget)}" if budget else "")
    return (
        f"{state}: epoch {p.epochs}{'' if cap is None else f' of {cap}'}, best {p.best_epoch} "
        f"(validation loss {p.best_val:.4f}; {used} epochs of patience used), {trained} "
        f"trained, checkpoint written {_minutes(p.age_s)} ago"
    )


def cell_status(cell: dict[str, Any], out: Path, now: float | None = None) -> str:
    """What the files of a cell not yet stored say: a fit's progress, or ``not started``."""
    if cell.get("kind") != "predict":
        return "not started"
    last = predict_checkpoint_folder(out, cell) / "last.pt"
    if not last.exists():
        return "not started"
    try:
        progress = read_progress(last, now)
    except ValueError as err:
        return f"checkpoint unreadable, the cell will fail until it is removed: {err}"
    return describe_progress(progress, cell)


def status_lines(
    cells: Sequence[dict[str, Any]],
    store: ResultsStore,
    out: Path,
    desc: str,
    now: float | None = None,
) -> list[str]:
    """The status of a sweep's cells: a count, then each cell not stored yet with its state.

    Args:
        cells: The sweep's cells (as :func:`benchmarks.tables.sweep.run_cells` gets them).
        store: The loaded results store of ``out``.
        out: The sweep's output folder (its checkpoints).
        desc: The sweep's name (``table II``).
        now: The time the checkpoints' ages are measured from (``time.time()`` when None).
    """
    missing: dict[str, dict[str, Any]] = {}
    keys = set()
    for cell in cells:
        key = cell_key(cell)
        keys.add(key)
        if key not in store:
            missing.setdefault(key, cell)
    states = [(cell_label(cell), cell_status(cell, out, now)) for cell in missing.values()]
    begun = sum(state.startswith(("training", "trained (")) for _, state in states)
    head = (
        f"{desc}: {len(keys) - len(missing)} of {len(keys)} cells stored; {len(missing)} not "
        f"yet, {begun} of them partly or fully trained (--status runs none)"
    )
    return [head, *(f"  {label}: {state}" for label, state in states)]


def sweep_status(
    out: Path, planned: Mapping[str, Sequence[tuple[str, list[dict[str, Any]]]]]
) -> list[str]:
    """:func:`status_lines` of every sweep of a ``tables`` run (its planned, non-empty sweeps,
    :func:`benchmarks.tables.plans.plan_sweeps`), read from ``out``; writes nothing."""
    store = ResultsStore(out / "results.jsonl")
    store.load()
    lines: list[str] = []
    for sweeps in planned.values():
        for desc, cells in sweeps:
            if cells:
                lines += status_lines(cells, store, out, desc)
    return lines
