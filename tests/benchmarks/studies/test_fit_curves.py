"""Tests of the learning-curve study of Table II's fits (benchmarks/studies/fit_curves.py)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from benchmarks.studies.fit_curves import (
    best_by_epoch,
    cell_curves,
    fit_curves,
    main,
    summarise,
    summary_table,
)
from benchmarks.tables.cells import predict_checkpoint_folder
from benchmarks.tables.store import cell_key


def _row(predictor: str, seed: int, val: list[float] | None, train: list[float] | None = None,
         dataset: str = "synthetic-ja", epochs: int | None = None) -> dict:  # fmt: skip
    config = {"kind": "predict", "dataset": dataset, "flow": "wave", "days": 60.0,
              "epochs": 200, "max_windows": 4000, "patience": 8, "seed": 0,
              "train_seed": seed, "predictor": predictor}  # fmt: skip
    metrics: dict = {"h3": {"mae": 0.1, "rmse": 0.1, "wmape": 0.3}, "stopped": "early stopping"}
    metrics["epochs_run"] = epochs if epochs is not None else len(val or [])
    if val is not None:
        metrics.update(val_loss=val, train_loss=train or [v + 0.1 for v in val])
        metrics["best_epoch"] = 1 + val.index(min(val))
    return {"key": cell_key(config), "config": config, "metrics": metrics}


def test_best_by_epoch__is_the_lowest_loss_so_far_and_none_past_the_runs_end() -> None:
    val = [0.5, 0.4, 0.45, 0.3]
    assert best_by_epoch(val, 1) == 0.5
    assert best_by_epoch(val, 3) == 0.4  # the rise at epoch 3 does not count
    assert best_by_epoch(val, 4) == 0.3
    assert best_by_epoch(val, 5) is None  # stopped before epoch 5
    with pytest.raises(ValueError, match="epoch must be >= 1"):
        best_by_epoch(val, 0)


def test_summarise__means_over_seeds_at_equal_epochs_with_hand_computed_intervals() -> None:
    fits, _ = fit_curves(
        [
            _row("a", 0, [0.5, 0.4, 0.45], train=[0.6, 0.5, 0.4]),
            _row("a", 1, [0.6, 0.3, 0.35, 0.2], train=[0.7, 0.4, 0.3, 0.2]),
            _row("b", 0, [0.3, 0.25]),
        ],
        Path("unused"),
        "synthetic-ja",
    )
    entries = summarise(fits, [2, 4])
    assert [e["predictor"] for e in entries] == ["b", "a"]  # by the best loss by epoch 2
    a = entries[1]
    mean, half, n = a["best_val_at_2"]
    # (0.4 + 0.3) / 2; half-width t(0.975, 1) * sd / sqrt(2) = 12.706 * 0.07071 / 1.4142.
    assert mean == pytest.approx(0.35) and n == 2 and half == pytest.approx(0.6353, abs=1e-4)
    assert a["train_at_2"][0] == pytest.approx(0.45)
    assert a["best_val_at_4"] == (pytest.approx(0.2), 0.0, 1)  # one run reached epoch 4
    assert a["best_val"][0] == pytest.approx(0.3)  # (0.4 + 0.2) / 2
    assert a["best_epochs"] == (2, 4)
    assert entries[0]["best_val_at_4"] is None and entries[0]["train_at_4"] is None
    table = summary_table(entries, [2, 4])
    assert "| b | 0 | 0.2500 |" in table
    assert "0.2000 (1 of 2)" in table and "- (stopped before)" in table


def test_cell_curves__reads_an_older_cell_from_its_runs_checkpoint(tmp_path: Path) -> None:
    import torch

    from predictors.base import FORMAT_VERSION

    row = _row("tdtgcn", 0, None, epochs=3)
    assert cell_curves(row, tmp_path) is None  # no checkpoint there: no curves, no error
    folder = predict_checkpoint_folder(tmp_path, row["config"])
    folder.mkdir(parents=True)
    saved = {"format_version": FORMAT_VERSION, "kind": "train-state", "name": "tdtgcn",
             "config": {}, "signature": {}, "state": {}, "train_loss": [0.5, 0.4, 0.35],
             "val_loss": [0.45, 0.42, 0.43]}  # fmt: skip
    torch.save(saved, folder / "last.pt")
    curves = cell_curves(row, tmp_path)
    assert curves is not None
    assert curves["val_loss"] == [0.45, 0.42, 0.43] and curves["train_loss"] == [0.5, 0.4, 0.35]
    assert curves["source"] == str(folder / "last.pt")
    (folder / "last.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match=r"last\.pt.*corrupt"):
        cell_curves(row, tmp_path)


def test_cell_curves__a_cells_own_curves_win_and_a_statistical_cell_has_none() -> None:
    row = _row("stgcn", 0, [0.3, 0.2], train=[0.4, 0.3])
    assert cell_curves(row, Path("unused")) == {
        "train_loss": [0.4, 0.3], "val_loss": [0.3, 0.2], "source": "cell",
    }  # fmt: skip
    assert cell_curves(_row("last-value", 0, None, epochs=0), Path("unused")) is None


def test_fit_curves_command__writes_the_summary_and_the_plot_and_names_cells_without_curves(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rows = [
        _row("tdtgcn", 0, [0.5, 0.3, 0.31]),
        _row("stgcn", 0, [0.6, 0.4]),
        _row("stgcn", 1, None, epochs=5),  # an older cell whose checkpoint is gone
        _row("last-value", 0, None, epochs=0),  # nothing trained: not a fit
        _row("tdtgcn", 0, [0.1], dataset="synthetic-bb"),  # another data set
    ]
    (tmp_path / "results.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    out, plot = tmp_path / "curves.json", tmp_path / "curves.png"
    argv = ["--results", str(tmp_path), "--dataset", "synthetic-ja", "--at-epochs", "2"]
    assert main([*argv, "--out", str(out), "--plot", str(plot)]) == 0
    captured = capsys.readouterr()
    assert "| tdtgcn | 0 | 0.3000 |" in captured.out
    assert "stgcn seed 1" in captured.err
    payload = json.loads(out.read_text())
    assert [(f["predictor"], f["train_seed"]) for f in payload["fits"]] == [
        ("stgcn", 0), ("tdtgcn", 0),
    ]  # fmt: skip
    assert plot.stat().st_size > 1000
    with pytest.raises(SystemExit):
        main(["--results", str(tmp_path / "nowhere"), "--dataset", "synthetic-ja"])
    assert "no results store" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["--results", str(tmp_path), "--dataset", "synthetic-tg"])
    assert "no learned cell of 'synthetic-tg'" in capsys.readouterr().err
