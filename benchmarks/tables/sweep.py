"""Running the cells of a sweep: inline, on a process pool or on Ray, storing each at once.

:func:`run_cells` runs the cells not yet in a :class:`~benchmarks.tables.store.ResultsStore` and
appends each one the moment it finishes, so an interrupted sweep resumes where it stopped and
loses no finished cell. ``backend="local"`` runs inline for one worker, else on a spawn process
pool that drops the queued cells on Ctrl-C; ``backend="ray"`` submits them as Ray tasks (to the
cluster at ``RAY_ADDRESS`` when set, a local Ray otherwise).
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from benchmarks.tables.store import ResultsStore, cell_key

__all__ = ["SweepReport", "pending_cells", "run_cells"]


@dataclass
class SweepReport:
    """What :func:`run_cells` did: cells already stored, run now, and failed (with the error)."""

    skipped: int = 0
    ran: int = 0
    failed: list[tuple[dict[str, Any], str]] = field(default_factory=list)


def pending_cells(
    cells: Iterable[dict[str, Any]], store: ResultsStore, out: Path
) -> list[dict[str, Any]]:
    """The cells a sweep runs: those not in ``store`` and the stored ``train`` cells whose
    checkpoint file is gone, each once (a plan may list a cell twice), in plan order."""
    todo, seen = [], set()
    for cell in cells:
        key = cell_key(cell)
        if key in seen:
            continue  # the same cell twice in a plan runs once
        seen.add(key)
        row = store.get(key)
        if row is None:
            todo.append(cell)
        elif cell["kind"] == "train" and not (out / row["metrics"]["checkpoint"]).exists():
            todo.append(cell)  # its checkpoint was deleted: train again
    return todo


def run_cells(
    cells: Sequence[dict[str, Any]],
    store: ResultsStore,
    out: Path,
    *,
    backend: str = "local",
    workers: int = 1,
    desc: str = "cells",
    progress: bool = True,
    execute: Callable[[dict[str, Any], str | Path], tuple[dict[str, Any], float]] | None = None,
) -> SweepReport:
    """Runs the cells not yet in ``store`` and appends each one the moment it finishes.

    Args:
        cells: Cell configurations (see :mod:`benchmarks.tables.cells`).
        store: The results store (its owner process: this one).
        out: The sweep's output folder (checkpoints, flow samples).
        backend: ``local`` (inline for one worker, else a process pool) or ``ray``.
        workers: Processes of the pool (``local``) or CPUs of a local Ray (``ray``).
        desc: Progress bar label.
        progress: Show a progress bar (on stderr).
        execute: The cell runner (tests inject one); :func:`benchmarks.tables.cells.execute`
            by default.

    Returns:
        Counts of skipped and run cells and the failures; a failed cell does not stop the others
        and is not stored, so the next run retries it.
    """
    from tqdm import tqdm

    if execute is None:
        from benchmarks.tables.cells import execute
    assert execute is not None
    todo = pending_cells(cells, store, out)
    total = len({cell_key(c) for c in cells})
    report = SweepReport(skipped=total - len(todo))
    bar = tqdm(total=total, initial=report.skipped, desc=desc, disable=not progress, unit="cell")

    def finish(cell: dict[str, Any], result: tuple[dict[str, Any], float] | BaseException) -> None:
        if isinstance(result, BaseException):
            report.failed.append((cell, f"{type(result).__name__}: {result}"))
            print(f"\nfailed: {result}", file=sys.stderr)
        else:
            metrics, wall = result
            try:
                store.append(cell["table"], cell["kind"], cell, metrics, wall_s=wall)
                report.ran += 1
            except Exception as err:  # e.g. a metric that is not JSON: the cell failed
                report.failed.append((cell, f"could not store the result: {err}"))
        bar.update(1)

    try:
        if backend == "ray":
            _run_ray(todo, out, workers, execute, finish)
        elif backend != "local":
            raise ValueError(f"unknown backend {backend!r}; use local or ray")
        elif workers <= 1 or len(todo) <= 1:
            for cell in todo:
                try:
                    finish(cell, execute(cell, out))
                except Exception as err:  # reported, the sweep goes on
                    finish(cell, err)
        else:
            # Fresh interpreters (spawn), not forks of this one: torch's threads and the progress
            # bar's monitor thread do not survive a fork, and plug-ins resolve as on any OS.
            pool = ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn"))
            try:
                futures: dict[Future[Any], dict[str, Any]] = {
                    pool.submit(execute, cell, str(out)): cell for cell in todo
                }
                while futures:
                    done, _ = wait(futures, return_when=FIRST_COMPLETED)
                    for future in done:
                        cell = futures.pop(future)
                        error = future.exception()
                        finish(cell, error if error is not None else future.result())
            except BaseException:
                # Ctrl-C (or a broken pool): drop the queued cells at once; the finished ones
                # are already stored and the next run starts from there.
                pool.shutdown(wait=False, cancel_futures=True)
                raise
            pool.shutdown(wait=True)
    finally:
        bar.close()
    return report


def _run_ray(
    todo: Sequence[dict[str, Any]],
    out: Path,
    workers: int,
    execute: Callable[..., Any],
    finish: Callable[[dict[str, Any], Any], None],
) -> None:
    try:
        import ray
    except ImportError:
        raise ValueError(
            "--backend ray needs Ray: pip install -c constraints.txt -e '.[ray]'"
        ) from None
    if not todo:
        return
    started = not ray.is_initialized()
    if started:
        address = os.environ.get("RAY_ADDRESS")
        if address:  # a cluster: its size, not --workers, sets the parallelism
            ray.init(address=address)
        else:
            ray.init(num_cpus=max(1, workers), include_dashboard=False)
    task = ray.remote(num_cpus=1)(execute)
    pending = {task.remote(cell, str(out.resolve())): cell for cell in todo}
    try:
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                cell = pending.pop(ref)
                try:
                    finish(cell, ray.get(ref))
                except Exception as err:  # a RayTaskError wraps the cell's own error
                    finish(cell, err)
    except BaseException:
        for ref in pending:
            ray.cancel(ref)
        raise
    finally:
        if started:
            ray.shutdown()
