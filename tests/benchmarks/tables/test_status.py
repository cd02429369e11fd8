"""``warehouse-bench tables --status``: a sweep's unstored cells and their training progress."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import pytest

from benchmarks.cli import main
from benchmarks.tables.cells import execute, flow_fields, predict_checkpoint_folder
from benchmarks.tables.plans import SCALES, plan_table2
from benchmarks.tables.status import (
    TrainingProgress,
    cell_label,
    cell_status,
    describe_progress,
    read_progress,
    status_lines,
    sweep_status,
)
from benchmarks.tables.store import ResultsStore
from predictors.base import FORMAT_VERSION, write_checkpoint

CELL = {
    "table": "2",
    "kind": "predict",
    "dataset": "synthetic-ja",
    "seed": 0,
    "predictor": "tdtgcn",
    "epochs": 200,
    "patience": 8,
    "train_seed": 1,
}


def _progress(**changes: object) -> TrainingProgress:
    fields = {
        "epochs": 12,
        "best_epoch": 10,
        "best_val": 0.25634,
        "bad_epochs": 2,
        "train_seconds": 1500.0,
        "stopped": False,
        "age_s": 75.0,
    }
    return TrainingProgress(**{**fields, **changes})  # type: ignore[arg-type]


def _write_train_state(path: Path, **fields: object) -> None:
    payload = {
        "format_version": FORMAT_VERSION,
        "kind": "train-state",
        "name": "tdtgcn",
        "config": {},
        "signature": {},
        "state": {},
        "epoch": 5,
        "bad_epochs": 1,
        "best_epoch": 4,
        "best_val": 0.5,
        "train_seconds": 300.0,
        "stopped": False,
    }
    write_checkpoint(path, {**payload, **fields})


def test_read_progress__reads_the_trainer_fields_and_the_age_from_now(tmp_path: Path) -> None:
    path = tmp_path / "last.pt"
    _write_train_state(path, epoch=7, bad_epochs=3, best_epoch=4, best_val=0.25, stopped=True)
    os.utime(path, (1000.0, 1000.0))
    progress = read_progress(path, now=1090.0)
    assert progress == TrainingProgress(7, 4, 0.25, 3, 300.0, True, 90.0)


def test_read_progress__names_the_file_when_corrupt_or_without_progress(tmp_path: Path) -> None:
    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match=r"corrupt\.pt"):
        read_progress(corrupt)
    bare = tmp_path / "bare.pt"
    write_checkpoint(
        bare,
        {"format_version": FORMAT_VERSION, "kind": "train-state", "name": "x", "config": {},
         "signature": {}, "state": {}},
    )  # fmt: skip
    with pytest.raises(ValueError, match=r"bare\.pt.*lacks its training progress"):
        read_progress(bare)


def test_describe_progress__counts_against_the_cells_patience_cap_and_budget() -> None:
    assert describe_progress(_progress(), CELL) == (
        "training: epoch 12 of 200, best 10 (validation loss 0.2563; 2 of 8 epochs of patience "
        "used), 25 min trained (2.1 min an epoch), checkpoint written 1.2 min ago"
    )
    budgeted = {**CELL, "time_budget_s": 10800.0}
    assert describe_progress(_progress(age_s=30.0), budgeted).endswith(
        "25 min of 180 min trained (2.1 min an epoch), checkpoint written 30 s ago"
    )
    stopped = describe_progress(_progress(stopped=True, bad_epochs=8), CELL)
    assert stopped.startswith("trained (early stopping), not scored yet: epoch 12 of 200")
    assert describe_progress(_progress(epochs=200), CELL).startswith("trained (epoch cap)")
    over = describe_progress(_progress(train_seconds=10800.0), budgeted)
    assert over.startswith("trained (time budget), not scored yet")
    no_protocol = {k: v for k, v in CELL.items() if k not in ("patience", "epochs")}
    assert "epoch 12, best 10 (validation loss 0.2563; 2 epochs of patience used)" in (
        describe_progress(_progress(), no_protocol)
    )


def test_cell_label__names_what_tells_cells_apart() -> None:
    assert cell_label(CELL) == "tdtgcn synthetic-ja seed 0 train seed 1"
    simulate = {"table": "3", "kind": "simulate", "policy": "null-km", "map": "small",
                "seed": 10, "run": 0, "horizon": 5}  # fmt: skip
    assert cell_label(simulate) == "null-km small horizon 5 seed 10 run 0"
    ablation = {"table": "6", "kind": "simulate", "policy": "hybrid-km", "variant": "v0",
                "map": "small", "seed": 10}  # fmt: skip
    assert cell_label(ablation) == "hybrid-km v0 small seed 10"
    lifelong = {"table": "4", "kind": "lifelong", "policy": "greedy", "map": "small",
                "scenario": "lifelong-7d", "seed": 0}  # fmt: skip
    assert cell_label(lifelong) == "greedy small lifelong-7d seed 0"
    assert cell_label({"kind": "odd"}) == '{"kind":"odd"}'  # no label field: the key


def test_status_lines__lists_the_unstored_cells_with_their_checkpoints(tmp_path: Path) -> None:
    store = ResultsStore(tmp_path / "results.jsonl")
    stored = {**CELL, "train_seed": 0}
    store.append("2", "predict", stored, {"h3": {"wmape": 0.33}})
    training = {**CELL, "train_seed": 1}
    _write_train_state(predict_checkpoint_folder(tmp_path, training) / "last.pt")
    broken = {**CELL, "train_seed": 2}
    broken_path = predict_checkpoint_folder(tmp_path, broken) / "last.pt"
    broken_path.parent.mkdir(parents=True)
    broken_path.write_bytes(b"\x00")
    fresh = {**CELL, "predictor": "stgcn"}
    baseline = {"table": "2", "kind": "predict", "dataset": "synthetic-ja", "seed": 0,
                "predictor": "last-value"}  # fmt: skip
    cells = [stored, training, broken, fresh, baseline, dict(fresh)]  # a repeat counts once
    lines = status_lines(cells, store, tmp_path, "table II", now=1e12)
    assert lines[0] == (
        "table II: 1 of 5 cells stored; 4 to run, 1 of them partly or fully trained "
        "(--status runs none)"
    )
    assert len(lines) == 5
    assert lines[1].startswith(
        "  tdtgcn synthetic-ja seed 0 train seed 1: training: epoch 5 of 200, best 4"
    )
    assert lines[2].startswith(
        "  tdtgcn synthetic-ja seed 0 train seed 2: checkpoint unreadable, the cell will fail"
    )
    assert str(broken_path) in lines[2]
    assert lines[3] == "  stgcn synthetic-ja seed 0 train seed 1: not started"
    assert lines[4] == "  last-value synthetic-ja seed 0: not started"
    assert cell_status({"kind": "simulate"}, tmp_path) == "not started"


def test_status_lines__a_stored_train_cell_without_its_checkpoint_trains_again(
    tmp_path: Path,
) -> None:
    """The sweep retrains a stored ``train`` cell whose checkpoint file was deleted
    (:func:`benchmarks.tables.sweep.pending_cells`); the status says so."""
    store = ResultsStore(tmp_path / "results.jsonl")
    kept = {"table": "train", "kind": "train", "predictor": "stgcn", "map": "small", "seed": 0}
    gone = {**kept, "seed": 1}
    for cell in (kept, gone):
        name = f"checkpoints/seed{cell['seed']}.pt"
        store.append("train", "train", cell, {"checkpoint": name})
    (tmp_path / "checkpoints").mkdir()
    (tmp_path / "checkpoints/seed0.pt").write_bytes(b"model")
    lines = status_lines([kept, gone], store, tmp_path, "table III predictors")
    assert lines == [
        "table III predictors: 2 of 2 cells stored; 1 to run, 0 of them partly or fully "
        "trained (--status runs none)",
        "  stgcn small seed 1: stored, but its checkpoint is gone: trains again",
    ]


def test_sweep_status__notes_unreadable_store_lines_and_skips_empty_sweeps(
    tmp_path: Path,
) -> None:
    store = ResultsStore(tmp_path / "results.jsonl")
    store.append("2", "predict", CELL, {"h3": {"wmape": 0.33}})
    with store.path.open("a") as handle:
        handle.write('{"key": "cut sho')  # a row half-written when a run was killed
    planned = {"2": [("table II", [CELL])], "3": [("table III predictors", []), ("table III", [])]}
    lines = sweep_status(tmp_path, planned)
    assert len(lines) == 2
    assert lines[0].startswith(f"{store.path}: 1 unreadable line(s)")
    assert lines[0].endswith("their cells run again")
    assert lines[1].startswith("table II: 1 of 1 cells stored; 0 to run")


def test_status__reads_the_checkpoint_a_real_fit_leaves(tmp_path: Path) -> None:
    """A cell trained but not stored (killed between its fit and its row) shows as trained by
    the epoch cap: the trainer's own ``last.pt``, not a hand-written one."""
    scale = dataclasses.replace(
        SCALES["smoke"],
        dataset_days=2.0,
        predict_epochs=2,
        predict_windows=16,
        eval_windows=16,
        predict_patience=8,
        predict_train_seeds=(3,),
        profiles=("synthetic-bb",),
    )
    cell = {**plan_table2(scale, ["stgcn"])[0], **flow_fields("wave")}
    execute(cell, tmp_path)  # not appended to any store
    store = ResultsStore(tmp_path / "results.jsonl")
    lines = status_lines([cell], store, tmp_path, "table II")
    assert lines[1].startswith(
        "  stgcn synthetic-bb seed 0 train seed 3: trained (epoch cap), not scored yet: "
        "epoch 2 of 2, best "
    )


def test_tables_status__lists_cells_runs_none_and_writes_nothing_through_the_cli(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    base = ["tables", "--table", "2", "--out", str(tmp_path), "--no-plots", "--no-progress",
            "--profiles", "synthetic-bb"]  # fmt: skip
    assert main([*base, "--predictors", "zero"]) == 0
    files = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    capsys.readouterr()
    assert main([*base, "--predictors", "zero", "last-value", "--status"]) == 0
    assert capsys.readouterr().out == (
        "table II: 1 of 2 cells stored; 1 to run, 0 of them partly or fully trained "
        "(--status runs none)\n  last-value synthetic-bb seed 0: not started\n"
    )
    # Nothing ran and nothing was rewritten: not the store, not the tables.
    assert {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()} == files
    fresh = tmp_path / "fresh"
    assert main(["tables", "--table", "2", "--out", str(fresh), "--status"]) == 0
    assert not fresh.exists()


def test_sweep_status__lists_temporary_files_left_under_out(tmp_path: Path) -> None:
    folder = predict_checkpoint_folder(tmp_path, CELL)
    folder.mkdir(parents=True)
    leftover = folder / "last.pt.0123abcd.tmp"
    leftover.write_bytes(b"\0" * 2**20)
    lines = sweep_status(tmp_path, {"2": [("table II", [CELL])]})
    assert lines[-1] == (
        f"1 temporary file(s) under {tmp_path} (1.0 MiB): writes in progress, or left by a "
        f"killed process; safe to delete while no sweep writes there: {leftover}"
    )
    leftover.unlink()
    assert len(sweep_status(tmp_path, {"2": [("table II", [CELL])]})) == 2  # no such note
