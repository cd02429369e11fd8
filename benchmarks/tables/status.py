"""Where a sweep stands: ``warehouse-bench tables --status``.

A converged Table II cell trains for minutes to hours in a worker that prints nothing until it
is stored, and a sweep interrupted mid-fit resumes from the cell's last checkpoint. This module
answers "how far is it?" without running anything: each sweep's stored cells are counted and
every cell the sweep would run is listed. A Table II model with a ``last.pt`` (written after
every epoch, :mod:`predictors.train`) shows its training progress: the epochs run, the best one
and its validation loss, the epochs since the best against the patience, the minutes trained
and how long ago the last epoch ended (a fit whose last epoch ended long ago is not running).
Every other cell (a ``train`` or episode cell among them) is ``not started``, or stored with
its checkpoint deleted, which the sweep trains again.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from benchmarks.tables.cells import predict_checkpoint_folder
from benchmarks.tables.store import ResultsStore, cell_key
from benchmarks.tables.sweep import pending_cells
from warehouse_env.files import leftover_temporaries

__all__ = [
    "TrainingProgress",
    "cell_label",
    "cell_status",
    "describe_progress",
    "read_progress",
    "status_lines",
    "sweep_status",
]

# The fields that tell one cell of a table from another, in the order a label shows them
# (Table VI's cells differ by their variant, Table IV's by their scenario).
_LABEL_FIELDS = (
    "predictor",
    "policy",
    "variant",
    "dataset",
    "map",
    "scenario",
    "load",
    "horizon",
    "seed",
    "run",
)
_NAMED = ("predictor", "policy", "variant", "dataset", "map", "scenario")  # shown bare


@dataclass(frozen=True)
class TrainingProgress:
    """What a training checkpoint (``last.pt``) says about a fit in progress.

    Attributes:
        epochs: Epochs finished.
        best_epoch: The epoch of the lowest validation loss (1-based).
        best_val: That validation loss.
        bad_epochs: Epochs since the best (early stopping ends the fit at the patience).
        train_seconds: Wall seconds of all its epochs, those before a resume included.
        stopped: Early stopping ended the fit (the cap and the budget are told by the cell's
            ``epochs`` and ``time_budget_s``, :func:`describe_progress`).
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
    from predictors.base import read_checkpoint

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
    except FileNotFoundError as err:  # removed since it was read
        raise ValueError(f"checkpoint {str(path)!r} is gone") from err
    except (KeyError, TypeError, ValueError) as err:
        raise ValueError(f"checkpoint {str(path)!r} lacks its training progress ({err!r})") from err
    return progress


def cell_label(cell: dict[str, Any]) -> str:
    """A short description of a cell.

    Args:
        cell: A planned cell.

    Returns:
        The fields that tell it from the other cells of its table, names bare and numbers
        named (``tdtgcn synthetic-ja seed 0 train seed 1``); its key when it has none of them.
    """
    parts = []
    for name in _LABEL_FIELDS:
        value = cell.get(name)
        if value is not None:
            parts.append(str(value) if name in _NAMED else f"{name} {value}")
    if "train_seed" in cell:
        parts.append(f"train seed {cell['train_seed']}")
    return " ".join(parts) or cell_key(cell)


def _size(path: Path) -> int:
    """Bytes of ``path``; 0 when it is gone (a write in progress renamed it since)."""
    try:
        return path.stat().st_size
    except FileNotFoundError:
        return 0


def _minutes(seconds: float) -> str:
    """``42 s``, ``2.5 min`` or ``25 min``: a duration to the precision a reader needs."""
    if seconds < 59.5:
        return f"{seconds:.0f} s"
    return f"{seconds / 60:.1f} min" if seconds < 595 else f"{seconds / 60:.0f} min"


def describe_progress(progress: TrainingProgress, cell: dict[str, Any]) -> str:
    """One line on a fit, against the cell's patience, epoch cap and time budget.

    Args:
        progress: What the fit's ``last.pt`` says.
        cell: Its Table II cell (``patience``, ``epochs`` and ``time_budget_s`` when set).

    Returns:
        ``training: ...`` or, when the fit has ended (early stopping, the cap or the budget)
        and the cell is still to be scored, ``trained (what ended it), not scored yet: ...``.
    """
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
    pace = f" ({_minutes(p.train_seconds / p.epochs)} an epoch)" if p.epochs > 0 else ""
    return (
        f"{state}: epoch {p.epochs}{'' if cap is None else f' of {cap}'}, best {p.best_epoch} "
        f"(validation loss {p.best_val:.4f}; {used} epochs of patience used), {trained} "
        f"trained{pace}, checkpoint written {_minutes(p.age_s)} ago"
    )


def cell_status(cell: dict[str, Any], out: Path, now: float | None = None) -> str:
    """The state of a cell not stored yet, from its files under ``out``.

    Args:
        cell: The cell.
        out: The sweep's output folder.
        now: The time the checkpoint's age is measured from (``time.time()`` when None).

    Returns:
        A Table II fit's progress (:func:`describe_progress`), a note that its checkpoint is
        unreadable (the cell fails until the file is removed), or ``not started``.
    """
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
    """The status of one sweep: a count, then each cell it would run with its state.

    Args:
        cells: The sweep's cells (as :func:`benchmarks.tables.sweep.run_cells` gets them).
        store: The loaded results store of ``out``.
        out: The sweep's output folder (its checkpoints).
        desc: The sweep's name (``table II``).
        now: The time the checkpoints' ages are measured from (``time.time()`` when None).

    Returns:
        ``desc: S of N cells stored; M to run, T of them partly or fully trained``, then one
        indented ``label: state`` line per cell to run (:func:`pending_cells`, plan order).
    """
    keys = {cell_key(cell) for cell in cells}
    stored = sum(key in store for key in keys)
    states = []
    for cell in pending_cells(cells, store, out):
        if cell_key(cell) in store:  # a train cell whose checkpoint was deleted
            state = "stored, but its checkpoint is gone: trains again"
        else:
            state = cell_status(cell, out, now)
        states.append((cell_label(cell), state))
    begun = sum(state.startswith(("training", "trained (")) for _, state in states)
    head = (
        f"{desc}: {stored} of {len(keys)} cells stored; {len(states)} to run, {begun} of them "
        "partly or fully trained (--status runs none)"
    )
    return [head, *(f"  {label}: {state}" for label, state in states)]


def sweep_status(
    out: Path,
    planned: Mapping[str, Sequence[tuple[str, list[dict[str, Any]]]]],
    now: float | None = None,
) -> list[str]:
    """The status of every sweep of a ``tables`` run, read from ``out`` (nothing written there).

    Args:
        out: The run's output folder (``--out``); it need not exist.
        planned: Its sweeps per table (:func:`benchmarks.tables.plans.plan_sweeps`); the empty
            ones are left out.
        now: The time the checkpoints' ages are measured from (``time.time()`` when None).

    Returns:
        A note on unreadable store lines when there are any, :func:`status_lines` of each
        sweep, then a note on temporary files left under ``out``
        (:func:`warehouse_env.files.leftover_temporaries`) when there are any.
    """
    store = ResultsStore(out / "results.jsonl")
    store.load()
    lines: list[str] = []
    if store.skipped_lines:
        lines.append(
            f"{store.path}: {len(store.skipped_lines)} unreadable line(s) "
            f"{store.skipped_lines[:5]} (cut short by an interrupted run): their cells run again"
        )
    for sweeps in planned.values():
        for desc, cells in sweeps:
            if cells:
                lines += status_lines(cells, store, out, desc, now)
    leftovers = leftover_temporaries(out)
    if leftovers:
        size = sum(_size(p) for p in leftovers) / 2**20
        shown = ", ".join(str(p) for p in leftovers[:3]) + (", ..." if len(leftovers) > 3 else "")
        lines.append(
            f"{len(leftovers)} temporary file(s) under {out} ({size:.1f} MiB): writes in "
            f"progress, or left by a killed process; safe to delete while no sweep writes "
            f"there: {shown}"
        )
    return lines
